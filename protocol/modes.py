"""The one table of flight modes: name ↔ ArduCopter ``custom_mode`` number.

Every process (autopilot, gcs, scripts) reads modes from here. Numbers follow ArduCopter so that
existing clients (MAVProxy, QGroundControl, MAVSDK) show the right names unmodified.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum


class FlightMode(IntEnum):
    """ArduCopter custom_mode numbers of the modes quadpilot knows."""

    STABILIZE = 0
    ACRO = 1
    ALT_HOLD = 2
    AUTO = 3
    GUIDED = 4
    LOITER = 5
    RTL = 6
    LAND = 9
    POSHOLD = 16
    BRAKE = 17


@dataclass(frozen=True, slots=True)
class ModeInfo:
    mode: FlightMode
    description: str
    implemented: bool


MODE_TABLE: tuple[ModeInfo, ...] = (
    ModeInfo(FlightMode.STABILIZE, "angle from sticks, pilot throttle (paper: stabilize)", True),
    ModeInfo(FlightMode.ACRO, "body rate from sticks, pilot throttle (paper: rate/acro)", True),
    ModeInfo(FlightMode.ALT_HOLD, "angle from sticks, height hold (paper: Hold-Z)", True),
    ModeInfo(FlightMode.AUTO, "fly the uploaded mission (GPS)", True),
    ModeInfo(FlightMode.GUIDED, "flown by a GCS or script: take-off, go to, velocity", True),
    ModeInfo(FlightMode.LOITER, "position hold, sticks fly a velocity (GPS)", True),
    ModeInfo(FlightMode.RTL, "climb to RTL_ALT, return home, land (GPS)", True),
    ModeInfo(FlightMode.LAND, "descend, hold position when it can, disarm", True),
    ModeInfo(FlightMode.POSHOLD, "sticks lean it, released it brakes and holds (GPS)", True),
    ModeInfo(FlightMode.BRAKE, "stop now and hold (GPS)", True),
)

IMPLEMENTED_MODES: frozenset[int] = frozenset(int(m.mode) for m in MODE_TABLE if m.implemented)


def mode_name(custom_mode: int) -> str:
    """Name of a custom_mode number, or ``MODE(n)`` when it is not in the table."""
    try:
        return FlightMode(custom_mode).name
    except ValueError:
        return f"MODE({custom_mode})"


def mode_number(name: str) -> int:
    """custom_mode number of a mode name (case-insensitive). Raises ``KeyError`` if unknown."""
    key = name.strip().upper().replace("-", "_")
    try:
        return int(FlightMode[key])
    except KeyError:
        raise KeyError(f"unknown flight mode {name!r}") from None
