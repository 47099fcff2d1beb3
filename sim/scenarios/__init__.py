"""Scripted experiments (closed loop in-process) and their figures."""
