"""The flight-core targets, flown: every scenario of the catalog on the ``tuned`` preset (noise and
motor lag on, seed 0) meets its figure with a margin, and the paper's Table 6 gains fly every
scenario (but the battery one) stably, only much slower.

Each scenario is flown once per preset for the whole module (``_flown`` is cached).
"""

from __future__ import annotations

import functools
import math

import pytest

from sim.airframe import f450
from sim.design import cascade_from_pd, design_poles, pd_gains
from sim.scenarios.catalog import SCENARIOS, ScenarioResult, run
from sim.scenarios.missions import SCENARIOS as MISSION_SCENARIOS
from sim.scenarios.navigation import SCENARIOS as NAV_SCENARIOS
from sim.scenarios.runner import ScenarioConfig
from sim.world import SimConfig, roll_torque_per_us_nm

TUNED = "tuned"
PAPER = "paper-table6"
# battery flies ~30 min of sim time; the position and mission scenarios land (their goals:
# tests/test_nav_scenarios.py, tests/test_mission_scenarios.py)
FLOWN = tuple(
    n for n in SCENARIOS if n != "battery" and n not in NAV_SCENARIOS and n not in MISSION_SCENARIOS
)


@functools.cache
def _flown(name: str, preset: str) -> ScenarioResult:
    return run(name, ScenarioConfig(preset=preset))


def fig(name: str, preset: str = TUNED) -> dict[str, float]:
    return _flown(name, preset).figures


def finite(x: float) -> bool:
    return isinstance(x, float | int) and math.isfinite(x)


def test_the_default_config_is_the_one_the_targets_are_for() -> None:
    cfg = ScenarioConfig()
    assert (cfg.preset, cfg.seed, cfg.noise, cfg.motor_lag) == (TUNED, 0, True, True)


# --- tuned: the targets --------------------------------------------------------------


@pytest.mark.parametrize("name", ["step-roll", "step-pitch"])
def test_angle_steps_meet_the_paper_design_targets(name: str) -> None:
    f = fig(name)
    # 10°: the paper's own spec (ζ = 0.707 → 4.32 % overshoot, 2 % settling in 0.8 s) and better
    assert finite(f["step10_overshoot_pct"]) and f["step10_overshoot_pct"] <= 4.32, f
    assert finite(f["step10_settling_time_s"]) and f["step10_settling_time_s"] <= 0.25, f
    # 30°: a large step, still crisp
    assert finite(f["step30_overshoot_pct"]) and f["step30_overshoot_pct"] <= 5.0, f
    assert finite(f["step30_settling_time_s"]) and f["step30_settling_time_s"] <= 0.5, f
    for size in ("step10", "step30"):
        assert finite(f[f"{size}_rise_time_s"]) and f[f"{size}_rise_time_s"] > 0.0, f
        assert abs(f[f"{size}_steady_error_deg"]) < 1.0, f


def test_yaw_step() -> None:
    f = fig("step-yaw")
    assert finite(f["yaw_overshoot_pct"]) and f["yaw_overshoot_pct"] <= 5.0, f
    assert finite(f["yaw_settling_time_s"]) and f["yaw_settling_time_s"] <= 1.5, f
    assert abs(f["yaw_steady_error_deg"]) < 2.0, f


def test_push_recovery() -> None:
    f = fig("push")
    assert finite(f["recovery_time_s"]) and 0.0 <= f["recovery_time_s"] <= 0.4, f
    assert f["max_tilt_deg"] > 0.5, f"the push did not disturb the vehicle: {f}"
    assert f["alt_change_m"] < 0.5, f


def test_hover_holds_height() -> None:
    f = fig("hover")
    assert finite(f["alt_rms_error_m"]) and f["alt_rms_error_m"] <= 0.05, f
    assert f["hold_alt_m"] == pytest.approx(2.0, abs=0.2), f
    assert f["roll_rms_deg"] < 2.0 and f["pitch_rms_deg"] < 2.0, f


def test_wind_holds_height() -> None:
    f = fig("wind")
    assert finite(f["alt_rms_error_m"]) and f["alt_rms_error_m"] <= 0.20, f
    assert f["roll_rms_deg"] < 10.0 and f["pitch_rms_deg"] < 10.0, f


def test_rate_step() -> None:
    f = fig("rate-step")
    assert finite(f["rate_settling_time_s"]), f
    assert finite(f["rate_overshoot_pct"]) and f["rate_overshoot_pct"] < 10.0, f
    assert finite(f["rate_rise_time_s"]) and f["rate_rise_time_s"] > 0.0, f


def test_saturation_keeps_roll_tracking() -> None:
    f = fig("saturation")
    assert f["saturated_pct"] > 50.0, f"the mixer did not saturate, the test proves nothing: {f}"
    assert finite(f["roll_tracking_rms_deg"]) and f["roll_tracking_rms_deg"] < 1.0, f
    assert finite(f["roll_overshoot_pct"]) and f["roll_overshoot_pct"] < 10.0, f
    assert f["yaw_rate_dps"] > 0.0, f"full right yaw stick, yet no right yaw: {f}"


