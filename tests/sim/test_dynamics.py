"""Rigid-body dynamics: airframe data, hover, ground contact, torque signs, conservation laws."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from sim import battery, motors
from sim import dynamics as dyn
from sim.airframe import f450
from sim.world import SimConfig, Simulation, TruthState, hover_command

G = 9.80665


def hover_u_by_bisection(battery_mah: float = 2200.0) -> float:
    """Command whose thrust is weight/4, at the terminal voltage under the hover current."""
    af, spec = f450(battery_mah), battery.BatterySpec(battery_mah)
    volt = spec.full_voltage_v
    u = 0.5
    for _ in range(20):
        lo, hi = 0.0, 1.0
        for _ in range(60):
            u = 0.5 * (lo + hi)
            thrust = motors.thrust_n_from_rpm(motors.rpm_target_from_command(u, volt))
            lo, hi = (u, hi) if thrust < af.weight_n / 4 else (lo, u)
        rpm = motors.rpm_target_from_command(u, volt)
        amps = 4 * motors.current_a_from_rpm(rpm, volt) + spec.avionics_current_a
        volt = spec.full_voltage_v - amps * spec.internal_resistance_ohm
    return u


def flying(**kw: object) -> Simulation:
    cfg = dict(noise=False, motor_lag=False, initial_position_ned_m=(0.0, 0.0, -10.0))
    cfg.update(kw)
    return Simulation(SimConfig(**cfg))  # type: ignore[arg-type]


def run(sim: Simulation, cmd: list[float], seconds: float) -> list[TruthState]:
    out = []
    for _ in range(round(seconds / sim.control_period_s)):
        sim.step(cmd)
        out.append(sim.truth())
    return out


# ---- airframe ------------------------------------------------------------------------------


def test_f450_mass_and_inertia_eq16_17() -> None:
    af = f450(2200)
    assert af.mass_kg == pytest.approx(1.23)
    m_sphere = 1.23 - 4 * 0.07
    sphere = 2 * m_sphere * 0.09**2 / 5
    assert af.jx_kgm2 == pytest.approx(sphere + 2 * 0.07 * 0.225**2)
    assert af.Jy_kgm2 == af.jx_kgm2
    assert af.Jz_kgm2 == pytest.approx(sphere + 4 * 0.07 * 0.225**2)
    assert f450(4000).mass_kg == pytest.approx(1.41)
    with pytest.raises(ValueError):
        f450(0)


def test_motor_layout_arducopter_x() -> None:
    af = f450()
    d = 0.225 / math.sqrt(2)
    expected = ((d, d), (-d, -d), (d, -d), (-d, d))
    for (x, y), (ex, ey) in zip(af.motor_positions_m, expected, strict=True):
        assert (x, y) == pytest.approx((ex, ey))
    assert af.motor_ccw == (True, True, False, False)
    assert [af.yaw_sign(i) for i in range(4)] == [1.0, 1.0, -1.0, -1.0]


# ---- hover and ground ----------------------------------------------------------------------


def test_open_loop_hover_holds_altitude_for_1s() -> None:
    u = hover_u_by_bisection()
    assert u == pytest.approx(hover_command(), abs=1e-9)
    assert 1400.0 < motors.pwm_us_from_command(u) < 1500.0
    sim = flying()
    states = run(sim, [u] * 4, 1.0)
    for s in states:
        assert s.z_m == pytest.approx(-10.0, abs=0.03)
        assert s.roll_rad == s.pitch_rad == 0.0
        assert not s.on_ground


def test_resting_on_ground_with_zero_commands() -> None:
    sim = Simulation(SimConfig(seed=3))  # noise on: sensors noisy, the body must not move
    for s in run(sim, [0.0] * 4, 2.0):
        assert s.on_ground
        assert (s.x_m, s.y_m, s.z_m) == (0.0, 0.0, 0.0)
        assert (s.vn_mps, s.ve_mps, s.vd_mps) == (0.0, 0.0, 0.0)
        assert (s.roll_rad, s.pitch_rad, s.yaw_rad) == (0.0, 0.0, 0.0)


def test_ground_holds_until_thrust_exceeds_weight() -> None:
    u = hover_u_by_bisection()
    below = Simulation(SimConfig(noise=False))  # lag on: the pack sags as the rotors spin up
    assert all(s.z_m == 0.0 and s.on_ground for s in run(below, [u - 0.01] * 4, 1.0))
    above = Simulation(SimConfig(noise=False))
    states = run(above, [u + 0.05] * 4, 1.0)
    assert not states[-1].on_ground
    assert states[-1].z_m < -0.3
    assert all(s.z_m <= 0.0 for s in states)


def test_drop_from_1m_lands_and_stays() -> None:
    sim = Simulation(SimConfig(noise=False, initial_position_ned_m=(0.0, 0.0, -1.0)))
    assert not sim.truth().on_ground
    states = run(sim, [0.0] * 4, 2.0)
    assert all(s.z_m <= 0.0 for s in states)
    landed = next(i for i, s in enumerate(states) if s.on_ground)
    assert landed * sim.control_period_s == pytest.approx(math.sqrt(2 / G), abs=0.02)
    for s in states[landed:]:
        assert s.z_m == 0.0 and s.vd_mps == 0.0 and s.on_ground
    assert sim.sensors().accel_z_mps2 == pytest.approx(-G)


def test_landing_tilted_and_spinning_levels_out() -> None:
    sim = Simulation(SimConfig(noise=False, initial_position_ned_m=(0.0, 0.0, -1.0)))
    sim.push(force_ned_n=(3.0, 0.0, 0.0), torque_body_nm=(0.05, 0.03, 0.02), duration_s=0.1)
    states = run(sim, [0.0] * 4, 2.0)
    assert all(s.z_m <= 0.0 for s in states)
    end = states[-1]
    assert end.on_ground
    assert abs(end.roll_rad) < 1e-3 and abs(end.pitch_rad) < 1e-3
    assert max(abs(end.p_rps), abs(end.q_rps), abs(end.r_rps)) < 1e-3
    assert math.hypot(end.vn_mps, end.ve_mps) < 1e-3
    assert states[-1].x_m == pytest.approx(states[-40].x_m, abs=1e-3)  # no drifting


# ---- torque signs --------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("motors_up", "axis"),
    [((1, 2), "p_rps"), ((0, 2), "q_rps"), ((0, 1), "r_rps")],
    ids=["left_M2M3_roll_right", "front_M1M3_nose_up", "ccw_M1M2_yaw_right"],
)
def test_torque_signs_from_hover(motors_up: tuple[int, int], axis: str) -> None:
    u = hover_u_by_bisection()
    cmd = [u] * 4
    for i in motors_up:
        cmd[i] += 0.03
    sim = flying()
    s = run(sim, cmd, 0.1)[-1]
    rate = getattr(s, axis)
    assert rate > 0.01
    others = [getattr(s, a) for a in ("p_rps", "q_rps", "r_rps") if a != axis]
    assert all(abs(o) < 0.01 * rate for o in others)


def test_rotor_spin_up_reaction_adds_to_yaw() -> None:
    u = hover_u_by_bisection()
    lagged = flying(motor_lag=True)
    run(lagged, [u] * 4, 0.5)  # rotors up to speed
    cmd = [u + 0.05, u + 0.05, u - 0.05, u - 0.05]
    r_lag = run(lagged, cmd, 0.01)[-1].r_rps
    assert r_lag > 0.0


# ---- conservation laws and the equations -----------------------------------------------------


def free_params() -> np.ndarray:
    p = flying()._p.copy()
    p[dyn.P_G] = 0.0
    p[dyn.P_CDH] = p[dyn.P_CDV] = p[dyn.P_CRD] = 0.0
    return p


def rk4_rigid(x: np.ndarray, p: np.ndarray, thrust: float, hz: float, dt: float) -> np.ndarray:
    def f(y: np.ndarray) -> np.ndarray:
        k = np.zeros(dyn.NX)
        dyn.rigid_body_deriv(y, p, thrust, 0.0, 0.0, 0.0, hz, 0.0, 0.0, 0.0, k)
        return k

    k1 = f(x)
    k2 = f(x + 0.5 * dt * k1)
    k3 = f(x + 0.5 * dt * k2)
    k4 = f(x + dt * k3)
    y = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    y[6:10] /= np.linalg.norm(y[6:10])
    return y


def rot(x: np.ndarray) -> np.ndarray:
    w, a, b, c = x[6:10]
    return np.array(
        [
            [1 - 2 * (b * b + c * c), 2 * (a * b - w * c), 2 * (a * c + w * b)],
            [2 * (a * b + w * c), 1 - 2 * (a * a + c * c), 2 * (b * c - w * a)],
            [2 * (a * c - w * b), 2 * (b * c + w * a), 1 - 2 * (a * a + b * b)],
        ]
    )


@pytest.mark.parametrize("hz", [0.0, -0.02, 0.03])
def test_torque_free_tumble_conserves_angular_momentum(hz: float) -> None:
    """Eq. 15 + gyroscopic term: H = R·(J·ω + h_r·ẑ) is constant in NED without torques."""
    p = free_params()
    j = np.array([p[dyn.P_JX], p[dyn.P_JY], p[dyn.P_JZ]])
    x = np.zeros(dyn.NX)
    x[6] = 1.0
    x[10:13] = (1.5, -0.7, 2.0)
    h0 = rot(x) @ (j * x[10:13] + np.array([0.0, 0.0, hz]))
    e0 = 0.5 * float(np.sum(j * x[10:13] ** 2))
    for _ in range(2000):
        x = rk4_rigid(x, p, 0.0, hz, 0.001)
    h1 = rot(x) @ (j * x[10:13] + np.array([0.0, 0.0, hz]))
    assert np.allclose(h1, h0, rtol=0, atol=1e-8 * np.linalg.norm(h0))
    assert 0.5 * float(np.sum(j * x[10:13] ** 2)) == pytest.approx(e0, rel=1e-8)
    assert np.linalg.norm(x[6:10]) == pytest.approx(1.0, abs=1e-12)
    assert np.max(np.abs(x[10:13] - (1.5, -0.7, 2.0))) > 0.05  # it really tumbled


def test_gyroscopic_sign() -> None:
    """Rolling right with the rotors' momentum up (−z) must pitch the nose up: q̇ = p·h_z/Jy."""
    p = free_params()
    x = np.zeros(dyn.NX)
    x[6], x[10] = 1.0, 1.0
    k = np.zeros(dyn.NX)
    dyn.rigid_body_deriv(x, p, 0.0, 0.0, 0.0, 0.0, -0.01, 0.0, 0.0, 0.0, k)
    assert k[11] == pytest.approx(-0.01 / p[dyn.P_JY])


