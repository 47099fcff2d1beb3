"""The experiments users and tests run: each flies the closed loop and returns its figures.

Every scenario takes a :class:`ScenarioConfig` and returns a :class:`ScenarioResult` whose
``figures`` are plain numbers with units in their names (``overshoot_pct``, ``settling_time_s``).
Figures come from the simulator's true state, never from the vehicle's estimate.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

from autopilot.modes import ACRO, STABILIZE
from sim.airframe import f450
from sim.design import cascade_from_pd, design_poles, pd_gains
from sim.metrics import recovery_time_s, rms, rms_error, step_metrics, wrap_deg
from sim.scenarios import missions, navigation
from sim.scenarios.runner import ClosedLoop, ScenarioConfig, Trace, close_loops, open_loop
from sim.world import SimConfig, roll_torque_per_us_nm

HOVER_ALT_M = 2.0
STEP_SETTLED_S = 2.0  # a step is held until it has stayed in its 2 % band this long …
STEP_HOLD_MAX_S = 40.0  # … or this long at most (paper-table6 needs ~25 s for 10°)


def _hold_step(loop: ClosedLoop, signal: list[float], target: float, band: float) -> None:
    """Hold a step until ``signal`` has stayed within ±``band`` of ``target`` for
    STEP_SETTLED_S (at least that long, at most STEP_HOLD_MAX_S)."""
    per_s = round(loop.cfg.control_rate_hz)
    n_settled = round(STEP_SETTLED_S * per_s)
    t_end = loop.t_s + STEP_HOLD_MAX_S
    loop.run_for(STEP_SETTLED_S)
    while loop.t_s < t_end:
        tail = signal[-n_settled:]
        if max(abs(x - target) for x in tail) <= band:
            return
        loop.run_for(0.5)


@dataclass(frozen=True)
class Band:
    """A tolerance band to draw on ``signal``'s axis: ``lo``..``hi`` from ``t0_s`` to ``t1_s``."""

    signal: str
    t0_s: float
    t1_s: float
    lo: float
    hi: float
    label: str


@dataclass
class PlotMarks:
    """What a plot marks besides the signals: instants (a step, the push) and the time the
    figure names (settled, recovered), each with its label; the band it is judged by."""

    events: list[tuple[float, str]] = field(default_factory=list)
    results: list[tuple[float, str]] = field(default_factory=list)
    bands: list[Band] = field(default_factory=list)

    def step(self, signal: str, t0_s: float, t1_s: float, target: float, half_band: float,
             settling_s: float, what: str) -> None:  # fmt: skip
        """A step to ``target`` at ``t0_s``, its 2 % band until ``t1_s`` and its settling."""
        self.events.append((t0_s, what))
        self.bands.append(Band(signal, t0_s, t1_s, target - half_band, target + half_band,
                               "2 % band"))  # fmt: skip
        if math.isfinite(settling_s):
            self.results.append((t0_s + settling_s, f"settled {settling_s:.2f} s"))


@dataclass
class ScenarioResult:
    name: str
    figures: dict[str, float]
    trace: Trace
    plot_signals: tuple[str, ...] = ()
    notes: list[str] = field(default_factory=list)
    marks: PlotMarks = field(default_factory=PlotMarks)


def _hover_start(cfg: ScenarioConfig, sim_config: SimConfig | None = None) -> ClosedLoop:
    loop = open_loop(cfg, sim_config)
    loop.arm()
    loop.takeoff(HOVER_ALT_M)
    return loop


def _step_figures(
    prefix: str, tr: Trace, signal: list[float], t0: float, t1: float, initial: float, target: float
) -> dict[str, float]:
    i0, i1 = tr.window(t0, t1)
    sm = step_metrics(tr.t_s[i0:i1], signal[i0:i1], t0, initial, target)
    return {
        f"{prefix}_overshoot_pct": sm.overshoot_pct,
        f"{prefix}_rise_time_s": sm.rise_time_s,
        f"{prefix}_settling_time_s": sm.settling_time_s,
        f"{prefix}_steady_error_deg": sm.steady_state_error,
    }


