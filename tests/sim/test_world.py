"""The Simulation API: clock, config, truth, speed helper."""

from __future__ import annotations

import dataclasses
import math

import pytest

from protocol.hil import SensorFrame
from sim.world import (
    SimConfig,
    Simulation,
    TruthState,
    axis_torque_per_us_nm,
    bench_physics,
    hover_command,
    roll_torque_per_us_nm,
)


def test_defaults_and_clock() -> None:
    sim = Simulation()
    assert sim.config == SimConfig()
    assert sim.time_us == 0
    assert sim.substeps == 3
    assert sim.control_period_s == pytest.approx(0.0025)
    f = sim.step([0.0] * 4)
    assert isinstance(f, SensorFrame) and f.time_us == 2500 == sim.time_us
    for _ in range(399):
        sim.step([0.0] * 4)
    assert sim.time_us == 1_000_000


@pytest.mark.parametrize(
    ("control", "physics", "substeps"),
    [(400.0, 1000.0, 3), (1000.0, 1000.0, 1), (250.0, 1000.0, 4), (400.0, 2000.0, 5),
     (50.0, 1000.0, 20)],
)  # fmt: skip
def test_substeps(control: float, physics: float, substeps: int) -> None:
    sim = Simulation(SimConfig(control_rate_hz=control, physics_rate_hz=physics))
    assert sim.substeps == substeps
    assert sim.physics_dt_s * substeps == pytest.approx(1.0 / control)


def test_uneven_control_period_keeps_the_clock_exact() -> None:
    sim = Simulation(SimConfig(control_rate_hz=300.0))
    times = [sim.step([0.0] * 4).time_us for _ in range(300)]
    assert times[0] == 3333 and times[1] == 6667 and times[-1] == 1_000_000


def test_invalid_config() -> None:
    for bad in (
        SimConfig(control_rate_hz=0.0),
        SimConfig(physics_rate_hz=math.nan),
        SimConfig(battery_mah=-5.0),
        SimConfig(motor_time_constant_s=0.0),
    ):
        with pytest.raises(ValueError):
            Simulation(bad)
    Simulation(SimConfig(motor_time_constant_s=0.0, motor_lag=False))


def test_truth_is_plain_values() -> None:
    sim = Simulation(SimConfig(seed=1, initial_position_ned_m=(1.0, 2.0, -3.0), initial_yaw_deg=30))
    sim.step([0.4] * 4)
    t = sim.truth()
    assert isinstance(t, TruthState)
    for f in dataclasses.fields(t):
        v = getattr(t, f.name)
        if f.name == "time_us":
            assert type(v) is int
        elif f.name == "motor_rpm":
            assert isinstance(v, tuple) and len(v) == 4
            assert all(type(x) is float for x in v)
        elif f.name == "on_ground":
            assert type(v) is bool
        else:
            assert type(v) is float, f.name
    assert (t.x_m, t.y_m) == pytest.approx((1.0, 2.0))
    assert t.yaw_rad == pytest.approx(math.radians(30))


def test_start_below_ground_is_clamped_to_it() -> None:
    t = Simulation(SimConfig(initial_position_ned_m=(0.0, 0.0, 2.0))).truth()
    assert t.z_m == 0.0 and t.on_ground


def test_operating_point_helpers() -> None:
    u = hover_command()
    assert 0.4 < u < 0.5
    assert hover_command(SimConfig(battery_mah=4000.0)) > u  # heavier pack
    roll, pitch, yaw = axis_torque_per_us_nm()
    assert roll == pitch == roll_torque_per_us_nm()
    assert 0.005 < roll < 0.012  # N·m per µs
    assert 0.0 < yaw < roll


def test_bench_physics_reports_medians() -> None:
    r = bench_physics(600)
    assert r["substeps_per_step"] == 3.0
    assert math.isfinite(r["substep_us"]) and r["substep_us"] > 0.0  # how fast: `quadpilot bench`
    assert math.isfinite(r["step_us"]) and r["step_us"] > r["substep_us"]
