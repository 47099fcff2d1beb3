"""Tests of sim.design: the paper's Table 5, pole placement and the cascade conversion."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim.design import (
    PAPER_J_ROLL,
    PAPER_J_YAW,
    CascadeGains,
    PoleDesign,
    cascade_from_pd,
    design_poles,
    overshoot_pct_from_zeta,
    pd_gains,
    table5_reproduction,
    zeta_from_overshoot,
)
from sim.metrics import step_metrics

# Table 5 and Sect. 8.1 as printed
PAPER_SIGMA = 5.0
PAPER_OMEGA_D = 5.2434
PAPER_OMEGA_N = 7.2453
TABLE5 = {"roll": (37.3814, 7.1211), "pitch": (37.3814, 7.1211), "yaw": (15.2247, 2.9003)}


def sig4(x: float) -> float:
    return float(f"{x:.4g}")


# --- the paper's numbers -------------------------------------------------------------------


def test_paper_design_reproduces_sigma_omega_d_omega_n() -> None:
    d = design_poles(0.707, 0.8, 0.02)  # method "paper" is the default
    assert isinstance(d, PoleDesign)
    assert d.sigma_rps == PAPER_SIGMA
    assert round(d.omega_d_rps, 4) == PAPER_OMEGA_D
    assert round(d.omega_n_rps, 4) == PAPER_OMEGA_N
    assert d.poles[0] == pytest.approx(complex(-5.0, 5.2434), abs=1e-4)
    assert d.poles[1] == d.poles[0].conjugate()
    # what the paper actually placed: ζ = 0.6901, the damping of exactly 5 % overshoot
    assert d.placed_zeta == pytest.approx(0.6901, abs=1e-4)
    assert d.placed_overshoot_pct == pytest.approx(5.0, abs=1e-9)
    assert (d.zeta, d.settling_time_s, d.tolerance) == (0.707, 0.8, 0.02)


def test_stated_zeta_would_not_give_the_paper_poles() -> None:
    # the reason for the "paper" method: σ = 5 with ζ = 0.707 puts ω_d at 5.0015, not 5.2434
    omega_d = PAPER_SIGMA / 0.707 * math.sqrt(1 - 0.707**2)
    assert round(omega_d, 4) == 5.0015
    # and the rounded ω_n = 7.2453 would give ω_d = 5.2435, one digit off
    assert round(math.sqrt(PAPER_OMEGA_N**2 - 25.0), 4) == 5.2435


def test_implied_inertias_reproduce_table5_to_4_significant_digits() -> None:
    d = design_poles(0.707, 0.8, 0.02)
    for axis, j in (("roll", PAPER_J_ROLL), ("pitch", PAPER_J_ROLL), ("yaw", PAPER_J_YAW)):
        kp, kd = pd_gains(j, d)
        kp_paper, kd_paper = TABLE5[axis]
        assert sig4(kp) == sig4(kp_paper)
        assert sig4(kd) == sig4(kd_paper)
        # in fact to every printed digit
        assert round(kp, 4) == kp_paper
        assert round(kd, 4) == kd_paper


def test_inertias_follow_from_the_printed_gains() -> None:
    d = design_poles(0.707, 0.8, 0.02)
    for kp_paper, kd_paper in TABLE5.values():
        j_from_kd = kd_paper / (2 * d.sigma_rps)
        j_from_kp = kp_paper / d.omega_n_rps**2
        # the printed gains carry 4 decimals: the two estimates agree to that precision
        assert j_from_kd == pytest.approx(j_from_kp, abs=0.5e-5 + 0.5e-4 / d.omega_n_rps**2)
    assert TABLE5["roll"][1] / 10 == pytest.approx(PAPER_J_ROLL, abs=1e-5)
    assert TABLE5["yaw"][1] / 10 == pytest.approx(PAPER_J_YAW, abs=1e-5)


def test_table5_reproduction_dict() -> None:
    r = table5_reproduction()
    assert r["design"]["sigma_rps"] == 5.0
    assert round(r["design"]["omega_d_rps"], 4) == 5.2434
    assert round(r["design"]["omega_n_rps"], 4) == 7.2453
    for axis, (kp, kd) in TABLE5.items():
        g = r["gains"][axis]
        assert round(g["kp"], 4) == kp
        assert round(g["kd"], 4) == kd
        assert abs(g["kp_rel_err"]) < 1e-5
        assert abs(g["kd_rel_err"]) < 1e-5
    assert r["exact_design"]["zeta_placed"] == 0.707


# --- damping and overshoot -----------------------------------------------------------------


def test_zeta_from_overshoot() -> None:
    assert zeta_from_overshoot(4.32) == pytest.approx(0.707, abs=5e-4)
    assert zeta_from_overshoot(5.0) == pytest.approx(0.690107, abs=1e-6)
    assert zeta_from_overshoot(16.303) == pytest.approx(0.5, abs=1e-4)
    assert zeta_from_overshoot(0.0) == 1.0
    for bad in (-1.0, 100.0, 150.0):
        with pytest.raises(ValueError):
            zeta_from_overshoot(bad)


@given(st.floats(min_value=0.01, max_value=0.99))
def test_overshoot_zeta_round_trip(zeta: float) -> None:
    assert zeta_from_overshoot(overshoot_pct_from_zeta(zeta)) == pytest.approx(zeta, rel=1e-9)


# --- exact method, pole placement ----------------------------------------------------------


def test_exact_method_envelope() -> None:
    d = design_poles(0.707, 0.8, 0.02, method="exact")
    assert d.placed_zeta == pytest.approx(0.707, rel=1e-12)
    envelope = math.exp(-d.sigma_rps * 0.8) / math.sqrt(1 - 0.707**2)
    assert envelope == pytest.approx(0.02, rel=1e-12)
    assert d.sigma_rps == pytest.approx(-math.log(0.02 * math.sqrt(1 - 0.707**2)) / 0.8)


def test_design_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="method"):
        design_poles(0.7, 0.8, method="guess")
    for zeta in (0.0, 1.0, 1.5, -0.2):
        with pytest.raises(ValueError, match="zeta"):
            design_poles(zeta, 0.8)
    with pytest.raises(ValueError, match="settling_time_s"):
        design_poles(0.7, 0.0)
    with pytest.raises(ValueError, match="tolerance"):
        design_poles(0.7, 0.8, tolerance=0.0)
    with pytest.raises(ValueError, match="inertia"):
        pd_gains(0.0, design_poles(0.7, 0.8))


@pytest.mark.parametrize("method", ["paper", "exact"])
@pytest.mark.parametrize("inertia", [PAPER_J_ROLL, PAPER_J_YAW, 0.0082, 0.015])
def test_pd_gains_place_the_designed_poles(method: str, inertia: float) -> None:
    d = design_poles(0.707, 0.8, 0.02, method=method)
    kp, kd = pd_gains(inertia, d)
    roots = sorted(np.roots([inertia, kd, kp]), key=lambda z: z.imag, reverse=True)
    np.testing.assert_allclose(roots, d.poles, rtol=1e-10)


@settings(max_examples=100, deadline=None)
@given(
    st.floats(min_value=0.1, max_value=0.95),
    st.floats(min_value=0.1, max_value=5.0),
    st.floats(min_value=1e-4, max_value=10.0),
    st.sampled_from(["paper", "exact"]),
)
def test_pole_placement_property(zeta: float, ts_s: float, inertia: float, method: str) -> None:
    d = design_poles(zeta, ts_s, 0.02, method=method)
    assert d.omega_n_rps == pytest.approx(math.hypot(d.sigma_rps, d.omega_d_rps), rel=1e-12)
    kp, kd = pd_gains(inertia, d)
    roots = sorted(np.roots([inertia, kd, kp]), key=lambda z: z.imag, reverse=True)
    np.testing.assert_allclose(roots, d.poles, rtol=1e-8)


# --- cascade conversion --------------------------------------------------------------------


def test_cascade_from_pd_round_trip() -> None:
    kp, kd, torque_per_us = 37.3814, 7.1211, 0.0025
    c = cascade_from_pd(kp, kd, torque_per_us)
    assert isinstance(c, CascadeGains)
    assert c.angle_p == pytest.approx(kp / kd)
    kd_back = c.rate_p_us_per_dps * torque_per_us * 180.0 / math.pi
    assert kd_back == pytest.approx(kd, rel=1e-12)
    assert c.angle_p * kd_back == pytest.approx(kp, rel=1e-12)
    # the cascade and the PD law give the same torque for any error and rate
    for e_rad, w_rps in ((0.1, 0.0), (-0.2, 1.5), (0.05, -3.0)):
        e_deg, w_dps = math.degrees(e_rad), math.degrees(w_rps)
        tau_cascade = torque_per_us * c.rate_p_us_per_dps * (c.angle_p * e_deg - w_dps)
        assert tau_cascade == pytest.approx(kp * e_rad - kd * w_rps, rel=1e-12)
    with pytest.raises(ValueError, match="torque_per_us_nm"):
        cascade_from_pd(kp, kd, 0.0)


def simulate_cascade(
    inertia: float, gains: CascadeGains, torque_per_us: float, target_deg: float, t_end_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """RK4 of J θ̈ = τ, τ = torque_per_us · Kr·(Ka·(θ_ref − θ) − θ̇) in degrees and µs."""
    dt = 1e-4
    n = round(t_end_s / dt)

    def deriv(theta_deg: float, rate_dps: float) -> tuple[float, float]:
        rate_sp_dps = gains.angle_p * (target_deg - theta_deg)
        u_us = gains.rate_p_us_per_dps * (rate_sp_dps - rate_dps)
        accel_dps2 = math.degrees(torque_per_us * u_us / inertia)
        return rate_dps, accel_dps2

    theta, rate = 0.0, 0.0
    out = np.empty(n + 1)
    out[0] = theta
    for i in range(n):
        k1 = deriv(theta, rate)
        k2 = deriv(theta + 0.5 * dt * k1[0], rate + 0.5 * dt * k1[1])
        k3 = deriv(theta + 0.5 * dt * k2[0], rate + 0.5 * dt * k2[1])
        k4 = deriv(theta + dt * k3[0], rate + dt * k3[1])
        theta += dt / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        rate += dt / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        out[i + 1] = theta
    return np.linspace(0.0, n * dt, n + 1), out


@pytest.mark.parametrize("method", ["paper", "exact"])
@pytest.mark.parametrize(
    ("inertia", "torque_per_us", "target_deg"),
    [(PAPER_J_ROLL, 0.01, 10.0), (0.0082, 0.0009, -10.0), (PAPER_J_YAW, 0.002, 30.0)],
)
def test_cascade_closed_loop_meets_the_design(
    method: str, inertia: float, torque_per_us: float, target_deg: float
) -> None:
    d = design_poles(0.707, 0.8, 0.02, method=method)
    kp, kd = pd_gains(inertia, d)
    gains = cascade_from_pd(kp, kd, torque_per_us)
    t, theta = simulate_cascade(inertia, gains, torque_per_us, target_deg, 3.0)
    m = step_metrics(t, theta, 0.0, 0.0, target_deg, tol=0.02)
    assert m.overshoot_pct == pytest.approx(d.placed_overshoot_pct, rel=0.15)
    assert m.settling_time_s == pytest.approx(d.settling_time_s, rel=0.15)
    assert m.steady_state_error == pytest.approx(0.0, abs=1e-3 * abs(target_deg))