def hover(cfg: ScenarioConfig, hold_s: float = 30.0) -> ScenarioResult:
    """Arm, take off in ALT_HOLD to 2 m, hold 30 s: altitude and attitude RMS."""
    loop = _hover_start(cfg)
    t0 = loop.t_s
    loop.run_for(hold_s)
    tr = loop.trace
    i0, i1 = tr.window(t0, t0 + hold_s + 1.0)
    alt = tr.alt_m[i0:i1]
    figures = {
        "hold_alt_m": sum(alt) / len(alt),
        "alt_rms_error_m": rms_error(alt, tr.alt_target_m[i0:i1]),
        "roll_rms_deg": rms(tr.roll_deg[i0:i1]),
        "pitch_rms_deg": rms(tr.pitch_deg[i0:i1]),
        "yaw_drift_deg": float(wrap_deg(tr.yaw_deg[i1 - 1] - tr.yaw_deg[i0])),
        "hover_throttle": loop.hover_throttle(),
    }
    return ScenarioResult("hover", figures, tr, ("alt_m", "roll_deg", "pitch_deg"))


def _angle_step(cfg: ScenarioConfig, axis: str) -> ScenarioResult:
    loop = _hover_start(cfg)
    loop.set_mode(STABILIZE)
    loop.pilot_alt_m = HOVER_ALT_M
    loop.run_for(1.0)
    amax = loop.param("ANGLE_MAX")
    signal = loop.trace.roll_deg if axis == "roll" else loop.trace.pitch_deg
    figures: dict[str, float] = {}
    marks = PlotMarks()
    for size in (10.0, 30.0):
        i_now = len(signal)
        initial = sum(signal[i_now - 40 :]) / 40
        t0 = loop.t_s
        loop.sticks(**{axis: size / amax})
        _hold_step(loop, signal, initial + size, 0.02 * size)
        # The step is measured from the pre-step true attitude: the estimator's small static
        # offset (accelerometer bias) shifts the whole response, it is not a control error.
        prefix = f"step{size:.0f}"
        figures.update(
            _step_figures(prefix, loop.trace, signal, t0, loop.t_s, initial, initial + size)
        )
        marks.step(f"{axis}_deg", t0, loop.t_s, initial + size, 0.02 * size,
                   figures[f"{prefix}_settling_time_s"], f"step {size:+g}°")  # fmt: skip
        loop.sticks(**{axis: 0.0})
        _hold_step(loop, signal, initial, 0.02 * size)
    return ScenarioResult(
        f"step-{axis}", figures, loop.trace, (f"{axis}_deg", f"{axis}_target_deg"), marks=marks
    )


def step_roll(cfg: ScenarioConfig) -> ScenarioResult:
    """10° and 30° roll steps in STABILIZE from hover: overshoot, rise, 2 % settling."""
    return _angle_step(cfg, "roll")


def step_pitch(cfg: ScenarioConfig) -> ScenarioResult:
    """10° and 30° pitch steps in STABILIZE from hover: overshoot, rise, 2 % settling."""
    return _angle_step(cfg, "pitch")


def step_yaw(cfg: ScenarioConfig, size_deg: float = 45.0) -> ScenarioResult:
    """45° heading step in ALT_HOLD from hover: overshoot and settling."""
    loop = _hover_start(cfg)
    tr = loop.trace
    yaw0 = sum(tr.yaw_deg[-40:]) / 40
    t0 = loop.t_s
    loop.set_heading(yaw0 + size_deg)
    # Unwrapped relative to the start heading so a step across ±180° stays continuous.
    rel = _UnwrappedYaw(tr.yaw_deg, yaw0)
    _hold_step(loop, rel, yaw0 + size_deg, 0.02 * size_deg)
    rel = [yaw0 + float(wrap_deg(y - yaw0)) for y in tr.yaw_deg]
    figures = _step_figures("yaw", tr, rel, t0, loop.t_s, yaw0, yaw0 + size_deg)
    marks = PlotMarks()
    target = float(wrap_deg(yaw0 + size_deg))  # the plot shows the heading as flown (wrapped)
    marks.step("yaw_deg", t0, loop.t_s, target, 0.02 * size_deg, figures["yaw_settling_time_s"],
               f"heading step {size_deg:+g}°")  # fmt: skip
    return ScenarioResult("step-yaw", figures, tr, ("yaw_deg", "yaw_target_deg"), marks=marks)


