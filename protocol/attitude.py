"""Attitude conversions every process shares (a MAVLink quaternion is w, x, y, z; body FRD to
world NED; Euler angles are ZYX: yaw, then pitch, then roll)."""

from __future__ import annotations

import math
from collections.abc import Sequence


def quat_to_euler_rad(q: Sequence[float]) -> tuple[float, float, float]:
    """(roll, pitch, yaw) in radians of the unit quaternion ``q`` = (w, x, y, z)."""
    w, x, y, z = q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def quat_to_euler_deg(q: Sequence[float]) -> tuple[float, float, float]:
    """(roll, pitch, yaw) in degrees of the unit quaternion ``q`` = (w, x, y, z)."""
    roll, pitch, yaw = quat_to_euler_rad(q)
    return math.degrees(roll), math.degrees(pitch), math.degrees(yaw)
