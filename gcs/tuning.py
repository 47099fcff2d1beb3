"""Attitude tuning, the pure part (no Textual): which gains a vehicle has, how a gain is stepped,
and the figures of a step test computed from telemetry.

* :data:`GAIN_SETS` — the attitude gains of each autopilot family per axis (ours, ArduPilot,
  PX4), angle loop first, then rate P/I/D; :func:`gains_for` keeps those the vehicle reported.
* :func:`max_angle_deg` — the lean angle a full stick commands (ours ``ANGLE_MAX`` in degrees,
  ArduPilot ``ANGLE_MAX`` in centidegrees, PX4 ``MPC_MAN_TILT_MAX`` in degrees).
* :func:`step_gain` — one ``+``/``-`` press: ×1.1 or ÷1.1, 4 significant digits, clamped.
* :func:`step_refusal` — why a step test cannot start now; the tests themselves and their
  figures are :mod:`gcs.step_tests`.
* :func:`plot_signals`, :func:`decimate`, :func:`gain_panel` — what the screen draws.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

from rich.text import Text

from protocol.ground.param_client import CONFIRMED, PENDING, REFUSED, TIMED_OUT, PendingChange

AXES = ("roll", "pitch", "yaw")
FAMILIES = ("quadpilot", "ardupilot", "px4")
GAIN_STEP = 1.1  # one press multiplies or divides by this
SIG_DIGITS = 4
FROM_ZERO_FRACTION = 0.01  # a gain at 0 goes to 1 % of its range (or FROM_ZERO_DEFAULT)
FROM_ZERO_DEFAULT = 0.01

_AXIS_CODES = {
    "quadpilot": {"roll": "RLL", "pitch": "PIT", "yaw": "YAW"},
    "ardupilot": {"roll": "RLL", "pitch": "PIT", "yaw": "YAW"},
    "px4": {"roll": "ROLL", "pitch": "PITCH", "yaw": "YAW"},
}


def _gain_set(family: str, axis: str) -> tuple[str, ...]:
    c = _AXIS_CODES[family][axis]
    if family == "quadpilot":
        return (f"ANG_{c}_P", f"RAT_{c}_P", f"RAT_{c}_I", f"RAT_{c}_D")
    if family == "ardupilot":
        return (f"ATC_ANG_{c}_P", f"ATC_RAT_{c}_P", f"ATC_RAT_{c}_I", f"ATC_RAT_{c}_D")
    return (f"MC_{c}_P", f"MC_{c}RATE_P", f"MC_{c}RATE_I", f"MC_{c}RATE_D")


GAIN_SETS: dict[str, dict[str, tuple[str, ...]]] = {
    fam: {axis: _gain_set(fam, axis) for axis in AXES} for fam in FAMILIES
}
STICK_ANGLE_MODES = frozenset({"STABILIZE", "ALT_HOLD", "Stabilized", "Altitude", "Position"})
HOLDS_ALTITUDE_MODES = frozenset({"ALT_HOLD", "Altitude", "Position"})  # mid throttle = hover


def family_of(names_present: Sequence[str] | set[str]) -> str | None:
    """The family whose attitude gains the vehicle reported most of (None: none of them)."""
    present = set(names_present)
    best, best_n = None, 0
    for fam, axes in GAIN_SETS.items():
        n = sum(1 for names in axes.values() for name in names if name in present)
        if n > best_n:
            best, best_n = fam, n
    return best


def gains_for(axis: str, names_present: Sequence[str] | set[str]) -> list[str]:
    """The gains of ``axis`` the vehicle has, in panel order (angle P, rate P, I, D)."""
    if axis not in AXES:
        raise ValueError(f"unknown axis {axis!r}: one of {', '.join(AXES)}")
    present = set(names_present)
    fam = family_of(present)
    if fam is None:
        return []
    return [name for name in GAIN_SETS[fam][axis] if name in present]


def _value(got: object) -> float | None:
    """A parameter look-up's answer (a ParamInfo, a number, or None) as a finite float."""
    if got is None:
        return None
    v = getattr(got, "value", got)
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        return None
    return float(v)


def max_angle_deg(params_get: Callable[[str], object]) -> float | None:
    """The lean angle of a full stick in degrees, or None when the vehicle does not say.

    ``params_get(name)`` returns a :class:`protocol.ground.param_client.ParamInfo` (or a number) or None.
    ``ANGLE_MAX`` is in degrees on our vehicle and in centidegrees on ArduPilot (told apart by
    ArduPilot's ``ATC_`` gains, or a value above 90 that can only be centidegrees)."""
    px4 = _value(params_get("MPC_MAN_TILT_MAX"))
    if px4 is not None and px4 > 0:
        return px4
    angle_max = _value(params_get("ANGLE_MAX"))
    if angle_max is None or angle_max <= 0:
        return None
    ardupilot = params_get("ATC_ANG_RLL_P") is not None or params_get("ATC_RAT_RLL_P") is not None
    if ardupilot or angle_max > 90.0:
        return angle_max / 100.0
    return angle_max


def _round_sig(x: float, digits: int = SIG_DIGITS) -> float:
    return float(f"{x:.{digits}g}") if x != 0 and math.isfinite(x) else x


