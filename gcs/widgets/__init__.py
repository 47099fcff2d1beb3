"""Textual widgets for the quadpilot terminal ground station.

Each widget has a pure ``render_*`` function returning a :class:`rich.text.Text`
of exactly ``width`` × ``height`` cells, which the widget calls with its size.
"""

from .gauges import age_text, bar, battery_text
from .horizon import Horizon, horizon_rows, render_horizon
from .motors import MOTOR_LAYOUT, Motors, motor_fraction, render_motors
from .sticks import Sticks, render_sticks, stick_cell

__all__ = [
    "MOTOR_LAYOUT",
    "Horizon",
    "Motors",
    "Sticks",
    "age_text",
    "bar",
    "battery_text",
    "horizon_rows",
    "motor_fraction",
    "render_horizon",
    "render_motors",
    "render_sticks",
    "stick_cell",
]
