"""The mission goals, flown in process from the sim's true state (GPS errors on): the AUTO
square in wind and gusts, and the geofence's ceiling and radius. Each flight once per module."""

from __future__ import annotations

import functools

import pytest

from sim.scenarios.catalog import run
from sim.scenarios.runner import ScenarioConfig


@functools.cache
def fig(name: str, seed: int = 0) -> dict[str, float]:
    return run(name, ScenarioConfig(seed=seed)).figures


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_square_passes_every_waypoint_within_wpnav_radius_and_lands_at_home(seed: int) -> None:
    f = fig("mission", seed)
    assert f["waypoints"] == 4.0 and f["waypoints_passed"] == 4.0, f
    assert f["worst_pass_m"] <= f["wpnav_radius_m"], f
    assert f["landing_distance_m"] <= 0.5 and f["disarmed"] == 1.0, f
    assert 30.0 < f["mission_time_s"] < 90.0, f  # 80 m of legs at 5 m/s, a climb and a landing


def test_the_fence_turns_the_vehicle_back_within_two_metres_of_ceiling_and_radius() -> None:
    f = fig("fence")
    assert f["fence_alt_max_m"] == 120.0 and f["fence_radius_m"] == 300.0, f  # the defaults
    assert f["ceiling_overshoot_m"] <= 2.0 and f["radius_overshoot_m"] <= 2.0, f
    assert f["ceiling_overshoot_m"] > -10.0 and f["radius_overshoot_m"] > -15.0, f  # not early
    assert f["breaches"] == 2.0, f
    assert f["landing_distance_m"] <= 0.5 and f["disarmed"] == 1.0, f  # RTL brought it home