def step_gain(value: float, direction: int, pmin: float | None, pmax: float | None) -> float:
    """``value`` one press up (``direction`` > 0, ×1.1) or down (÷1.1), rounded to 4 significant
    digits and clamped to ``[pmin, pmax]`` when known. A gain at 0 goes up to 1 % of the range
    (0.01 when the range is unknown) and stays at 0 going down."""
    lo = pmin if pmin is not None and math.isfinite(pmin) else None
    hi = pmax if pmax is not None and math.isfinite(pmax) else None
    if not math.isfinite(value):
        raise ValueError(f"cannot step a non-finite gain ({value})")
    if value == 0.0:
        if direction <= 0:
            new = 0.0
        elif lo is not None and hi is not None and hi > lo:
            new = _round_sig(FROM_ZERO_FRACTION * (hi - lo))
        else:
            new = FROM_ZERO_DEFAULT
    else:
        new = _round_sig(value * GAIN_STEP if direction > 0 else value / GAIN_STEP)
    if lo is not None:
        new = max(lo, new)
    if hi is not None:
        new = min(hi, new)
    return new


def step_refusal(
    axis: str, armed: bool, mode_name: str, attitude_deg: float, angle_max_deg: float | None
) -> str | None:
    """Why a stick step (yaw: a heading step) cannot run now, or None."""
    if not armed:
        return "the vehicle is not armed"
    if axis != "yaw" and mode_name not in STICK_ANGLE_MODES:
        return f"{mode_name} is not a stick-angle mode (STABILIZE, ALT_HOLD, Stabilized…)"
    if not math.isfinite(attitude_deg):
        return "no attitude telemetry"
    if axis != "yaw" and angle_max_deg is None:
        return "the max lean angle is unknown (ANGLE_MAX / MPC_MAN_TILT_MAX)"
    return None


def rate_hz(times: Sequence[float], now_s: float, window_s: float = 1.0) -> float:
    """Samples per second in the last ``window_s`` of ``times`` (oldest first)."""
    n = 0
    for t in reversed(times):
        if t < now_s - window_s:
            break
        n += 1
    return n / window_s


RATE_NAMES = {"roll": "p", "pitch": "q", "yaw": "r"}


def plot_signals(axis: str, view: str) -> tuple[str, str, str]:
    """(actual, target, unit) VehicleView history names of ``axis`` in view "angle"/"rate"."""
    if view == "rate":
        r = RATE_NAMES[axis]
        return f"{r}_dps", f"{r}_target_dps", "°/s"
    return f"{axis}_deg", f"{axis}_target_deg", "°"


def decimate(
    times: Sequence[float], values: Sequence[float], t0_s: float, t1_s: float, n_bins: int
) -> tuple[list[float], list[float]]:
    """At most two samples per time bin of ``[t0_s, t1_s]`` (the lowest and the highest, in
    time order), so a plot ``n_bins`` wide draws every peak without drawing every sample.
    Non-finite samples are dropped."""
    width = (t1_s - t0_s) / max(1, n_bins)
    xs: list[float] = []
    ys: list[float] = []
    group: list[tuple[float, float]] = []
    current = None
    for t, y in zip(times, values, strict=False):
        if not (math.isfinite(t) and math.isfinite(y)) or t < t0_s or t > t1_s:
            continue
        b = int((t - t0_s) / width) if width > 0 else 0
        if b != current and group:
            _flush(group, xs, ys)
            group = []
        current = b
        group.append((t, y))
    if group:
        _flush(group, xs, ys)
    return xs, ys


def _flush(group: list[tuple[float, float]], xs: list[float], ys: list[float]) -> None:
    lo = min(group, key=lambda p: p[1])
    hi = max(group, key=lambda p: p[1])
    for t, y in sorted({lo, hi}):
        xs.append(t)
        ys.append(y)


CHANGE_MARKS = {PENDING: ("…", "yellow"), CONFIRMED: ("✓", "green"),
                REFUSED: ("✗ kept", "bold red"), TIMED_OUT: ("no echo", "red")}  # fmt: skip


def gain_panel(
    names: Sequence[str], params_get: Callable[[str], object], changes: Sequence[PendingChange],
    selected: int,
) -> Text:  # fmt: skip
    """The gain list: ``▶`` and reverse video on the ``selected`` one, each gain's value as the
    vehicle reported it and its last change (``changes``: protocol.ground.param_client.PendingChange, oldest
    first): → requested while pending, ✓ confirmed, ✗ kept (refused), no echo (timed out)."""
    t = Text()
    if not names:
        return Text("no attitude gains reported\nby this vehicle", style="dim")
    last = {ch.name: ch for ch in changes}
    for i, name in enumerate(names):
        value = _value(params_get(name))
        mark, style = ("▶", "bold reverse") if i == selected else (" ", "")
        t.append(f"{mark} {name:<14}{'—' if value is None else f'{value:.4g}':>8}", style=style)
        ch = last.get(name)
        if ch is not None and ch.state in CHANGE_MARKS:
            text, cstyle = CHANGE_MARKS[ch.state]
            if ch.state is PENDING:
                text = f"→{ch.requested:.4g}"
            t.append(f" {text}", style=cstyle)
        if i < len(names) - 1:
            t.append("\n")
    return t
