"""Sensors: readings at rest, noise figures, vibration, baro, mag; determinism per seed."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from protocol.hil import FIELDS_ALL, SensorFrame
from sim import sensors
from sim.world import SimConfig, Simulation, hover_command

G = 9.80665


def frames(sim: Simulation, n: int, cmd: list[float] | None = None) -> list[SensorFrame]:
    c = cmd or [0.0] * 4
    return [sim.step(c) for _ in range(n)]


def column(fs: list[SensorFrame], name: str) -> np.ndarray:
    return np.array([getattr(f, name) for f in fs])


def test_quiet_sensors_at_rest_level_are_exact() -> None:
    sim = Simulation(SimConfig(noise=False))
    for f in [sim.sensors(), *frames(sim, 10)]:
        assert (f.accel_x_mps2, f.accel_y_mps2, f.accel_z_mps2) == (0.0, 0.0, -G)
        assert (f.gyro_x_rps, f.gyro_y_rps, f.gyro_z_rps) == (0.0, 0.0, 0.0)
        assert f.pressure_alt_m == 0.0
        assert f.abs_pressure_hpa == pytest.approx(1013.25)
        assert f.temperature_c == pytest.approx(15.0)
        assert (f.mag_x_gauss, f.mag_y_gauss, f.mag_z_gauss) == pytest.approx(
            (0.25, 0.0, 0.5 * math.sin(math.radians(60.0)))
        )
        assert f.fields_updated == FIELDS_ALL


def test_noisy_sensors_at_rest_level() -> None:
    sim = Simulation(SimConfig(seed=11))
    fs = frames(sim, 2000)
    for axis, expect in zip("xyz", (0.0, 0.0, -G), strict=True):
        acc = column(fs, f"accel_{axis}_mps2")
        gyro = column(fs, f"gyro_{axis}_rps")
        assert acc.mean() == pytest.approx(expect, abs=0.06)  # bias ≤ 0.05
        assert acc.std() == pytest.approx(0.05, rel=0.15)
        assert abs(gyro.mean()) <= 0.0035
        assert gyro.std() == pytest.approx(0.003, rel=0.15)
    alt = column(fs, "pressure_alt_m")
    assert alt.mean() == pytest.approx(0.0, abs=0.01)
    assert alt.std() == pytest.approx(0.05, rel=0.15)
    assert column(fs, "mag_z_gauss").std() == pytest.approx(0.005, rel=0.2)


def test_biases_drawn_from_seed_within_limits() -> None:
    spec = sensors.SensorSpec()
    b1 = sensors.draw_biases(np.random.default_rng(1), spec)
    b2 = sensors.draw_biases(np.random.default_rng(1), spec)
    b3 = sensors.draw_biases(np.random.default_rng(2), spec)
    assert b1 == b2 and b1 != b3
    assert all(abs(v) <= 0.003 for v in b1.gyro_rps)
    assert all(abs(v) <= 0.05 for v in b1.accel_mps2)
    assert Simulation(SimConfig(noise=False)).sensor_biases == sensors.SensorBiases()


def test_vibration_at_hover_and_none_without_noise() -> None:
    start = (0.0, 0.0, -30.0)
    u = hover_command()
    noisy = Simulation(SimConfig(seed=2, initial_position_ned_m=start))
    quiet = Simulation(SimConfig(noise=False, initial_position_ned_m=start))
    frames(noisy, 400, [u] * 4)  # rotors up to speed
    frames(quiet, 400, [u] * 4)
    fn, fq = frames(noisy, 800, [u] * 4), frames(quiet, 800, [u] * 4)
    ax, ay = column(fn, "accel_x_mps2"), column(fn, "accel_y_mps2")
    in_plane = math.sqrt(ax.var() + ay.var())
    assert 0.2 < in_plane < 0.5  # ≈ 0.3 m/s² RMS of vibration plus 0.07 of noise
    assert column(fq, "accel_x_mps2").std() < 1e-6
    assert column(fq, "accel_z_mps2").mean() == pytest.approx(-G, abs=0.05)  # thrust ≈ weight


def test_mag_rotates_with_yaw_and_baro_with_altitude() -> None:
    sim = Simulation(SimConfig(noise=False, initial_yaw_deg=90.0))
    f = sim.sensors()
    assert (f.mag_x_gauss, f.mag_y_gauss) == pytest.approx((0.0, -0.25), abs=1e-12)
    high = Simulation(SimConfig(noise=False, initial_position_ned_m=(0.0, 0.0, -100.0)))
    f = high.sensors()
    assert f.pressure_alt_m == 0.0  # above the start point
    assert f.abs_pressure_hpa == pytest.approx(sensors.isa_pressure_pa(100.0) / 100.0)
    assert f.abs_pressure_hpa == pytest.approx(1001.3, abs=0.2)
    frames(high, 200)  # falls 1.2 m in 0.5 s
    f = high.sensors()
    assert f.pressure_alt_m == pytest.approx(-1.2, abs=0.05)
    assert f.pressure_alt_m == pytest.approx(-(high.truth().z_m + 100.0), abs=1e-9)
    assert sensors.isa_altitude_m(sensors.isa_pressure_pa(123.0)) == pytest.approx(123.0)


def test_same_seed_same_stream_different_seed_differs() -> None:
    rng = np.random.default_rng(0)
    cmds = [list(rng.uniform(0.0, 0.7, 4)) for _ in range(300)]
    a = Simulation(SimConfig(seed=7))
    b = Simulation(SimConfig(seed=7))
    c = Simulation(SimConfig(seed=8))
    fa = [a.step(cmd) for cmd in cmds]
    fb = [b.step(cmd) for cmd in cmds]
    fc = [c.step(cmd) for cmd in cmds]
    assert fa == fb
    assert a.truth() == b.truth()
    assert all(x != y for x, y in zip(fa, fc, strict=True))


def test_interleaved_simulations_do_not_affect_each_other() -> None:
    solo = Simulation(SimConfig(seed=4, gust_mps=1.0))
    solo_frames = frames(solo, 500, [0.3] * 4)
    a = Simulation(SimConfig(seed=4, gust_mps=1.0))
    b = Simulation(SimConfig(seed=4, gust_mps=1.0))
    other = Simulation(SimConfig(seed=99))
    fa, fb = [], []
    for _ in range(500):
        fa.append(a.step([0.3] * 4))
        other.step([0.6] * 4)
        np.random.seed(123)  # global random state must not matter
        fb.append(b.step([0.3] * 4))
    assert fa == fb == solo_frames


def test_noise_continues_across_blocks_deterministically() -> None:
    n = 4096 + 200  # past the first block of normals
    a = frames(Simulation(SimConfig(seed=1)), n)
    b = frames(Simulation(SimConfig(seed=1)), n)
    assert a == b
    gyro = column(a, "gyro_x_rps")
    assert not np.allclose(gyro[100:200], gyro[100 + 4096 : 200 + 4096])
    assert gyro[4096:].std() == pytest.approx(0.003, rel=0.3)


def test_sensors_returns_the_last_sample() -> None:
    sim = Simulation(SimConfig(seed=3))
    first = sim.sensors()
    assert first.time_us == 0
    assert sim.sensors() == first
    f = sim.step([0.0] * 4)
    assert sim.sensors() == f
    assert sim.sensors() is not f
    assert dataclasses.replace(f, time_us=0) != first  # new noise
