"""quadpilot."""
