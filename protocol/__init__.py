"""MAVLink layer shared by every quadpilot process (no flight logic)."""