class _UnwrappedYaw:
    """A live view of a yaw trace, unwrapped around a reference (for :func:`_hold_step`)."""

    def __init__(self, yaw_deg: list[float], ref_deg: float) -> None:
        self.yaw_deg = yaw_deg
        self.ref_deg = ref_deg

    def __getitem__(self, index: slice) -> list[float]:
        return [self.ref_deg + float(wrap_deg(y - self.ref_deg)) for y in self.yaw_deg[index]]


def rate_step(
    cfg: ScenarioConfig, rate_dps: float = 90.0, max_hold_s: float = 0.6
) -> ScenarioResult:
    """ACRO, a 90 °/s roll-rate step from hover: overshoot, rise, settling of the roll rate.

    The rate is held until it has stayed in its 2 % band for 0.2 s (at most ``max_hold_s``),
    then reversed for as long to bring the vehicle back near level, then STABILIZE levels it.
    """
    loop = _hover_start(cfg)
    loop.set_mode(ACRO)
    loop.pilot_alt_m = HOVER_ALT_M
    loop.run_for(0.5)
    tr = loop.trace
    initial = sum(tr.p_dps[-40:]) / 40
    t0 = loop.t_s
    stick = rate_dps / loop.param("ACRO_RP_RATE")
    loop.sticks(roll=stick)
    n_band = round(0.2 * cfg.control_rate_hz)
    band = 0.02 * abs(rate_dps - initial)
    loop.run_for(0.2)
    while loop.t_s - t0 < max_hold_s:
        if max(abs(x - rate_dps) for x in tr.p_dps[-n_band:]) <= band:
            break
        loop.run_for(0.05)
    t1 = loop.t_s
    figures = _step_figures("rate", tr, tr.p_dps, t0, t1, initial, rate_dps)
    figures = {k.replace("_steady_error_deg", "_steady_error_dps"): x for k, x in figures.items()}
    marks = PlotMarks()
    marks.step("p_dps", t0, t1, rate_dps, 0.02 * abs(rate_dps - initial),
               figures["rate_settling_time_s"], f"rate step {rate_dps:+g} °/s")  # fmt: skip
    loop.sticks(roll=-stick)
    loop.run_for(t1 - t0)
    loop.sticks(roll=0.0)
    loop.set_mode(STABILIZE)
    loop.run_for(3.0)
    return ScenarioResult("rate-step", figures, tr, ("p_dps", "roll_rate_target_dps"),
                          marks=marks)  # fmt: skip


PUSH_TORQUE_NM = (1.0, 0.0, 0.0)
PUSH_FORCE_N = (0.0, 5.0, 0.0)
PUSH_DURATION_S = 0.1
RECOVERY_BAND_DEG = 0.5


def push(cfg: ScenarioConfig) -> ScenarioResult:
    """The paper's experiment: a shove on a hovering vehicle (0.3 N·m roll + 2 N sideways for
    0.1 s); time until the attitude is back within ±0.5° of level and stays (paper: ≈2.2 s)."""
    loop = _hover_start(cfg)
    t0 = loop.t_s
    loop.push(PUSH_FORCE_N, PUSH_TORQUE_NM, PUSH_DURATION_S)
    loop.run_for(6.0)
    tr = loop.trace
    i0, i1 = tr.window(t0, loop.t_s + 1.0)
    ts = tr.t_s[i0:i1]
    tilt = [
        max(abs(r), abs(p)) for r, p in zip(tr.roll_deg[i0:i1], tr.pitch_deg[i0:i1], strict=True)
    ]
    figures = {
        "recovery_time_s": recovery_time_s(ts, tilt, t0, RECOVERY_BAND_DEG),
        "max_tilt_deg": max(tilt),
        "alt_change_m": max(abs(a - tr.alt_m[i0]) for a in tr.alt_m[i0:i1]),
    }
    b = RECOVERY_BAND_DEG
    marks = PlotMarks(events=[(t0, f"push {PUSH_TORQUE_NM[0]:g} N·m, {PUSH_DURATION_S:g} s")],
                      bands=[Band("roll_deg", t0, ts[-1], -b, b, f"±{b:g}° of level")])  # fmt: skip
    rec = figures["recovery_time_s"]
    if math.isfinite(rec):
        marks.results.append((t0 + rec, f"recovered {rec:.2f} s"))
    return ScenarioResult("push", figures, tr, ("roll_deg", "pitch_deg"), marks=marks)