def test_body_velocity_obeys_eq13_with_coriolis() -> None:
    """Finite differences of v_b = Rᵀ·v_ned match u̇ = r·v − q·w − g·sinθ (etc., Eq. 13)."""
    p = flying()._p.copy()
    p[dyn.P_CDH] = p[dyn.P_CDV] = p[dyn.P_CRD] = 0.0
    m, g, thrust = p[dyn.P_MASS], p[dyn.P_G], 9.0
    x = np.zeros(dyn.NX)
    x[3:6] = (3.0, -2.0, 1.0)
    axis_angle = np.array([0.3, -0.2, 0.6])  # a tilted, yawed attitude
    angle = float(np.linalg.norm(axis_angle))
    x[6:10] = (math.cos(angle / 2), *(math.sin(angle / 2) * axis_angle / angle))
    x[10:13] = (0.8, -1.1, 0.5)
    dt = 1e-4
    xa = rk4_rigid(x, p, thrust, 0.0, dt)
    xb = rk4_rigid(xa, p, thrust, 0.0, dt)
    vb = [rot(y).T @ y[3:6] for y in (x, xa, xb)]
    dvb = (vb[2] - vb[0]) / (2 * dt)
    u, v, w = vb[1]
    pr, qr, rr = xa[10:13]
    qw, qx, qy, qz = xa[6:10]
    phi = math.atan2(2 * (qw * qx + qy * qz), 1 - 2 * (qx * qx + qy * qy))
    theta = math.asin(2 * (qw * qy - qz * qx))
    eq13 = (
        rr * v - qr * w - g * math.sin(theta),
        pr * w - rr * u + g * math.cos(theta) * math.sin(phi),
        qr * u - pr * v + g * math.cos(theta) * math.cos(phi) - thrust / m,
    )
    assert dvb == pytest.approx(eq13, abs=1e-5)


