"""One mission, fence or rally item (MISSION_ITEM_INT's fields), without the MAVLink dialect:
the flight core (``autopilot/auto_mode.py``, ``autopilot/geofence.py``) reads these, and it
imports nothing of pymavlink. :mod:`protocol.mission` has the checks and the file format."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class MissionItem:
    """One item (MISSION_ITEM_INT's fields): ``x``/``y`` degE7 in global frames."""

    seq: int
    frame: int
    command: int
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0
    mission_type: int = 0  # MAV_MISSION_TYPE_MISSION

    @property
    def lat_deg(self) -> float:
        return self.x * 1e-7

    @property
    def lon_deg(self) -> float:
        return self.y * 1e-7