def wind(
    cfg: ScenarioConfig, speed_mps: float = 5.0, gust_mps: float = 2.0, hold_s: float = 30.0
) -> ScenarioResult:
    """5 m/s wind with gusts on a hovering vehicle: attitude and altitude RMS."""
    loop = _hover_start(
        cfg, SimConfig(wind_speed_mps=speed_mps, wind_from_deg=270.0, gust_mps=gust_mps)
    )
    t0 = loop.t_s
    loop.run_for(hold_s)
    tr = loop.trace
    i0, i1 = tr.window(t0, loop.t_s + 1.0)
    figures = {
        "alt_rms_error_m": rms_error(tr.alt_m[i0:i1], tr.alt_target_m[i0:i1]),
        "roll_rms_deg": rms(tr.roll_deg[i0:i1]),
        "pitch_rms_deg": rms(tr.pitch_deg[i0:i1]),
    }
    return ScenarioResult("wind", figures, tr, ("alt_m", "roll_deg", "pitch_deg"))


def battery(cfg: ScenarioConfig) -> ScenarioResult:
    """Hover until the battery is spent (critical voltage starts the landing): hover time for
    the 2200 and the 4000 mAh pack (paper: 8–10 min and ~18 min), or for the one pack
    ``--battery-mah`` names when it is not the default."""
    figures: dict[str, float] = {}
    trace = Trace()
    packs = (
        (2200.0, 4000.0) if cfg.battery_mah == ScenarioConfig.battery_mah else (cfg.battery_mah,)
    )
    for mah in packs:
        loop = open_loop(replace(cfg, battery_mah=mah))
        loop.record_every = 0
        loop.arm()
        loop.takeoff(HOVER_ALT_M)
        t0 = loop.t_s
        loop.record_every = 400
        loop.run_until(loop.battery_critical, 40 * 60.0, "battery critical")
        t_spent = loop.t_s
        loop.run_until(lambda loop=loop: not loop.armed(), 60.0, "landing and disarm")
        truth = loop.sim.truth()
        loop.close()
        figures[f"hover_time_{mah:.0f}mah_min"] = (t_spent - t0) / 60.0
        figures[f"consumed_{mah:.0f}mah"] = truth.battery_consumed_mah
        if mah == cfg.battery_mah:
            trace = loop.trace
    return ScenarioResult("battery", figures, trace, ("battery_v", "alt_m"))


def saturation(cfg: ScenarioConfig, roll_deg: float = 20.0) -> ScenarioResult:
    """Full yaw stick with a large roll command near full throttle (STABILIZE): roll tracking
    is kept (mixer: roll/pitch first, yaw gets the headroom left, throttle last)."""
    loop = _hover_start(cfg)
    loop.set_mode(STABILIZE)
    loop.run_for(1.0)
    tr = loop.trace
    initial = sum(tr.roll_deg[-40:]) / 40
    loop.sticks(throttle=0.95, yaw=1.0)
    loop.run_for(0.5)
    t0 = loop.t_s
    loop.sticks(roll=roll_deg / loop.param("ANGLE_MAX"))
    loop.run_for(2.0)
    i0, i1 = tr.window(t0 + 0.5, loop.t_s + 1.0)
    figures = _step_figures("roll", tr, tr.roll_deg, t0, loop.t_s, initial, initial + roll_deg)
    figures["roll_tracking_rms_deg"] = rms_error(tr.roll_deg[i0:i1], initial + roll_deg)
    sat = sum(1 for pwm in tr.motor_pwm_us[i0:i1] if max(pwm) >= 1899.0)
    figures["saturated_pct"] = 100.0 * sat / max(1, i1 - i0)
    figures["yaw_rate_dps"] = sum(tr.r_dps[i0:i1]) / max(1, i1 - i0)
    marks = PlotMarks()
    marks.step("roll_deg", t0, loop.t_s, initial + roll_deg, 0.02 * roll_deg,
               figures["roll_settling_time_s"], f"roll step {roll_deg:+g}°")  # fmt: skip
    loop.sticks(roll=0.0, yaw=0.0, throttle=0.5)
    return ScenarioResult("saturation", figures, tr, ("roll_deg", "roll_target_deg", "r_dps"),
                          marks=marks)  # fmt: skip


