"""Step-response and disturbance figures from sampled time series.

Pure analysis helpers for scenarios, tuning sweeps and tests (numpy, not a hot path).  Every
function takes lists or numpy arrays of samples ``y`` at strictly increasing times ``t_s``
(seconds) and never looks at a clock.

Definitions (the usual control-textbook ones, made precise for sampled, noisy records):

* The response is normalised as ``x = (y - initial) / (target - initial)``, so every step —
  positive or negative, of any size — rises from 0 towards 1.  Only samples at or after
  ``t_step_s`` are used; all times reported are measured from ``t_step_s``.
* **Overshoot**: ``max(0, max(x) - 1)`` in % of ``|step|``: the peak excursion beyond the target
  in the step direction.  An excursion in the opposite direction is not overshoot.
* **Peak time**: time from the step to the (first) maximum of ``x``.
* **Rise time**: from the first crossing of 10 % to the first crossing of 90 % of the step,
  linearly interpolated between samples; ``nan`` if 90 % is never reached.
* **Settling time**: from the step until the response last *enters* the band
  ``|x - 1| <= tol`` and stays in it to the end of the record (the last exit decides, so noise
  that briefly leaves the band counts); the entry instant is interpolated between the last
  sample outside and the first one inside.  ``0`` if it never leaves the band after the step,
  ``nan`` if the record ends outside the band.
* **Steady-state error**: ``mean(target - y)`` (in the units of ``y``, signed) over the last
  10 % of the post-step record, or over the last ``steady_state_window_s`` seconds.

NaN or infinite samples are refused with a ``ValueError`` that names the first bad index, as
are mismatched lengths, non-increasing times and a zero step.  A record that ends before the
response rises or settles gives ``nan`` for that figure, never an exception.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "StepMetrics",
    "recovery_time_s",
    "rms",
    "rms_error",
    "step_metrics",
    "wrap_deg",
]

_STEADY_STATE_FRACTION = 0.10
_RISE_LOW = 0.10
_RISE_HIGH = 0.90


@dataclass(frozen=True)
class StepMetrics:
    """Figures of one step response; times in seconds from the step."""

    step_size: float
    """``target - initial`` (signed, in the units of ``y``)."""
    overshoot_pct: float
    """Peak excursion beyond the target in the step direction, % of ``|step|`` (0 if none)."""
    rise_time_s: float
    """10 % → 90 % of the step (first crossings); ``nan`` if 90 % is never reached."""
    settling_time_s: float
    """Step → last entry into ``±tol·|step|`` of the target; ``nan`` if it never settles."""
    peak_time_s: float
    """Step → first maximum of the response in the step direction."""
    steady_state_error: float
    """``mean(target - y)`` over the steady-state window (units of ``y``)."""


def _as_finite_1d(name: str, values: ArrayLike) -> NDArray[np.float64]:
    arr = np.asarray(values, dtype=float)
    if arr.ndim == 0:
        arr = arr.reshape(1)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be one-dimensional, got shape {arr.shape}")
    bad = ~np.isfinite(arr)
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(f"{name} has a non-finite sample ({arr[i]}) at index {i}")
    return arr


def _series(t_s: ArrayLike, y: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    t = _as_finite_1d("t_s", t_s)
    v = _as_finite_1d("y", y)
    if t.shape != v.shape:
        raise ValueError(f"t_s and y differ in length ({t.size} vs {v.size})")
    if t.size == 0:
        raise ValueError("empty record: t_s and y have no samples")
    if t.size > 1:
        dt = np.diff(t)
        if not (dt > 0).all():
            i = int(np.argmax(dt <= 0))
            raise ValueError(
                f"t_s must be strictly increasing; t_s[{i + 1}] = {t[i + 1]} <= t_s[{i}] = {t[i]}"
            )
    return t, v


def _after(
    t: NDArray[np.float64], v: NDArray[np.float64], t0_s: float, what: str
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    if not math.isfinite(t0_s):
        raise ValueError(f"{what} must be finite, got {t0_s}")
    keep = t >= t0_s
    if not keep.any():
        raise ValueError(f"no samples at or after {what} = {t0_s} (record ends at {t[-1]})")
    return t[keep], v[keep]


def _first_crossing_s(t: NDArray[np.float64], x: NDArray[np.float64], level: float) -> float:
    """Time of the first upward crossing of ``level`` (interpolated); nan if never."""
    above = x >= level
    if not above.any():
        return math.nan
    i = int(np.argmax(above))
    if i == 0:
        return float(t[0])
    x0, x1 = float(x[i - 1]), float(x[i])
    frac = (level - x0) / (x1 - x0)
    return float(t[i - 1] + frac * (t[i] - t[i - 1]))


def _last_entry_s(t: NDArray[np.float64], dev: NDArray[np.float64], band: float) -> float | None:
    """Time at which the signed deviation ``dev`` last enters ``|dev| <= band`` for good.

    ``None`` if it never leaves the band, nan if the record ends outside it.  The entry is
    interpolated linearly on the band edge that the last outside sample lies beyond.
    """
    outside = np.abs(dev) > band
    if not outside.any():
        return None
    k = int(np.nonzero(outside)[0][-1])
    if k == dev.size - 1:
        return math.nan
    d0, d1 = float(dev[k]), float(dev[k + 1])
    edge = band if d0 > 0 else -band
    frac = (d0 - edge) / (d0 - d1)
    frac = min(max(frac, 0.0), 1.0)
    return float(t[k] + frac * (t[k + 1] - t[k]))


def step_metrics(
    t_s: ArrayLike,
    y: ArrayLike,
    t_step_s: float,
    initial: float,
    target: float,
    tol: float = 0.02,
    steady_state_window_s: float | None = None,
) -> StepMetrics:
    """Overshoot, rise, settling and peak time and steady-state error of a step response.

    ``t_s``/``y``: the record (``y`` in any unit, e.g. degrees); ``t_step_s``: when the set
    point jumped from ``initial`` to ``target``; ``tol``: settling band as a fraction of
    ``|target - initial|``; ``steady_state_window_s``: length of the window at the end of the
    record for the steady-state error (default: the last 10 % of the post-step record).
    """
    t, v = _series(t_s, y)
    step = float(target) - float(initial)
    if not math.isfinite(step):
        raise ValueError(f"initial and target must be finite, got {initial}, {target}")
    if step == 0.0:
        raise ValueError("target equals initial: a step of size 0 has no step metrics")
    if not (tol > 0.0 and math.isfinite(tol)):
        raise ValueError(f"tol must be a positive fraction of the step, got {tol}")
    t, v = _after(t, v, float(t_step_s), "t_step_s")
    x = (v - float(initial)) / step

    i_peak = int(np.argmax(x))
    overshoot_pct = max(0.0, float(x[i_peak]) - 1.0) * 100.0
    peak_time_s = float(t[i_peak]) - t_step_s

    t10 = _first_crossing_s(t, x, _RISE_LOW)
    t90 = _first_crossing_s(t, x, _RISE_HIGH)
    rise_time_s = t90 - t10  # nan propagates when either level is never reached

    entry_s = _last_entry_s(t, x - 1.0, tol)
    settling_time_s = 0.0 if entry_s is None else entry_s - t_step_s

    t_end = float(t[-1])
    if steady_state_window_s is None:
        window_s = _STEADY_STATE_FRACTION * (t_end - t_step_s)
    else:
        if not (steady_state_window_s >= 0.0 and math.isfinite(steady_state_window_s)):
            raise ValueError(
                f"steady_state_window_s must be >= 0 and finite, got {steady_state_window_s}"
            )
        window_s = float(steady_state_window_s)
    tail = v[t >= t_end - window_s]
    steady_state_error = float(np.mean(float(target) - tail))

    return StepMetrics(
        step_size=step,
        overshoot_pct=overshoot_pct,
        rise_time_s=rise_time_s,
        settling_time_s=settling_time_s,
        peak_time_s=peak_time_s,
        steady_state_error=steady_state_error,
    )


def rms(values: ArrayLike) -> float:
    """Root mean square of the samples."""
    v = _as_finite_1d("values", values)
    if v.size == 0:
        raise ValueError("rms of an empty sequence")
    return float(np.sqrt(np.mean(v * v)))


def rms_error(values: ArrayLike, reference: ArrayLike | float) -> float:
    """Root mean square of ``values - reference`` (``reference`` a scalar or a like series)."""
    v = _as_finite_1d("values", values)
    r = _as_finite_1d("reference", reference)
    if r.size not in (1, v.size):
        raise ValueError(f"reference has {r.size} samples, values {v.size}")
    return rms(v - r)


def recovery_time_s(
    t_s: ArrayLike,
    y: ArrayLike,
    t_event_s: float,
    band: float,
    reference: ArrayLike | float = 0.0,
) -> float:
    """Time from ``t_event_s`` until ``|y - reference|`` enters ``band`` and stays there.

    E.g. the time for the roll angle to come back within ±2° of level after a push.
    ``reference`` is a scalar or a series like ``y``.  ``0`` if the deviation never leaves the
    band after the event, ``nan`` if the record ends outside it.
    """
    t, v = _series(t_s, y)
    r = _as_finite_1d("reference", reference)
    if r.size not in (1, v.size):
        raise ValueError(f"reference has {r.size} samples, y {v.size}")
    if not (band >= 0.0 and math.isfinite(band)):
        raise ValueError(f"band must be >= 0 and finite, got {band}")
    dev_all = v - r
    t_after, dev = _after(t, dev_all, float(t_event_s), "t_event_s")
    entry_s = _last_entry_s(t_after, dev, float(band))
    if entry_s is None:
        return 0.0
    return entry_s - float(t_event_s)  # nan when the record ends outside the band


def wrap_deg(angle_deg: float | Sequence[float] | NDArray[np.float64]) -> float | NDArray:
    """Wrap an angle (or an array of angles) in degrees to (-180, 180].

    A scalar gives a ``float``, anything else an ``ndarray``; NaN propagates.
    """
    a = np.asarray(angle_deg, dtype=float)
    w = 180.0 - np.mod(180.0 - a, 360.0)
    w = np.where(w <= -180.0, w + 360.0, w)
    if w.ndim == 0:
        return float(w)
    return w
