"""Environment: wind vectors, drift downwind, gusts, pushes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.environment import Environment, GustModel, wind_vector_ned
from sim.world import SimConfig, Simulation, hover_command


def hovering(**kw: object) -> Simulation:
    cfg = dict(noise=False, motor_lag=False, initial_position_ned_m=(0.0, 0.0, -20.0))
    cfg.update(kw)
    return Simulation(SimConfig(**cfg))  # type: ignore[arg-type]


def fly(sim: Simulation, seconds: float) -> None:
    u = hover_command(sim.config)
    for _ in range(round(seconds / sim.control_period_s)):
        sim.step([u] * 4)


def test_wind_vector_from_direction() -> None:
    assert wind_vector_ned(5.0, 0.0) == pytest.approx((-5.0, 0.0, 0.0))  # from north → south
    assert wind_vector_ned(5.0, 90.0) == pytest.approx((0.0, -5.0, 0.0), abs=1e-12)
    assert wind_vector_ned(2.0, 225.0) == pytest.approx((math.sqrt(2), math.sqrt(2), 0.0))


@pytest.mark.parametrize(("from_deg", "axis", "sign"), [(0.0, 0, -1), (90.0, 1, -1), (270.0, 1, 1)])
def test_steady_wind_blows_a_free_vehicle_downwind(from_deg: float, axis: int, sign: int) -> None:
    sim = hovering(wind_speed_mps=5.0, wind_from_deg=from_deg)
    fly(sim, 1.0)
    t = sim.truth()
    pos, vel = (t.x_m, t.y_m)[axis], (t.vn_mps, t.ve_mps)[axis]
    assert sign * pos > 0.05
    assert sign * vel > 0.1


def test_set_wind_at_runtime_and_validation() -> None:
    calm, windy = hovering(), hovering()
    windy.set_wind(8.0, 180.0, 0.0)  # from the south: drifts north
    fly(calm, 0.5)
    fly(windy, 0.5)
    assert calm.truth().x_m == 0.0
    assert windy.truth().vn_mps > 0.1
    with pytest.raises(ValueError):
        windy.set_wind(-1.0, 0.0, 0.0)
    with pytest.raises(ValueError):
        Environment(gust_mps=math.nan)


def test_gust_model_rms_and_time_constant() -> None:
    g = GustModel(rms_mps=2.0, seed=5)
    xs = np.array([g.step(0.01) for _ in range(60000)])
    assert xs[6000:].std(axis=0) == pytest.approx([2.0, 2.0, 2.0], rel=0.2)
    a = xs[6000:, 0]
    lag = round(1.5 / 0.01)
    corr = np.corrcoef(a[:-lag], a[lag:])[0, 1]
    assert corr == pytest.approx(math.exp(-1.0), abs=0.12)
    again = GustModel(rms_mps=2.0, seed=5)
    assert [again.step(0.01) for _ in range(10)] == [tuple(x) for x in xs[:10]]


def test_gusts_move_the_vehicle_deterministically() -> None:
    a, b, calm = hovering(gust_mps=3.0, seed=1), hovering(gust_mps=3.0, seed=1), hovering(seed=1)
    for s in (a, b, calm):
        fly(s, 2.0)
    assert a.truth() == b.truth()
    assert math.hypot(a.truth().x_m, a.truth().y_m) > 0.01
    assert calm.truth().x_m == calm.truth().y_m == 0.0


def test_push_force_gives_the_impulse() -> None:
    sim = hovering()
    sim.push(force_ned_n=(5.0, 0.0, 0.0), duration_s=0.2)
    fly(sim, 0.2)
    v_end = sim.truth().vn_mps
    m = sim.airframe.mass_kg
    c = sim.airframe.rotor_drag_nspm  # linear rotor drag at hover, N per m/s
    assert v_end == pytest.approx(5.0 / c * (1.0 - math.exp(-c * 0.2 / m)), rel=0.05)
    fly(sim, 0.2)  # the push is over: coasting, slowed by drag (rotor drag at least)
    assert v_end * math.exp(-3.0 * c * 0.2 / m) < sim.truth().vn_mps
    assert sim.truth().vn_mps <= v_end * math.exp(-c * 0.2 / m)


@pytest.mark.parametrize(
    ("torque", "axis", "inertia"),
    [((0.05, 0.0, 0.0), "p_rps", "jx_kgm2"), ((0.0, -0.05, 0.0), "q_rps", "jy_kgm2"),
     ((0.0, 0.0, 0.05), "r_rps", "jz_kgm2")],
)  # fmt: skip
def test_push_torque_changes_rates_in_its_direction(
    torque: tuple[float, float, float], axis: str, inertia: str
) -> None:
    sim = hovering()
    sim.push(torque_body_nm=torque, duration_s=0.1)
    fly(sim, 0.1)
    rate = getattr(sim.truth(), axis)
    expected = sum(torque) * 0.1 / getattr(sim.airframe, inertia)
    assert rate == pytest.approx(expected, rel=0.05)


def test_scheduled_push_starts_on_time() -> None:
    sim = hovering()
    sim.schedule_push(start_us=250_000, duration_s=0.1, force_ned_n=(0.0, 4.0, 0.0))
    fly(sim, 0.25)
    assert sim.truth().ve_mps == 0.0
    fly(sim, 0.1)
    assert sim.truth().ve_mps == pytest.approx(0.4 / sim.airframe.mass_kg, rel=0.05)
    assert not sim.environment.pushes or sim.environment.pushes[0].end_us <= sim.time_us + 2500
