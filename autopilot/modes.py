"""Flight modes' pilot-input mapping (mode numbers come from ``protocol.modes``).

* STABILIZE (0): sticks → angle targets (± ``ANGLE_MAX``), yaw stick → heading rate, throttle
  stick → throttle through a curve whose mid-stick is the hover throttle, with angle boost.
* ACRO (1): sticks → body-rate targets (± ``ACRO_RP_RATE``, ``ACRO_Y_RATE``), manual throttle.
* ALT_HOLD (2): as STABILIZE for attitude; the throttle stick → climb rate with a dead band
  around mid-stick; the altitude is captured on entry.
* RC channel 5 selects ``FLTMODE1..6`` in six PWM bands (ArduCopter's band edges).

Each mode is an object (:class:`Mode`): from the sticks it fills the :class:`ModeTargets` that
``Vehicle.step`` hands to the attitude cascade and the throttle stage.
"""

from __future__ import annotations

from collections.abc import Mapping

from autopilot.arming import STICK_LOW
from autopilot.params import ParamDecl
from protocol.modes import FlightMode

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


# ---------------------------------------------------------------------------- modes as objects
class ModeTargets:
    """What a mode asks of the stages below it for one step (one object per vehicle, reused).

    ``rates`` True: body-rate targets (ACRO) instead of angle targets. ``manual_throttle``
    True: the throttle stick drives the motors through the hover-centred curve (with angle
    boost where ``angle_boost``); False: height hold at the climb rate ``climb_mps``.
    ``wants_up``: the pilot asks to leave the ground (the land detector lets go).

    ``position`` True: the position controller turns the horizontal targets into the lean
    angles — a position (``pos_n_m``, ``pos_e_m``, local NED from the EKF origin) when
    ``use_pos``, approached at most at ``speed_mps``, plus the velocity ``vel_*_mps`` and
    acceleration ``acc_*_mps2`` feed-forwards. ``disarm_on_land``: touching down ends the
    flight (LAND, RTL)."""

    def __init__(self) -> None:
        self.position = False
        self.use_pos = False
        self.pos_n_m = 0.0
        self.pos_e_m = 0.0
        self.vel_n_mps = 0.0
        self.vel_e_mps = 0.0
        self.acc_n_mps2 = 0.0
        self.acc_e_mps2 = 0.0
        self.speed_mps = 0.0
        self.disarm_on_land = False
        self.rates = False
        self.roll_deg = 0.0
        self.pitch_deg = 0.0
        self.yaw_rate_dps = 0.0
        self.roll_rate_dps = 0.0
        self.pitch_rate_dps = 0.0
        self.manual_throttle = True
        self.angle_boost = False
        self.climb_mps = 0.0
        self.wants_up = False


class Mode:
    """A flight mode: from the pilot's sticks (and its own state) the targets for the next
    stage. :meth:`requires` says why it cannot be entered now ("" when it can)."""

    armable = True  # may the vehicle be armed in this mode (LAND, RTL, BRAKE: no)
    needs_position = False  # flies on the position estimate (falls back to LAND without it)

    def __init__(self, number: int, manual_throttle: bool) -> None:
        self.number = number
        self.manual_throttle = manual_throttle  # the throttle stick is the throttle (disarm ok)
        self.amax_deg = 30.0
        self.yaw_dps = 90.0

    def configure(self, v: Mapping[str, float]) -> None:
        self.amax_deg = v["ANGLE_MAX"]
        self.yaw_dps = v["PILOT_Y_RATE"]

    def requires(self) -> str:
        """Why the mode cannot be entered now ("" when it can)."""
        return ""

    def enter(self) -> None:
        """Called when the vehicle switches to this mode (its state starts here)."""

    def exit(self) -> None:
        """Called when the vehicle leaves this mode."""

    @property
    def taking_off(self) -> bool:
        """Climbing off the ground by itself (EXTENDED_SYS_STATE TAKEOFF)."""
        return False

    @property
    def landing(self) -> bool:
        """Descending to land by itself (EXTENDED_SYS_STATE LANDING)."""
        return False

    def targets(self, t: ModeTargets, roll: float, pitch: float, yaw: float, thr: float) -> None:
        """Angle targets from the sticks (± ANGLE_MAX), heading rate from the yaw stick."""
        t.position = False
        t.disarm_on_land = False
        t.rates = False
        t.roll_deg = roll * self.amax_deg
        t.pitch_deg = pitch * self.amax_deg
        t.yaw_rate_dps = yaw * self.yaw_dps