def test_design_figures_are_the_pole_placement() -> None:
    f = fig("design")
    pole = design_poles(0.707, 0.8, 0.02, method="paper")
    assert pole.omega_n_rps == pytest.approx(7.2453, abs=1e-4)
    assert f["design_omega_n_rps"] == pytest.approx(7.2453, abs=1e-4)
    assert f["design_omega_n_rps"] == pytest.approx(pole.omega_n_rps, abs=1e-6)
    kp, kd = pd_gains(f450(2200).jx_kgm2, pole)
    gains = cascade_from_pd(kp, kd, roll_torque_per_us_nm(SimConfig()))
    # the figures are rounded to 6 decimals
    assert f["design_kp_nm_per_rad"] == pytest.approx(kp, abs=2e-6)
    assert f["design_kd_nms_per_rad"] == pytest.approx(kd, abs=2e-6)
    assert f["angle_p"] == pytest.approx(gains.angle_p, abs=2e-6)
    assert f["rate_p_us_per_dps"] == pytest.approx(gains.rate_p_us_per_dps, abs=2e-6)
    assert f["design_overshoot_pct"] == pytest.approx(pole.placed_overshoot_pct, abs=1e-6)
    assert f["design_settling_time_s"] == 0.8
    # J s² + Kd s + Kp has its poles where they were placed
    jx = f450(2200).jx_kgm2
    assert kp / jx == pytest.approx(pole.omega_n_rps**2, rel=1e-9)
    assert kd / (2.0 * jx) == pytest.approx(pole.sigma_rps, rel=1e-9)


def test_design_gains_fly_stably() -> None:
    result = _flown("design", TUNED)
    f = result.figures
    assert finite(f["step10_rise_time_s"]) and f["step10_rise_time_s"] > 0.0, f
    assert finite(f["step10_overshoot_pct"]) and f["step10_overshoot_pct"] < 25.0, f
    tr = result.trace
    assert max(abs(r) for r in tr.roll_deg) < 20.0
    assert all(math.isfinite(r) for r in tr.roll_deg)


def test_tuned_figures_are_finite_where_expected() -> None:
    """Only figures a scenario cannot define may be nan: the saturation roll never stays in a
    2 % band under full yaw, the design gains (no I) keep a steady error."""
    allowed_nan = {("saturation", "roll_settling_time_s"), ("design", "step10_settling_time_s")}
    for name in FLOWN:
        for key, value in fig(name).items():
            if (name, key) not in allowed_nan:
                assert finite(value), f"{name}: {key} = {value}"


# --- paper-table6: stable everywhere, much slower --------------------------------------------

_TIMING = ("_rise_time_s", "_settling_time_s")
# These scenarios hold their step for a bounded time sized for the tuned gains (rate-step its
# rate step about a second, saturation its roll step 2 s); the paper's slow gains do not rise or
# settle within it, so some timing figures are nan for paper-table6 while the tuned ones are
# finite. Those two are left out of the timing check (their stability is checked above).
_SHORT_RECORD = {"rate-step", "saturation"}


@pytest.mark.parametrize("name", FLOWN)
def test_paper_preset_flies_every_scenario_stably(name: str) -> None:
    paper, tuned = _flown(name, PAPER), _flown(name, TUNED)
    assert paper.figures.keys() == tuned.figures.keys()
    for key, t_value in tuned.figures.items():
        if finite(t_value) and not key.endswith(_TIMING):
            assert finite(paper.figures[key]), f"{name}: {key} = {paper.figures[key]}"
    tr = paper.trace
    for series in (tr.roll_deg, tr.pitch_deg, tr.p_dps, tr.q_dps, tr.r_dps, tr.alt_m):
        assert all(math.isfinite(x) for x in series)
    assert all(1100.0 <= p <= 1900.0 for pwm in tr.motor_pwm_us for p in pwm)
    airborne = next(i for i, a in enumerate(tr.alt_m) if a > 1.0)  # take-off done
    tilt = [max(abs(r), abs(p)) for r, p in zip(tr.roll_deg, tr.pitch_deg, strict=True)]
    assert max(tilt[airborne:]) < 75.0, f"{name}: tilted {max(tilt[airborne:]):.0f}°"
    assert min(tr.alt_m[airborne:]) > 0.3, f"{name}: hit the ground at {min(tr.alt_m):.2f} m"


@pytest.mark.parametrize("name", [n for n in FLOWN if n not in _SHORT_RECORD])
def test_paper_preset_timing_figures_are_finite_where_tuned_are(name: str) -> None:
    paper, tuned = _flown(name, PAPER), _flown(name, TUNED)
    for key, t_value in tuned.figures.items():
        if finite(t_value) and key.endswith(_TIMING):
            assert finite(paper.figures[key]), f"{name}: {key} = {paper.figures[key]}"


@pytest.mark.parametrize(
    ("name", "key"),
    [
        ("step-roll", "step10_settling_time_s"),
        ("step-roll", "step30_settling_time_s"),
        ("step-pitch", "step10_settling_time_s"),
        ("step-pitch", "step30_settling_time_s"),
        ("step-yaw", "yaw_settling_time_s"),
    ],
)
def test_paper_preset_steps_settle_but_much_slower(name: str, key: str) -> None:
    paper, tuned = fig(name, PAPER)[key], fig(name, TUNED)[key]
    assert finite(paper), f"{name}: paper-table6 {key} = {paper}"
    assert finite(tuned) and tuned > 0.0
    assert paper > 2.0 * tuned, f"{name}: paper-table6 {key} {paper} vs tuned {tuned}"


def test_paper_preset_is_slower_to_recover_from_a_push() -> None:
    paper, tuned = fig("push", PAPER), fig("push", TUNED)
    assert finite(paper["recovery_time_s"])
    assert paper["recovery_time_s"] > 2.0 * tuned["recovery_time_s"]
    assert paper["max_tilt_deg"] > tuned["max_tilt_deg"]
