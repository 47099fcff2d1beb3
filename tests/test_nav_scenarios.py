"""The position-flight goals, flown in process from the sim's true state (GPS errors on unless
said): LOITER in wind, a GUIDED leg, RTL, GUIDED take-off and LAND. Each flight once per module."""

from __future__ import annotations

import functools
import math

import pytest

from sim.scenarios.catalog import ScenarioResult, run
from sim.scenarios.runner import ScenarioConfig


@functools.cache
def _flown(name: str, gps_errors: bool = True, preset: str = "tuned") -> ScenarioResult:
    return run(name, ScenarioConfig(preset=preset, gps_errors=gps_errors))


def fig(name: str, gps_errors: bool = True) -> dict[str, float]:
    return _flown(name, gps_errors).figures


def test_loiter_holds_within_half_a_metre_in_wind_and_gusts() -> None:
    f = fig("loiter")
    assert f["horizontal_rms_m"] <= 0.5 and f["horizontal_max_m"] < 1.5, f
    assert f["alt_rms_m"] < 0.2, f


def test_loiter_without_gps_errors_holds_within_15_cm() -> None:
    f = fig("loiter", gps_errors=False)
    assert f["horizontal_rms_m"] <= 0.15, f


def test_goto_flies_a_straight_leg_at_wpnav_speed_and_stops_on_the_point() -> None:
    f = fig("goto")
    assert f["cross_track_rms_m"] <= 0.3 and f["arrival_overshoot_m"] <= 0.5, f
    assert 49.0 < f["leg_length_m"] < 51.0, f  # 50 m commanded, GPS walk aside
    assert 4.7 < f["cruise_speed_mps"] < 5.3, f  # WPNAV_SPEED 500 cm/s
    assert 10.0 < f["time_to_arrive_s"] < 20.0, f  # 50 m at 5 m/s plus acceleration and braking


def test_rtl_lands_at_home() -> None:
    f = fig("rtl")
    assert f["landing_distance_m"] <= 0.5 and f["disarmed"] == 1.0, f
    assert 0.0 < f["touchdown_speed_mps"] <= 0.6, f


def test_takeoff_to_10_m_without_overshoot_and_a_soft_landing() -> None:
    f = fig("takeoff-land")
    assert f["alt_overshoot_m"] <= 0.3 and f["alt_error_settled_m"] < 0.2, f
    assert 0.0 < f["touchdown_speed_mps"] <= 0.6 and f["disarmed"] == 1.0, f


@pytest.mark.parametrize("name", ["loiter", "goto", "rtl", "takeoff-land"])
def test_every_figure_is_finite(name: str) -> None:
    assert all(math.isfinite(x) for x in fig(name).values()), fig(name)