def test_free_fall() -> None:
    sim = Simulation(SimConfig(noise=False, initial_position_ned_m=(0.0, 0.0, -100.0)))
    states = run(sim, [0.0] * 4, 0.5)
    s = states[-1]
    assert s.z_m == pytest.approx(-100.0 + 0.5 * G * 0.25, rel=0.01)
    assert s.vd_mps == pytest.approx(G * 0.5, rel=0.03)
    assert s.vd_mps < G * 0.5  # drag slows it a little
    frame = sim.sensors()
    assert abs(frame.accel_x_mps2) < 1e-9 and abs(frame.accel_y_mps2) < 1e-9
    assert -1.0 < frame.accel_z_mps2 < 0.0  # weightless but for the drag (up)


def test_mechanical_energy_never_grows_without_thrust() -> None:
    sim = Simulation(SimConfig(noise=False, initial_position_ned_m=(0.0, 0.0, -200.0)))
    sim.push(force_ned_n=(6.0, -4.0, 0.0), torque_body_nm=(0.02, -0.01, 0.01), duration_s=0.05)
    run(sim, [0.0] * 4, 0.05)
    energy = []
    for s in run(sim, [0.0] * 4, 3.0):
        speed2 = s.vn_mps**2 + s.ve_mps**2 + s.vd_mps**2
        energy.append(0.5 * speed2 + G * (-s.z_m))
    assert all(b <= a + 1e-9 for a, b in itertools.pairwise(energy))
    assert energy[0] - energy[-1] > 1.0  # drag did dissipate


def test_quaternion_stays_unit_in_a_violent_flight() -> None:
    sim = Simulation(SimConfig(seed=5, initial_position_ned_m=(0.0, 0.0, -100.0)))
    sim.push(torque_body_nm=(0.3, -0.2, 0.1), duration_s=0.5)
    rng = np.random.default_rng(1)
    for _ in range(2000):
        sim.step(list(rng.uniform(0.2, 0.8, 4)))
        t = sim.truth()
        assert math.sqrt(t.qw**2 + t.qx**2 + t.qy**2 + t.qz**2) == pytest.approx(1.0, abs=1e-12)
