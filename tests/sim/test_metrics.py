"""Tests of sim.metrics on analytic responses, edge cases and properties."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim.metrics import (
    StepMetrics,
    recovery_time_s,
    rms,
    rms_error,
    step_metrics,
    wrap_deg,
)


def first_order(t_s: np.ndarray, tau_s: float) -> np.ndarray:
    return 1.0 - np.exp(-t_s / tau_s)


def second_order(t_s: np.ndarray, zeta: float, omega_n_rps: float) -> np.ndarray:
    sigma = zeta * omega_n_rps
    omega_d = omega_n_rps * math.sqrt(1.0 - zeta * zeta)
    return 1.0 - np.exp(-sigma * t_s) * (
        np.cos(omega_d * t_s) + sigma / omega_d * np.sin(omega_d * t_s)
    )


# --- analytic responses -------------------------------------------------------------------


@pytest.mark.parametrize("tau_s", [0.05, 0.3, 2.0])
def test_first_order_rise_and_settling(tau_s: float) -> None:
    t = np.linspace(0.0, 12.0 * tau_s, 20001)
    m = step_metrics(t, first_order(t, tau_s), 0.0, 0.0, 1.0)
    assert isinstance(m, StepMetrics)
    assert m.step_size == 1.0
    assert m.overshoot_pct == 0.0
    assert m.rise_time_s == pytest.approx(math.log(9.0) * tau_s, rel=1e-5)  # 2.197 τ
    assert m.rise_time_s == pytest.approx(2.197 * tau_s, rel=1e-3)
    assert m.settling_time_s == pytest.approx(math.log(50.0) * tau_s, rel=1e-5)  # 3.912 τ
    assert m.settling_time_s == pytest.approx(3.912 * tau_s, rel=1e-3)
    assert m.steady_state_error == pytest.approx(0.0, abs=1e-4)


def test_first_order_5pct_band() -> None:
    t = np.linspace(0.0, 10.0, 20001)
    m = step_metrics(t, first_order(t, 1.0), 0.0, 0.0, 1.0, tol=0.05)
    assert m.settling_time_s == pytest.approx(math.log(20.0), rel=1e-5)


def test_second_order_zeta_0707_overshoot() -> None:
    omega_n = 7.0
    t = np.linspace(0.0, 4.0, 40001)
    m = step_metrics(t, second_order(t, 0.707, omega_n), 0.0, 0.0, 1.0)
    assert m.overshoot_pct == pytest.approx(4.32, abs=0.01)
    omega_d = omega_n * math.sqrt(1 - 0.707**2)
    assert m.peak_time_s == pytest.approx(math.pi / omega_d, abs=2e-4)
    # the 4.3 % peak leaves the 2 % band; the response settles when it falls back through 1.02
    lo, hi = math.pi / omega_d, 2 * math.pi / omega_d
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if second_order(np.array([mid]), 0.707, omega_n)[0] > 1.02 else (lo, mid)
    assert m.settling_time_s == pytest.approx(lo, abs=1e-6)


def test_lists_and_arrays_agree() -> None:
    t = np.linspace(0.0, 3.0, 601)
    y = second_order(t, 0.5, 5.0)
    assert step_metrics(list(t), list(y), 0.0, 0.0, 1.0) == step_metrics(t, y, 0.0, 0.0, 1.0)


# --- signs, offsets, steps in the middle -------------------------------------------------


def test_negative_step_of_ten_degrees() -> None:
    t = np.linspace(0.0, 3.0, 30001)
    x = second_order(t, 0.5, 6.0)
    y_deg = 0.0 - 10.0 * x  # from 0° to −10°
    pos = step_metrics(t, x, 0.0, 0.0, 1.0)
    neg = step_metrics(t, y_deg, 0.0, 0.0, -10.0)
    assert neg.step_size == -10.0
    assert neg.overshoot_pct == pytest.approx(pos.overshoot_pct, rel=1e-9)
    assert neg.overshoot_pct == pytest.approx(16.30, abs=0.01)  # ζ = 0.5
    assert neg.rise_time_s == pytest.approx(pos.rise_time_s, rel=1e-9)
    assert neg.settling_time_s == pytest.approx(pos.settling_time_s, rel=1e-9)
    assert neg.peak_time_s == pytest.approx(pos.peak_time_s, rel=1e-9)
    # target − y is in degrees: −10·(1 − x)
    assert neg.steady_state_error == pytest.approx(-10.0 * pos.steady_state_error, abs=1e-9)


def test_undershoot_against_the_step_is_not_overshoot() -> None:
    t = np.linspace(0.0, 5.0, 5001)
    y = first_order(t, 0.5) - 0.3 * np.exp(-5 * t) * np.sin(8 * t) * (t < 0.4)
    m = step_metrics(t, y, 0.0, 0.0, 1.0)
    assert m.overshoot_pct == 0.0


def test_step_in_the_middle_of_a_record() -> None:
    tau = 0.2
    t = np.linspace(0.0, 6.0, 60001)
    t_step = 2.0
    y = np.where(t < t_step, 5.0, 5.0 + 3.0 * first_order(t - t_step, tau))
    # noise before the step must not matter
    y = y + np.where(t < t_step, 0.5 * np.sin(40 * t), 0.0)
    m = step_metrics(t, y, t_step, 5.0, 8.0)
    assert m.rise_time_s == pytest.approx(math.log(9.0) * tau, rel=1e-4)
    assert m.settling_time_s == pytest.approx(math.log(50.0) * tau, rel=1e-4)
    assert m.overshoot_pct == 0.0


def test_steady_state_error_and_window() -> None:
    t = np.linspace(0.0, 10.0, 1001)
    y = np.where(t < 9.0, 0.95, 0.9)  # settles short, then sags in the last second
    m = step_metrics(t, y, 0.0, 0.0, 1.0)
    assert m.steady_state_error == pytest.approx(0.1, abs=1e-12)
    m2 = step_metrics(t, y, 0.0, 0.0, 1.0, steady_state_window_s=5.0)
    assert m2.steady_state_error == pytest.approx(np.mean(1.0 - y[t >= 5.0]))


# --- records that do not settle, noise -------------------------------------------------


def test_response_that_never_settles() -> None:
    t = np.linspace(0.0, 10.0, 2001)
    y = 1.0 + 0.2 * np.sin(3.0 * t)  # oscillates around the target forever
    m = step_metrics(t, y, 0.0, 0.0, 1.0)
    assert math.isnan(m.settling_time_s)
    assert m.overshoot_pct == pytest.approx(20.0, abs=0.01)


def test_record_that_ends_before_rising() -> None:
    t = np.linspace(0.0, 0.1, 11)
    y = first_order(t, 1.0)  # reaches ~9.5 %
    m = step_metrics(t, y, 0.0, 0.0, 1.0)
    assert math.isnan(m.rise_time_s)
    assert math.isnan(m.settling_time_s)
    assert m.overshoot_pct == 0.0


def test_record_that_ends_between_10_and_90_pct() -> None:
    t = np.linspace(0.0, 1.0, 101)
    m = step_metrics(t, first_order(t, 1.0), 0.0, 0.0, 1.0)
    assert math.isnan(m.rise_time_s)


def test_settling_uses_the_last_exit_under_noise() -> None:
    rng = np.random.default_rng(1)
    t = np.linspace(0.0, 5.0, 5001)
    y = first_order(t, 0.2) + rng.normal(0.0, 0.003, t.size)
    y[(t > 2.9) & (t < 3.0)] += 0.05  # a late glitch out of the 2 % band
    m = step_metrics(t, y, 0.0, 0.0, 1.0)
    assert 2.999 <= m.settling_time_s <= 3.0


def test_never_leaves_the_band() -> None:
    t = np.linspace(0.0, 1.0, 11)
    m = step_metrics(t, np.ones_like(t), 0.0, 0.0, 1.0)
    assert m.settling_time_s == 0.0
    assert m.rise_time_s == 0.0


# --- input validation ---------------------------------------------------------------------


def test_nan_sample_raises_clearly() -> None:
    t = np.linspace(0.0, 1.0, 11)
    y = first_order(t, 0.2)
    y[4] = np.nan
    with pytest.raises(ValueError, match=r"y has a non-finite sample \(nan\) at index 4"):
        step_metrics(t, y, 0.0, 0.0, 1.0)
    with pytest.raises(ValueError, match="t_s has a non-finite"):
        step_metrics([0.0, math.nan], [0.0, 1.0], 0.0, 0.0, 1.0)
    with pytest.raises(ValueError, match="non-finite"):
        recovery_time_s(t, y, 0.0, 0.1)
    with pytest.raises(ValueError, match="non-finite"):
        rms([1.0, math.nan])


@pytest.mark.parametrize(
    ("t", "y", "kwargs", "match"),
    [
        ([0.0, 1.0], [0.0], {}, "differ in length"),
        ([], [], {}, "empty"),
        ([0.0, 1.0, 1.0], [0.0, 1.0, 1.0], {}, "strictly increasing"),
        ([0.0, 1.0], [0.0, 1.0], {"target": 0.0}, "size 0"),
        ([0.0, 1.0], [0.0, 1.0], {"t_step_s": 2.0}, "no samples at or after"),
        ([0.0, 1.0], [0.0, 1.0], {"tol": 0.0}, "tol"),
    ],
)
def test_bad_inputs(t: list, y: list, kwargs: dict, match: str) -> None:
    args = {"t_step_s": 0.0, "initial": 0.0, "target": 1.0} | kwargs
    with pytest.raises(ValueError, match=match):
        step_metrics(t, y, **args)


# --- rms, recovery, wrap -------------------------------------------------------------------


def test_rms_and_rms_error() -> None:
    assert rms([3.0, -3.0, 3.0, -3.0]) == pytest.approx(3.0)
    assert rms(np.sin(np.linspace(0, 2 * np.pi, 100001))) == pytest.approx(1 / math.sqrt(2), 1e-4)
    assert rms_error([1.0, 2.0, 3.0], 2.0) == pytest.approx(math.sqrt(2 / 3))
    assert rms_error([1.0, 2.0, 3.0], [1.0, 2.0, 3.0]) == 0.0
    with pytest.raises(ValueError):
        rms([])
    with pytest.raises(ValueError, match="reference"):
        rms_error([1.0, 2.0, 3.0], [1.0, 2.0])


def test_recovery_time_after_a_push() -> None:
    t = np.linspace(0.0, 6.0, 60001)
    t_push = 1.0
    # a decaying roll excursion in degrees after a push at t = 1 s
    y = np.where(t < t_push, 0.0, 20.0 * np.exp(-(t - t_push) / 0.5) * np.cos(3 * (t - t_push)))
    r = recovery_time_s(t, y, t_push, band=2.0)
    # the envelope 20·e^{−t/0.5} reaches 2 at 0.5·ln 10; the cosine makes it a little earlier
    assert 0.8 < r < 0.5 * math.log(10.0) + 1e-3
    assert abs(y[t >= t_push + r + 1e-3]).max() <= 2.0
    assert abs(y[(t >= t_push + r - 0.01) & (t < t_push + r)]).max() > 2.0


def test_recovery_time_edge_cases() -> None:
    t = np.linspace(0.0, 2.0, 201)
    assert recovery_time_s(t, 0.1 * np.sin(t), 0.5, band=1.0) == 0.0  # never left
    assert math.isnan(recovery_time_s(t, 5.0 + 0 * t, 0.5, band=1.0))  # never came back
    y = np.where(t < 1.0, 10.0, 0.0)
    assert recovery_time_s(t, y, 0.5, band=1.0) == pytest.approx(0.5 - 0.01 * 0.1, abs=1e-9)
    ref = np.full_like(t, 10.0)
    assert recovery_time_s(t, y + 10.0, 0.5, band=1.0, reference=ref) == pytest.approx(
        recovery_time_s(t, y, 0.5, band=1.0)
    )


def test_wrap_deg() -> None:
    assert wrap_deg(180.0) == 180.0
    assert wrap_deg(-180.0) == 180.0
    assert wrap_deg(190.0) == pytest.approx(-170.0)
    assert wrap_deg(-190.0) == pytest.approx(170.0)
    assert wrap_deg(720.0) == 0.0
    assert isinstance(wrap_deg(10), float)
    out = wrap_deg([0.0, 359.0, -359.0, 540.0])
    assert isinstance(out, np.ndarray)
    np.testing.assert_allclose(out, [0.0, -1.0, 1.0, 180.0])


@given(st.floats(min_value=-1e6, max_value=1e6, allow_nan=False))
def test_wrap_deg_range_and_congruence(a: float) -> None:
    w = wrap_deg(a)
    assert -180.0 < w <= 180.0
    k = (a - w) / 360.0
    assert k == pytest.approx(round(k), abs=1e-9)


# --- properties ----------------------------------------------------------------------------

responses = st.fixed_dictionaries(
    {
        "zeta": st.floats(min_value=0.1, max_value=0.95),
        "omega_n": st.floats(min_value=1.0, max_value=30.0),
        "duration_s": st.floats(min_value=0.2, max_value=6.0),
        "noise": st.floats(min_value=0.0, max_value=0.02),
        "seed": st.integers(min_value=0, max_value=2**32 - 1),
        "initial": st.floats(min_value=-50.0, max_value=50.0),
        "step": st.floats(min_value=0.1, max_value=50.0)
        | st.floats(min_value=-50.0, max_value=-0.1),
        "t_step_s": st.floats(min_value=0.0, max_value=2.0),
    }
)


def make_record(p: dict) -> tuple[np.ndarray, np.ndarray]:
    t = np.linspace(0.0, p["t_step_s"] + p["duration_s"], 801)
    tau = np.clip(t - p["t_step_s"], 0.0, None)
    x = second_order(tau, p["zeta"], p["omega_n"])
    x = x + np.random.default_rng(p["seed"]).normal(0.0, p["noise"], t.size)
    return t, p["initial"] + p["step"] * x


def close(a: float, b: float, rel: float = 1e-6, abs_: float = 1e-9) -> bool:
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return math.isclose(a, b, rel_tol=rel, abs_tol=abs_)


@settings(max_examples=150, deadline=None)
@given(responses)
def test_overshoot_is_never_negative(p: dict) -> None:
    t, y = make_record(p)
    m = step_metrics(t, y, p["t_step_s"], p["initial"], p["initial"] + p["step"])
    assert m.overshoot_pct >= 0.0
    assert m.peak_time_s >= 0.0
    assert math.isnan(m.settling_time_s) or m.settling_time_s >= 0.0
    assert math.isnan(m.rise_time_s) or m.rise_time_s >= 0.0


@settings(max_examples=150, deadline=None)
@given(responses, st.floats(min_value=1e-3, max_value=1e3))
def test_scale_invariance(p: dict, k: float) -> None:
    t, y = make_record(p)
    target = p["initial"] + p["step"]
    a = step_metrics(t, y, p["t_step_s"], p["initial"], target)
    b = step_metrics(t, k * y, p["t_step_s"], k * p["initial"], k * target)
    assert close(a.overshoot_pct, b.overshoot_pct, abs_=1e-6)
    assert close(a.rise_time_s, b.rise_time_s)
    assert close(a.settling_time_s, b.settling_time_s)
    assert close(a.peak_time_s, b.peak_time_s)
    assert close(k * a.step_size, b.step_size)


@settings(max_examples=150, deadline=None)
@given(responses, st.floats(min_value=-1e3, max_value=1e3))
def test_time_shift_invariance(p: dict, shift_s: float) -> None:
    t, y = make_record(p)
    target = p["initial"] + p["step"]
    a = step_metrics(t, y, p["t_step_s"], p["initial"], target)
    b = step_metrics(t + shift_s, y, p["t_step_s"] + shift_s, p["initial"], target)
    assert close(a.overshoot_pct, b.overshoot_pct)
    assert close(a.rise_time_s, b.rise_time_s, abs_=1e-9)
    assert close(a.settling_time_s, b.settling_time_s, abs_=1e-9)
    assert close(a.peak_time_s, b.peak_time_s, abs_=1e-9)
    # a rounding of t + shift may move one sample across the window edge: allow for it
    assert close(a.steady_state_error, b.steady_state_error, abs_=0.02 * abs(p["step"]))
