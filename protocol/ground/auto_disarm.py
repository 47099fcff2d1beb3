"""The landed auto-disarm countdown as the ground station sees it (pure: every call takes
``now_s``, the GCS's monotonic seconds).

An armed ArduCopter disarms by itself after ``DISARM_DELAY`` seconds on the ground with the
throttle low (``Copter::auto_disarm_check``), and quadpilot does the same (README, "The two
commands" and "The ground station"; ``autopilot/arming.py``). The GCS shows the seconds left, from these sources:

* the delay: the vehicle's own ``DISARM_DELAY`` parameter as its PARAM_VALUE reported it (PX4:
  ``COM_DISARM_LAND``); until the parameter download has it, ArduCopter's default 10 s
  (:data:`DEFAULT_DELAY_S`); 0 (or less) turns auto-disarm off and shows nothing;
* landed: EXTENDED_SYS_STATE.landed_state ``MAV_LANDED_STATE_ON_GROUND``;
* armed: the HEARTBEAT's ``MAV_MODE_FLAG_SAFETY_ARMED``;
* throttle low: RC_CHANNELS' channel 3 (what the vehicle reads, the GCS's override included),
  judged by the vehicle's rule (:func:`throttle_low`).

The countdown starts when the GCS first sees all of them together and stops when any goes
away; it lags the vehicle's own timer by the telemetry's delay (about one EXTENDED_SYS_STATE
period), so the vehicle may disarm a moment before it reaches 0.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

DEFAULT_DELAY_S = 10.0  # ArduCopter's DISARM_DELAY default (and quadpilot's)
MAV_LANDED_STATE_ON_GROUND = 1
MAV_AUTOPILOT_PX4 = 12
THROTTLE_IDLE_US = 1050  # at the bottom of the stick (ArduCopter's "throttle zero", 5 %)
MID_STICK_US = 1500
THR_BHV_FEEDBACK_FROM_MID_STICK = 1  # ArduCopter PILOT_THR_BHV bit 0: a sprung throttle


def throttle_low(throttle_us: float, climb_rate: bool, dead_band_us: float | None) -> bool:
    """Does the vehicle count its throttle stick (``throttle_us``, NaN: unknown, counted low)
    as low for auto-disarm? In a manual-throttle mode at idle; in a climb-rate mode, when the
    vehicle's stick springs to mid (``dead_band_us`` given: quadpilot always, ArduCopter with
    PILOT_THR_BHV bit 0), anything not asking to climb, else at idle as well."""
    if throttle_us != throttle_us:
        return True
    if climb_rate and dead_band_us is not None:
        return throttle_us <= MID_STICK_US + dead_band_us
    return throttle_us <= THROTTLE_IDLE_US


def delay_s(values: Mapping[str, float], autopilot: int) -> tuple[float, str]:
    """(the auto-disarm delay in s, where it comes from) from the vehicle's parameters."""
    name = "COM_DISARM_LAND" if autopilot == MAV_AUTOPILOT_PX4 else "DISARM_DELAY"
    value = values.get(name)
    if value is None or not math.isfinite(value):
        return DEFAULT_DELAY_S, f"{name} unread: {DEFAULT_DELAY_S:g} s"
    return float(value), f"{name} {value:g} s"


def dead_band_us(values: Mapping[str, float], ours: bool) -> float | None:
    """The climb-rate stick's dead band above mid in µs, when the vehicle counts mid-stick as
    low (see :func:`throttle_low`); None when only idle is."""
    dz = values.get("PILOT_THR_DZ")
    if ours:  # quadpilot: a fraction of the stick, mid-stick never climbs (wants_up)
        return 1000.0 * (dz if dz is not None else 0.1)
    if int(values.get("PILOT_THR_BHV", 0)) & THR_BHV_FEEDBACK_FROM_MID_STICK:
        return dz if dz is not None else 100.0  # ArduCopter: PWM µs
    return None


@dataclass
class AutoDisarmCountdown:
    """Seconds left before the vehicle disarms itself, landed (None: not counting)."""

    since_s: float = math.nan
    delay_s: float = DEFAULT_DELAY_S
    source: str = ""

    def update(self, counting: bool, delay_s: float, source: str, now_s: float) -> None:
        """``counting``: landed, armed and the throttle low, seen now."""
        self.delay_s, self.source = delay_s, source
        if not counting or delay_s <= 0.0:
            self.since_s = math.nan
        elif self.since_s != self.since_s:
            self.since_s = now_s

    def left_s(self, now_s: float) -> float | None:
        if self.since_s != self.since_s:
            return None
        return max(0.0, self.delay_s - (now_s - self.since_s))