class Stabilize(Mode):
    """Angles from the sticks, manual throttle with angle boost (the paper's stabilize)."""

    def __init__(self) -> None:
        super().__init__(STABILIZE, True)

    def targets(self, t: ModeTargets, roll: float, pitch: float, yaw: float, thr: float) -> None:
        Mode.targets(self, t, roll, pitch, yaw, thr)
        t.manual_throttle = True
        t.angle_boost = True
        t.climb_mps = 0.0
        t.wants_up = thr > STICK_LOW


class Acro(Mode):
    """Body rates from the sticks (± ACRO_RP_RATE, ACRO_Y_RATE), manual throttle."""

    def __init__(self) -> None:
        super().__init__(ACRO, True)
        self.rp_dps = 180.0
        self.y_dps = 90.0

    def configure(self, v: Mapping[str, float]) -> None:
        Mode.configure(self, v)
        self.rp_dps = v["ACRO_RP_RATE"]
        self.y_dps = v["ACRO_Y_RATE"]

    def targets(self, t: ModeTargets, roll: float, pitch: float, yaw: float, thr: float) -> None:
        t.position = False
        t.disarm_on_land = False
        t.rates = True
        t.roll_rate_dps = roll * self.rp_dps
        t.pitch_rate_dps = pitch * self.rp_dps
        t.yaw_rate_dps = yaw * self.y_dps
        t.manual_throttle = True
        t.angle_boost = False
        t.climb_mps = 0.0
        t.wants_up = thr > STICK_LOW


class AltHold(Mode):
    """Angles as STABILIZE; the throttle stick is a climb rate with a dead band (Hold-Z)."""

    def __init__(self) -> None:
        super().__init__(ALT_HOLD, False)
        self.dead_band = 0.1
        self.up_mps = 2.5
        self.down_mps = 1.5

    def configure(self, v: Mapping[str, float]) -> None:
        Mode.configure(self, v)
        self.dead_band = v["PILOT_THR_DZ"]
        self.up_mps = v["PILOT_SPEED_UP"]
        self.down_mps = v["PILOT_SPEED_DN"]

    def targets(self, t: ModeTargets, roll: float, pitch: float, yaw: float, thr: float) -> None:
        Mode.targets(self, t, roll, pitch, yaw, thr)
        t.manual_throttle = False
        t.angle_boost = False
        t.climb_mps = climb_rate_from_stick(thr, self.dead_band, self.up_mps, self.down_mps)
        t.wants_up = t.climb_mps > 0.0


class FailsafeDescent(Mode):
    """Not a selectable mode: what RC loss and a critical battery fly instead of the pilot's
    mode — level, heading held, down at FS_DESC_SPEED, then disarm on the ground."""

    def __init__(self) -> None:
        super().__init__(-1, False)
        self.desc_mps = 0.8

    def configure(self, v: Mapping[str, float]) -> None:
        self.desc_mps = v["FS_DESC_SPEED"]

    def targets(self, t: ModeTargets, roll: float, pitch: float, yaw: float, thr: float) -> None:
        t.position = False
        t.disarm_on_land = False
        t.rates = False
        t.roll_deg = t.pitch_deg = t.yaw_rate_dps = 0.0
        t.manual_throttle = False
        t.angle_boost = False
        t.climb_mps = -self.desc_mps
        t.wants_up = False


def make_modes() -> dict[int, Mode]:
    """The pilot-flown modes, by ArduCopter number (:func:`autopilot.nav_modes.make_all_modes`
    adds the ones that fly on the position estimate)."""
    return {STABILIZE: Stabilize(), ACRO: Acro(), ALT_HOLD: AltHold()}
