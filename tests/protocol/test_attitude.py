"""Quaternion → Euler, the inverse of the autopilot's Euler → quaternion (ATTITUDE_TARGET)."""

from __future__ import annotations

import math

import pytest

from autopilot.service.telemetry import euler_to_quat
from protocol.attitude import quat_to_euler_deg, quat_to_euler_rad


@pytest.mark.parametrize(
    "rpy_deg", [(0, 0, 0), (12, -5, 69), (-30, 20, -170), (45, 0, 179), (0, 89, 0)]
)
def test_round_trip(rpy_deg: tuple[float, float, float]) -> None:
    q = euler_to_quat(*(math.radians(a) for a in rpy_deg))
    assert quat_to_euler_deg(q) == pytest.approx(rpy_deg, abs=1e-6)


def test_right_wing_down_is_positive_roll() -> None:
    s = math.sin(math.radians(10) / 2)
    roll, pitch, yaw = quat_to_euler_rad((math.cos(math.radians(10) / 2), s, 0.0, 0.0))
    assert roll == pytest.approx(math.radians(10)) and pitch == 0.0 and yaw == 0.0
