"""Motor model: Table 4 reproduced, monotone, non-negative thrust, lag, bad commands."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim import dynamics as dyn
from sim import motors
from sim.world import SimConfig, Simulation, make_params


def kernel_params() -> np.ndarray:
    return Simulation(SimConfig(noise=False))._p.copy()


def test_table_points_reproduced_at_table_voltage() -> None:
    for pwm, rpm, thrust, power in zip(
        motors.TABLE_PWM_US,
        motors.TABLE_RPM,
        motors.TABLE_THRUST_N,
        motors.TABLE_POWER_W,
        strict=True,
    ):
        u = motors.command_from_pwm_us(pwm)
        assert motors.rpm_target_from_command(u, 16.3) == pytest.approx(rpm, rel=1e-12)
        assert motors.thrust_n_from_rpm(rpm) == pytest.approx(thrust, rel=1e-12)
        assert motors.power_w_from_rpm(rpm) == pytest.approx(power, rel=1e-12)
    assert motors.rpm_target_from_command(0.0, 16.3) == 0.0
    assert motors.thrust_n_from_rpm(0.0) == 0.0


def test_rpm_scales_with_battery_voltage() -> None:
    u = motors.command_from_pwm_us(1500.0)
    assert motors.rpm_target_from_command(u, 16.8) == pytest.approx(6162.0 * 16.8 / 16.3)
    assert motors.rpm_target_from_command(u, 14.0) == pytest.approx(6162.0 * 14.0 / 16.3)


def test_monotone_and_never_negative() -> None:
    us = np.linspace(0.0, 1.0, 801)
    rpm = [motors.rpm_target_from_command(float(u), 16.3) for u in us]
    thrust = [motors.thrust_n_from_rpm(r) for r in rpm]
    power = [motors.power_w_from_rpm(r) for r in rpm]
    assert all(b > a for a, b in itertools.pairwise(rpm[1:]))
    assert all(b >= a for a, b in itertools.pairwise(thrust))
    assert all(b >= a for a, b in itertools.pairwise(power))
    for r in (-500.0, 0.0, 100.0, 1000.0, 3700.0, 4202.0, 9596.0, 12000.0):
        assert motors.thrust_n_from_rpm(r) >= 0.0
        assert motors.power_w_from_rpm(r) >= 0.0
        assert motors.reaction_torque_nm_from_rpm(r) >= 0.0


def test_thrust_grows_faster_than_linear_unlike_the_paper_fit() -> None:
    # the paper's linear fit is negative below ~3700 rpm; the model stays positive
    assert 0.0016 * 3000 - 5.9141 < 0.0
    assert motors.thrust_n_from_rpm(3000.0) > 0.0
    assert motors.thrust_n_from_rpm(3000.0) == pytest.approx(
        motors.TABLE_THRUST_COEFF_N_PER_RPM2[0] * 3000.0**2
    )


def test_reaction_torque_ratio_typical_for_9_inch_props() -> None:
    def ratio(rpm: float) -> float:
        return motors.reaction_torque_nm_from_rpm(rpm) / motors.thrust_n_from_rpm(rpm)

    assert ratio(5800.0) == pytest.approx(0.016, abs=0.001)  # hover
    for rpm in (4202.0, 5000.0, 7000.0, 9596.0):
        assert 0.01 < ratio(rpm) < 0.03


def test_kernel_matches_python_reference() -> None:
    p = kernel_params()
    for u in np.linspace(0.0, 1.0, 37):
        for volt in (14.0, 16.3, 16.8):
            ref = motors.rpm_target_from_command(float(u), volt)
            assert dyn.rpm_target(float(u), volt, p) == pytest.approx(ref, rel=1e-12, abs=1e-9)
    for rpm in np.linspace(0.0, 11000.0, 111):
        t, w = dyn.thrust_power(float(rpm), p)
        assert t == pytest.approx(motors.thrust_n_from_rpm(float(rpm)), rel=1e-12, abs=1e-12)
        assert w == pytest.approx(motors.power_w_from_rpm(float(rpm)), rel=1e-12, abs=1e-12)


@given(st.floats(allow_nan=True, allow_infinity=True))
@settings(max_examples=200, deadline=None)
def test_sanitize_any_float(u: float) -> None:
    v, rejected = motors.sanitize_command(u)
    assert 0.0 <= v <= 1.0
    assert rejected == (not (0.0 <= u <= 1.0))
    if not math.isfinite(u):
        assert v == 0.0


def test_lag_step_exact_exponential() -> None:
    tau = motors.MOTOR_TIME_CONSTANT_S
    r = 0.0
    for _ in range(30):
        r = motors.lag_step_rpm(r, 6000.0, tau / 30, tau)
    assert r == pytest.approx(6000.0 * (1 - math.exp(-1.0)), rel=1e-12)
    assert motors.lag_step_rpm(0.0, 6000.0, 0.001, 0.0) == 6000.0


def test_sim_rotor_reaches_63_percent_at_tau() -> None:
    # 400 Hz: 12 control periods = 0.03 s = one time constant. On the ground, noise off.
    sim = Simulation(SimConfig(noise=False))
    for _ in range(12):
        sim.step([0.5, 0.5, 0.5, 0.5])
    tr = sim.truth()
    target = motors.rpm_target_from_command(0.5, tr.battery_voltage_v)
    for rpm in tr.motor_rpm:
        assert rpm / target == pytest.approx(1 - math.exp(-1.0), abs=0.02)
    for _ in range(80):  # 8.3 τ later it has arrived
        sim.step([0.5, 0.5, 0.5, 0.5])
    tr = sim.truth()
    target = motors.rpm_target_from_command(0.5, tr.battery_voltage_v)
    assert tr.motor_rpm[0] == pytest.approx(target, rel=1e-3)


def test_time_constant_is_configurable_and_lag_can_be_off() -> None:
    slow = Simulation(SimConfig(noise=False, motor_time_constant_s=0.06))
    off = Simulation(SimConfig(noise=False, motor_lag=False))
    for _ in range(12):
        slow.step([0.5] * 4)
    off.step([0.5] * 4)
    t_slow, t_off = slow.truth(), off.truth()
    target = motors.rpm_target_from_command(0.5, t_slow.battery_voltage_v)
    assert t_slow.motor_rpm[0] / target == pytest.approx(1 - math.exp(-0.5), abs=0.02)
    target_off = motors.rpm_target_from_command(0.5, t_off.battery_voltage_v)
    assert t_off.motor_rpm[0] == pytest.approx(target_off, rel=0.01)


def test_bad_commands_are_zeroed_clamped_and_counted() -> None:
    sim = Simulation(SimConfig(noise=False, motor_lag=False))
    frame = sim.step([math.nan, math.inf, -0.1, 1.5])
    assert sim.rejected_commands == 4
    rpm = sim.truth().motor_rpm
    assert rpm[0] == rpm[1] == rpm[2] == 0.0
    assert rpm[3] > 9000.0
    sim.step(["x", None, 0.2, -math.inf])  # type: ignore[list-item]
    assert sim.rejected_commands == 7
    sim.step([0.0, 1.0, 0.5, 0.25])  # the edges are fine
    assert sim.rejected_commands == 7
    tr = sim.truth()
    values = [frame.accel_z_mps2, tr.z_m, tr.vd_mps, tr.qw, *tr.motor_rpm]
    assert all(math.isfinite(v) for v in values)


def test_integer_and_numpy_commands_are_accepted() -> None:
    sim = Simulation(SimConfig(noise=False))
    sim.step([0, 0, 0, 0])
    sim.step(np.array([0.1, 0.1, 0.1, 0.1], dtype=np.float32))
    assert sim.rejected_commands == 0
    with pytest.raises(ValueError):
        sim.step([0.1, 0.1, 0.1])


def test_make_params_packs_the_tables() -> None:
    p = kernel_params()
    n = dyn.N_TAB
    assert list(p[dyn.P_K_RPM : dyn.P_K_RPM + n]) == list(motors.TABLE_RPM)
    assert list(p[dyn.P_W : dyn.P_W + n]) == list(motors.TABLE_POWER_W)
    assert make_params.__doc__
