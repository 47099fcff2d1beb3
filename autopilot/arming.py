"""Arming (the paper's "stand-by", Sect. 10.4): stick combos, pre-arm checks, landing, auto-disarm.

* Arm: throttle low + yaw full right held ``ARMING_STICK_S`` (2 s) on the vehicle clock, or the
  arm command. Disarm: throttle low + yaw full left 2 s (landed or manual-throttle modes only),
  the command, or auto-disarm after ``DISARM_DELAY`` s landed with the throttle low.
* Pre-arm checks have stable codes (:class:`PreArm`, bit values also used in
  ``ARMING_CHECK``) and human texts; a forced arm skips them.
* After arming the motors wait ``ARMING_DELAY_S`` at PWM_MIN before spinning up (a warning to
  anyone near the props), then idle at ``MOT_SPIN_ARM`` while landed.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntFlag

from autopilot.params import ParamDecl

PARAMS = (
    ParamDecl("ARMING_CHECK", 511, 0, 511, "", "bitmask of pre-arm checks to run (0 none)", True),
    ParamDecl("ARMING_TILT_DEG", 25.0, 1.0, 90.0, "deg", "max tilt for arming"),
    ParamDecl("ARMING_STICK_S", 2.0, 0.5, 10.0, "s", "hold time of the arm/disarm stick combo"),
    ParamDecl("ARMING_DELAY_S", 1.0, 0.0, 5.0, "s", "motors stay stopped this long after arming"),
    ParamDecl("DISARM_DELAY", 10.0, 0.0, 127.0, "s", "auto-disarm after this long landed (0 off)"),
    ParamDecl("BATT_ARM_VOLT", 14.0, 0.0, 60.0, "V", "min battery voltage to arm (0 off)"),
)

# Motor states of an armed/disarmed vehicle.
MOTORS_STOPPED = 0  # disarmed
MOTORS_ARM_DELAY = 1  # armed, waiting ARMING_DELAY_S with motors stopped
MOTORS_GROUND_IDLE = 2  # armed, landed, throttle low: spin at MOT_SPIN_ARM
MOTORS_FLYING = 3  # full control

STICK_LOW = 0.05  # throttle stick below this counts as "low"
STICK_FULL = 0.9  # |yaw stick| above this counts as "full"
LAND_TRIGGER_S = 1.0


class PreArm(IntFlag):
    """Pre-arm check codes (stable: they appear in logs, texts and ``ARMING_CHECK``)."""

    SENSORS = 1
    ATTITUDE = 2
    THROTTLE = 4
    GYRO = 8
    PARAMS = 16
    BATTERY = 32
    MODE = 64
    RC = 128
    FENCE = 256


PREARM_TEXT = {
    PreArm.SENSORS: "Sensors unhealthy or not calibrated",
    PreArm.ATTITUDE: "Leaning too far",
    PreArm.THROTTLE: "Throttle too high",
    PreArm.GYRO: "Gyros not still",
    PreArm.PARAMS: "Parameters invalid",
    PreArm.BATTERY: "Battery voltage too low",
    PreArm.MODE: "Mode not armable",
    PreArm.RC: "No pilot input (RC)",
    PreArm.FENCE: "Fence",
}


@dataclass(frozen=True, slots=True)
class PreArmFailure:
    code: PreArm
    text: str

    @property
    def message(self) -> str:
        return f"PreArm: {self.text}"


@dataclass(frozen=True, slots=True)
class ArmResult:
    """Outcome of an arm/disarm request: ``ok`` and, when refused, the reasons."""

    ok: bool
    reasons: tuple[PreArmFailure, ...] = ()
    text: str = ""


class StickCombo:
    """Detects the arm (yaw right) and disarm (yaw left) combos held for ``hold_s``."""

    __slots__ = ("_fired", "_since_us", "_which", "hold_s")

    @property
    def active(self) -> bool:
        """A combo is being held (the caller must keep calling :meth:`update`)."""
        return self._which != 0

    def __init__(self) -> None:
        self.hold_s = 2.0
        self._which = 0
        self._since_us = 0
        self._fired = False

    def update(self, throttle: float, yaw: float, t_us: int) -> int:
        """+1 when the arm combo completes, −1 for disarm, 0 otherwise (once per hold)."""
        which = 0
        if throttle < STICK_LOW:
            if yaw > STICK_FULL:
                which = 1
            elif yaw < -STICK_FULL:
                which = -1
        if which != self._which:
            self._which = which
            self._since_us = t_us
            self._fired = False
            return 0
        if which == 0 or self._fired:
            return 0
        if t_us - self._since_us >= self.hold_s * 1e6:
            self._fired = True
            return which
        return 0


class LandDetector:
    """Landed when the throttle is at its floor, the vehicle is not moving vertically and the
    accelerometer reads ≈ 1 g, all for ``LAND_TRIGGER_S`` (ArduCopter's criteria)."""

    __slots__ = ("_since_us", "landed")

    def __init__(self) -> None:
        self.landed = True
        self._since_us = -1

    @property
    def timing(self) -> bool:
        """The conditions held at the last update (a landing may be under way)."""
        return self._since_us >= 0

    def reset(self, landed: bool = True) -> None:
        self.landed = landed
        self._since_us = -1

    def update(self, throttle_low: bool, climb_mps: float, accel2_mps4: float, t_us: int) -> bool:
        """Feed one step (``accel2_mps4``: squared specific force); True when it just landed."""
        if self.landed:
            return False
        if throttle_low and -1.0 < climb_mps < 1.0 and _ACCEL2_LO < accel2_mps4 < _ACCEL2_HI:
            if self._since_us < 0:
                self._since_us = t_us
            elif t_us - self._since_us >= LAND_TRIGGER_S * 1e6:
                self.landed = True
                return True
        else:
            self._since_us = -1
        return False


_ACCEL2_LO = (9.80665 - 1.5) ** 2
_ACCEL2_HI = (9.80665 + 1.5) ** 2
