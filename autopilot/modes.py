"""Flight modes' pilot-input mapping (mode numbers come from ``protocol.modes``).

* STABILIZE (0): sticks → angle targets (± ``ANGLE_MAX``), yaw stick → heading rate, throttle
  stick → throttle through a curve whose mid-stick is the hover throttle, with angle boost.
* ACRO (1): sticks → body-rate targets (± ``ACRO_RP_RATE``, ``ACRO_Y_RATE``), manual throttle.
* ALT_HOLD (2): as STABILIZE for attitude; the throttle stick → climb rate with a dead band
  around mid-stick; the altitude is captured on entry.
* RC channel 5 selects ``FLTMODE1..6`` in six PWM bands (ArduCopter's band edges).
"""

from __future__ import annotations

from autopilot.params import ParamDecl
from protocol.modes import IMPLEMENTED_MODES, FlightMode

STABILIZE = int(FlightMode.STABILIZE)
ACRO = int(FlightMode.ACRO)
ALT_HOLD = int(FlightMode.ALT_HOLD)

_MODE_MAX = 30

PARAMS = (
    ParamDecl("ANGLE_MAX", 30.0, 5.0, 80.0, "deg", "max lean angle from the sticks"),
    ParamDecl("ACRO_RP_RATE", 180.0, 10.0, 1080.0, "deg/s", "ACRO roll/pitch rate at full stick"),
    ParamDecl("ACRO_Y_RATE", 90.0, 10.0, 720.0, "deg/s", "ACRO yaw rate at full stick"),
    ParamDecl("PILOT_Y_RATE", 90.0, 10.0, 720.0, "deg/s", "heading rate at full yaw stick"),
    ParamDecl("PILOT_SPEED_UP", 2.5, 0.1, 10.0, "m/s", "ALT_HOLD climb rate at full stick"),
    ParamDecl("PILOT_SPEED_DN", 1.5, 0.1, 10.0, "m/s", "ALT_HOLD descent rate at zero stick"),
    ParamDecl("PILOT_ACCEL_Z", 2.5, 0.5, 10.0, "m/s/s", "ALT_HOLD vertical acceleration limit"),
    ParamDecl("PILOT_THR_DZ", 0.10, 0.0, 0.4, "", "ALT_HOLD throttle dead band around mid-stick"),
    ParamDecl("FLTMODE1", 0, 0, _MODE_MAX, "", "mode for ch5 PWM ≤ 1230", True),
    ParamDecl("FLTMODE2", 2, 0, _MODE_MAX, "", "mode for ch5 PWM 1231–1360", True),
    ParamDecl("FLTMODE3", 1, 0, _MODE_MAX, "", "mode for ch5 PWM 1361–1490", True),
    ParamDecl("FLTMODE4", 0, 0, _MODE_MAX, "", "mode for ch5 PWM 1491–1620", True),
    ParamDecl("FLTMODE5", 2, 0, _MODE_MAX, "", "mode for ch5 PWM 1621–1749", True),
    ParamDecl("FLTMODE6", 1, 0, _MODE_MAX, "", "mode for ch5 PWM ≥ 1750", True),
)

MODE_BAND_EDGES_US = (1230, 1360, 1490, 1620, 1749)


def mode_slot_from_pwm(pwm_us: int) -> int:
    """RC ch5 PWM → FLTMODE slot 1..6 (0 when there is no valid switch signal)."""
    if pwm_us < 900 or pwm_us > 2200:
        return 0
    for slot, edge in enumerate(MODE_BAND_EDGES_US, 1):
        if pwm_us <= edge:
            return slot
    return 6


def is_implemented(mode: int) -> bool:
    return mode in IMPLEMENTED_MODES


def manual_throttle(stick: float, hover: float) -> float:
    """Throttle stick (0..1) → throttle (0..1), piecewise linear with mid-stick = hover."""
    if stick <= 0.5:
        return stick * 2.0 * hover
    return hover + (stick - 0.5) * 2.0 * (1.0 - hover)


def climb_rate_from_stick(stick: float, dead_band: float, up_mps: float, down_mps: float) -> float:
    """ALT_HOLD throttle stick (0..1) → climb-rate target (m/s, up positive), zero in the band."""
    lo = 0.5 - dead_band
    hi = 0.5 + dead_band
    if stick > hi:
        return (stick - hi) / (1.0 - hi) * up_mps
    if stick < lo:
        return (stick - lo) / lo * down_mps if lo > 0.0 else 0.0
    return 0.0