def design(cfg: ScenarioConfig) -> ScenarioResult:
    """The paper's Sect. 8.1 pole placement on our airframe: ζ = 0.707, Ts = 0.8 s, 2 % →
    PD gains as in Table 5, flown as the cascade (angle P = Kp/Kd, rate P = Kd), 10° roll step."""
    pole = design_poles(0.707, 0.8, 0.02, method="paper")
    sim_cfg = SimConfig(battery_mah=cfg.battery_mah)
    jx = f450(int(cfg.battery_mah)).jx_kgm2
    kp, kd = pd_gains(jx, pole)
    gains = cascade_from_pd(kp, kd, roll_torque_per_us_nm(sim_cfg))
    params = dict(cfg.params)
    for ax in ("RLL", "PIT"):
        params.update(
            {
                f"ANG_{ax}_P": gains.angle_p,
                f"RAT_{ax}_P": gains.rate_p_us_per_dps,
                f"RAT_{ax}_I": 0.0,
                f"RAT_{ax}_D": 0.0,
            }
        )
    loop = _hover_start(replace(cfg, params=params))
    loop.set_mode(STABILIZE)
    loop.pilot_alt_m = HOVER_ALT_M
    loop.run_for(1.0)
    tr = loop.trace
    initial = sum(tr.roll_deg[-40:]) / 40
    t0 = loop.t_s
    loop.sticks(roll=10.0 / loop.param("ANGLE_MAX"))
    loop.run_for(4.0)
    figures = {
        "design_kp_nm_per_rad": kp,
        "design_kd_nms_per_rad": kd,
        "design_omega_n_rps": pole.omega_n_rps,
        "angle_p": gains.angle_p,
        "rate_p_us_per_dps": gains.rate_p_us_per_dps,
        "design_overshoot_pct": pole.placed_overshoot_pct,
        "design_settling_time_s": 0.8,
    }
    figures.update(_step_figures("step10", tr, tr.roll_deg, t0, loop.t_s, initial, initial + 10.0))
    marks = PlotMarks()
    marks.step("roll_deg", t0, loop.t_s, initial + 10.0, 0.2, figures["step10_settling_time_s"],
               "roll step +10°")  # fmt: skip
    return ScenarioResult("design", figures, tr, ("roll_deg", "roll_target_deg"), marks=marks)


SCENARIOS: dict[str, Callable[[ScenarioConfig], ScenarioResult]] = {
    "hover": hover,
    "step-roll": step_roll,
    "step-pitch": step_pitch,
    "step-yaw": step_yaw,
    "rate-step": rate_step,
    "push": push,
    "wind": wind,
    "battery": battery,
    "saturation": saturation,
    "design": design,
}
SCENARIOS.update(navigation.SCENARIOS)
SCENARIOS.update(missions.SCENARIOS)


def run(name: str, cfg: ScenarioConfig) -> ScenarioResult:
    try:
        fn = SCENARIOS[name]
    except KeyError:
        raise KeyError(f"unknown scenario {name!r}; known: {', '.join(SCENARIOS)}") from None
    try:
        result = fn(cfg)
    finally:
        close_loops()
    result.figures = {
        k: (round(x, 6) if math.isfinite(x) else x) for k, x in result.figures.items()
    }
    return result
