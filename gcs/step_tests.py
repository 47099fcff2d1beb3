"""Step tests of the tuning screen, the pure part (no Textual): a test, and its verdict from the
telemetry the GCS recorded.

* A **stick step** (roll, pitch: a held stick; yaw: a CONDITION_YAW heading step) is judged
  against the vehicle's own reported target (ATTITUDE_TARGET), whatever the vehicle: the GCS's
  request (stick × ANGLE_MAX) is not what the vehicle flies — ArduCopter applies its RC dead
  zone (9.15° for a 10° request) and shapes the input. The step starts when the reported target
  starts to move, its size is where the target ends up; overshoot, 10–90 % rise and settling
  (±5 %) of the attitude follow from :func:`sim.metrics.step_metrics`. A target that does not
  move is **no response** (a verdict of its own: nothing to judge, e.g. ArduCopter ACKs a
  CONDITION_YAW in ALT_HOLD and ignores it).
* A **push** (the sim's torque kick) is reported as the ``push`` scenario reports it
  (:func:`sim.scenarios.catalog.push`): the time until the attitude is back within ±0.5° of
  where it was and stays (:func:`sim.metrics.recovery_time_s`), and the largest tilt.

Every verdict also carries the largest body rate (°/s), what the rate view shows as its peak.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

from sim.metrics import recovery_time_s, step_metrics, wrap_deg

MIN_SAMPLES = 8  # fewer samples in the test window: no result
MIN_COVER = 0.5  # the samples must cover at least this fraction of the window
SETTLE_TOL = 0.05  # settling band: ±5 % of the step (attitude telemetry is noisy)
FINAL_FRACTION = 0.25  # the target's level: the median of its last quarter of the window
START_FRACTION = 0.02  # the step starts when the target has left its level by 2 % of the step
NO_RESPONSE_S = 1.0  # a target still where it was this long after the request: no response
NO_RESPONSE_FRACTION = 0.1  # … i.e. moved by less than 10 % of the request
NO_RESPONSE_MIN_DEG = 0.3  # … or by less than this
PUSH_BAND_DEG = 0.5  # the push scenario's recovery band
PUSH_MIN_DEG = 0.2  # a push that tilted the vehicle less than this did not happen
PRE_S = 0.5  # history kept before the step (the target's level before it)

Series = tuple[Sequence[float], Sequence[float]]  # (times s, values)


@dataclass
class StepTest:
    """One test on ``axis``, requested at ``t0_s`` (the link's clock) and watched ``hold_s``.

    ``kind`` "stick": the GCS asked for ``requested_deg`` (an attitude, yaw: a heading) from
    ``initial_deg``; "push": a torque knocks the attitude off ``initial_deg``. ``command``: the
    MAV_CMD whose ACK can refuse the test (0: none, RC override has no ACK); ``results_seen``:
    the link's result count when it was sent (its ACK comes after)."""

    axis: str
    size_deg: float
    t0_s: float
    hold_s: float
    initial_deg: float
    requested_deg: float
    kind: Literal["stick", "push"] = "stick"
    command: int = 0
    results_seen: int = 0

    @property
    def signal(self) -> str:
        """The VehicleView history the test is judged on."""
        return f"{self.axis}_deg"

    @property
    def target_signal(self) -> str:
        return f"{self.axis}_target_deg"

    @property
    def rate_signal(self) -> str:
        return {"roll": "p_dps", "pitch": "q_dps", "yaw": "r_dps"}[self.axis]

    def done(self, now_s: float) -> bool:
        return now_s >= self.t0_s + self.hold_s


@dataclass(frozen=True)
class StepResult:
    """A stick step: times in s from when the vehicle's target started to move; ``peak_deg`` the
    largest attitude reached, ``peak_rate_dps`` the largest body rate on the axis (signed);
    ``target_deg`` where the vehicle's reported target went, ``requested_deg`` what was asked."""

    overshoot_pct: float
    rise_time_s: float
    settling_time_s: float
    peak_deg: float
    n_samples: int
    peak_rate_dps: float = math.nan
    target_deg: float = math.nan
    requested_deg: float = math.nan
    kind: str = "stick"


@dataclass(frozen=True)
class PushResult:
    """A push, as the push scenario reports it: s from the push until back within ±0.5° for good
    (nan: not back by the end of the test), the largest tilt off the pre-push attitude (°), the
    largest body rate on the axis (°/s, signed)."""

    recovery_time_s: float
    max_tilt_deg: float
    peak_rate_dps: float
    n_samples: int
    kind: str = "push"


@dataclass(frozen=True)
class NoVerdict:
    """Nothing to judge, and why (``no_response``: the vehicle did not react to the request)."""

    why: str
    no_response: bool = False


Verdict = StepResult | PushResult | NoVerdict


def _window(test: StepTest, series: Series, t_from_s: float, unwrap: bool
            ) -> tuple[list[float], list[float]]:  # fmt: skip
    """The finite samples in ``[t_from_s, t0 + hold]``, times strictly increasing (yaw unwrapped
    around the initial heading when ``unwrap``)."""
    t_end = test.t0_s + test.hold_s
    ts: list[float] = []
    ys: list[float] = []
    for t, y in zip(*series, strict=False):
        if not (math.isfinite(t) and math.isfinite(y)) or t < t_from_s or t > t_end:
            continue
        if ts and t <= ts[-1]:
            continue
        if unwrap:
            y = test.initial_deg + float(wrap_deg(y - test.initial_deg))
        ts.append(float(t))
        ys.append(float(y))
    return ts, ys


def _enough(test: StepTest, ts: Sequence[float]) -> bool:
    return len(ts) >= MIN_SAMPLES and ts[-1] - ts[0] >= MIN_COVER * test.hold_s


def _peak_rate(test: StepTest, rate: Series | None) -> float:
    if rate is None:
        return math.nan
    _, rs = _window(test, rate, test.t0_s, unwrap=False)
    return max(rs, key=abs) if rs else math.nan


def _level_before(ts: Sequence[float], ys: Sequence[float], t0_s: float) -> float:
    before = [y for t, y in zip(ts, ys, strict=True) if t < t0_s]
    return before[-1] if before else ys[0]


def target_moved(test: StepTest, target: Series) -> bool | None:
    """Has the vehicle's reported target left its pre-request level by a tenth of the request
    (at least 0.3°)? None when the vehicle reported no target at all in the test."""
    ts, ys = _window(test, target, test.t0_s - PRE_S, unwrap=test.axis == "yaw")
    if not ts:
        return None
    before = _level_before(ts, ys, test.t0_s)
    asked = abs(test.requested_deg - test.initial_deg)
    least = max(NO_RESPONSE_MIN_DEG, NO_RESPONSE_FRACTION * asked)
    return any(abs(y - before) >= least for t, y in zip(ts, ys, strict=True) if t >= test.t0_s)


def no_response(test: StepTest, target: Series) -> NoVerdict:
    """The verdict on a stick step whose target never moved (or was never reported)."""
    if target_moved(test, target) is None:
        return NoVerdict("the vehicle reports no ATTITUDE_TARGET: nothing to judge the step "
                         "against", no_response=True)  # fmt: skip
    _, ys = _window(test, target, test.t0_s - PRE_S, unwrap=test.axis == "yaw")
    return NoVerdict(f"no response: the vehicle's target (ATTITUDE_TARGET) stayed at "
                     f"{ys[-1]:.1f}° (asked {test.requested_deg:.1f}°)", no_response=True)  # fmt: skip


def judge_step(test: StepTest, actual: Series, target: Series, rate: Series | None = None
               ) -> Verdict:  # fmt: skip
    """The verdict on a stick step from the attitude (``actual``), the vehicle's reported target
    and the body rate (times/values in s and degrees, °/s); see the module."""
    if not all(math.isfinite(x) for x in (test.t0_s, test.hold_s, test.initial_deg)):
        return NoVerdict("the step has no start (no attitude when it was asked)")
    moved = target_moved(test, target)
    if not moved:
        return no_response(test, target)
    yaw = test.axis == "yaw"
    tts, tys = _window(test, target, test.t0_s - PRE_S, unwrap=yaw)
    before = _level_before(tts, tys, test.t0_s)
    tail_from = test.t0_s + (1.0 - FINAL_FRACTION) * test.hold_s
    tail = sorted(y for t, y in zip(tts, tys, strict=True) if t >= tail_from)
    if not tail:
        return NoVerdict("too little telemetry to judge (no ATTITUDE_TARGET at the end)")
    final = tail[len(tail) // 2]
    step = final - before
    t_start = test.t0_s
    for t, y in zip(tts, tys, strict=True):  # the last sample still at the old level
        if t >= test.t0_s and abs(y - before) > START_FRACTION * abs(step):
            break
        t_start = max(t_start, t)
    ts, ys = _window(test, actual, t_start, unwrap=yaw)
    if not _enough(test, ts) or final == test.initial_deg:
        return NoVerdict("too little telemetry to judge")
    try:
        m = step_metrics(ts, ys, t_start, test.initial_deg, final, tol=SETTLE_TOL)
    except ValueError:
        return NoVerdict("too little telemetry to judge")
    up = final >= test.initial_deg
    peak = max(ys) if up else min(ys)
    return StepResult(m.overshoot_pct, m.rise_time_s, m.settling_time_s, peak, len(ts),
                      _peak_rate(test, rate), final, test.requested_deg)  # fmt: skip


def judge_push(test: StepTest, attitude: dict[str, Series], rate: Series | None = None
               ) -> Verdict:  # fmt: skip
    """The verdict on a push from the attitude histories (``attitude``: axis → series; roll
    and pitch pushes are judged on the tilt, max(|Δroll|, |Δpitch|) as the scenario does, a yaw
    push on the heading) and the body rate on the pushed axis."""
    axes = ("yaw",) if test.axis == "yaw" else ("roll", "pitch")
    devs: dict[float, float] = {}
    counts: dict[float, int] = {}
    for axis in axes:
        if axis not in attitude:
            continue
        ts, ys = _window(test, attitude[axis], test.t0_s - PRE_S, unwrap=axis == "yaw")
        if not ts:
            continue
        ref = test.initial_deg if axis == test.axis else _level_before(ts, ys, test.t0_s)
        for t, y in zip(ts, ys, strict=True):
            if t >= test.t0_s:
                d = abs(float(wrap_deg(y - ref))) if axis == "yaw" else abs(y - ref)
                devs[t] = max(devs.get(t, 0.0), d)
                counts[t] = counts.get(t, 0) + 1
    times = sorted(t for t in devs if counts[t] == len(axes))  # every axis at that instant
    if not _enough(test, times):
        return NoVerdict("too little telemetry to judge")
    tilt = [devs[t] for t in times]
    peak = max(tilt)
    if peak < PUSH_MIN_DEG:
        return NoVerdict(f"no response: the attitude moved by {peak:.2f}° only", no_response=True)
    recovery = recovery_time_s(times, tilt, test.t0_s, PUSH_BAND_DEG)
    return PushResult(recovery, peak, _peak_rate(test, rate), len(times))


def _cell(x: float, fmt: str, unit: str) -> str:
    return f"{x:{fmt}}{unit}" if math.isfinite(x) else "—"


STICK_ROWS = (
    ("overshoot", "overshoot_pct", ".1f", "%"),
    ("rise", "rise_time_s", ".2f", "s"),
    ("settle", "settling_time_s", ".2f", "s"),
    ("target", "target_deg", ".2f", "°"),
)
PUSH_ROWS = (
    ("recovery", "recovery_time_s", ".2f", "s"),
    ("max tilt", "max_tilt_deg", ".1f", "°"),
)
PEAK_ROWS = {  # the last row: the peak of what the plot shows
    ("stick", "angle"): ("peak", "peak_deg", ".1f", "°"),
    ("stick", "rate"): ("peak", "peak_rate_dps", ".0f", "°/s"),
    ("push", "angle"): None,  # max tilt is the push's angle peak
    ("push", "rate"): ("peak", "peak_rate_dps", ".0f", "°/s"),
}


def format_comparison(current: StepResult | PushResult,
                      previous: StepResult | PushResult | None, view: str = "angle"
                      ) -> list[str]:  # fmt: skip
    """The result table (32 cells wide): a header, then the figures with units — a stick step's
    overshoot, rise, settling and the vehicle's target; a push's recovery time to ±0.5° and max
    tilt — and the peak of what ``view`` ("angle"/"rate") plots (° or °/s), the previous run and
    the change (Δ = now − previous); "—" where unknown."""
    rows = [f"{'':9}{'now':>7} {'prev':>7} {'Δ':>7}"]
    table = PUSH_ROWS if current.kind == "push" else STICK_ROWS
    peak = PEAK_ROWS[(current.kind, "rate" if view == "rate" else "angle")]
    for label, attr, fmt, unit in (*table, *((peak,) if peak else ())):
        now = getattr(current, attr)
        prev = getattr(previous, attr) if previous is not None else math.nan
        delta = now - prev if math.isfinite(now) and math.isfinite(prev) else math.nan
        rows.append(f"{label:9}{_cell(now, fmt, unit):>7} {_cell(prev, fmt, unit):>7} "
                    f"{_cell(delta, '+' + fmt, unit):>7}")  # fmt: skip
    return rows


def summary(axis: str, result: StepResult | PushResult) -> str:
    """The one line said when a test ends with figures."""
    if isinstance(result, PushResult):
        back = (f"back within ±{PUSH_BAND_DEG:g}° in {result.recovery_time_s:.2f} s"
                if math.isfinite(result.recovery_time_s)
                else f"not back within ±{PUSH_BAND_DEG:g}° by the end")  # fmt: skip
        return f"push {axis}: {back}, max tilt {result.max_tilt_deg:.1f}°"
    return (f"{axis} step: target {result.target_deg:.2f}° (asked {result.requested_deg:.1f}°), "
            f"overshoot {result.overshoot_pct:.1f} %, rise "
            f"{_cell(result.rise_time_s, '.2f', ' s')}, settle "
            f"{_cell(result.settling_time_s, '.2f', ' s')}")  # fmt: skip
