"""Arming as a component of the vehicle: the pre-arm checks, arm and disarm.

The checks have stable codes (:class:`~autopilot.arming.PreArm`, the ``ARMING_CHECK`` bits) and
say what fails in words; the flight mode flown is asked what it lacks (``Mode.requires``) and
whether it may be armed in at all (``Mode.armable``: not LAND, RTL, BRAKE). Arming resets the
controllers, captures the heading and altitude targets, sets home where the vehicle stands (with
a position estimate) and starts the motors' ``ARMING_DELAY_S``. A forced arm skips the checks
but never arms on sensor data the estimator does not trust.

State (armed, motor state, targets) lives on the :class:`~autopilot.vehicle.Vehicle`, which
owns one :class:`ArmingControl` and delegates ``arm``/``disarm``/``prearm_failures`` to it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import TYPE_CHECKING

from autopilot.arming import (
    MOTORS_ARM_DELAY,
    MOTORS_STOPPED,
    PREARM_TEXT,
    STICK_LOW,
    ArmResult,
    PreArm,
    PreArmFailure,
)
from autopilot.geofence import CIRCLE, ZONES
from autopilot.types import SEVERITY_CRITICAL, SEVERITY_INFO, SEVERITY_WARNING
from protocol.modes import FlightMode, mode_name

if TYPE_CHECKING:
    from autopilot.vehicle import Vehicle

RAD2DEG = 180.0 / math.pi
# Armed by a GCS or script command in these modes, the throttle stick is not checked: the
# vehicle flies itself there (ArduCopter's AP_Arming_Copter::arm_checks, MAVLink and scripting
# arming in Guided or Auto).
COMMAND_ARMS_ANY_THROTTLE = (int(FlightMode.GUIDED), int(FlightMode.AUTO))


class ArmingControl:
    """Pre-arm checks, arm and disarm of one vehicle ``v``."""

    def __init__(self, v: Vehicle) -> None:
        self.v = v
        self.check_mask = 255
        self.tilt_max_deg = 25.0
        self.batt_min_v = 14.0
        self.thr_dead_band = 0.1

    def configure(self, p: Mapping[str, float]) -> None:
        self.check_mask = int(p["ARMING_CHECK"])
        self.tilt_max_deg = p["ARMING_TILT_DEG"]
        self.batt_min_v = p["BATT_ARM_VOLT"]
        self.thr_dead_band = p["PILOT_THR_DZ"]

    def prearm_failures(self, by_command: bool = False) -> list[PreArmFailure]:
        """The pre-arm checks that fail right now (those enabled in ARMING_CHECK); for an arm
        ``by_command`` (a GCS or script, not the sticks) in GUIDED or AUTO the throttle stick is
        not checked."""
        v = self.v
        fails: list[PreArmFailure] = []
        mask = self.check_mask

        def fail(code: PreArm, detail: str = "") -> None:
            if mask & code:
                text = PREARM_TEXT[code] + (f" ({detail})" if detail else "")
                fails.append(PreArmFailure(code, text))

        est = v.est
        if not (est.healthy and est.calibrated):
            fail(PreArm.SENSORS, "calibrating" if est.healthy else "no valid samples")
        tilt = max(abs(est.roll_rad), abs(est.pitch_rad)) * RAD2DEG
        if tilt > self.tilt_max_deg:
            fail(PreArm.ATTITUDE, f"{tilt:.0f} deg > {self.tilt_max_deg:.0f}")
        if not est.gyro_still:
            fail(PreArm.GYRO)
        mode = v.modes.get(v.mode)
        # The throttle stick: above idle in a manual-throttle mode, or asking to climb (above
        # the dead band) where it is a climb rate; not checked for a command in GUIDED/AUTO.
        climb_rate_stick = mode is not None and not mode.manual_throttle
        throttle_limit = 0.5 + self.thr_dead_band if climb_rate_stick else STICK_LOW
        pilot = v._pilot_ok
        check_throttle = not (by_command and v.mode in COMMAND_ARMS_ANY_THROTTLE)
        if check_throttle and pilot and v.stick_throttle > throttle_limit:
            fail(PreArm.THROTTLE)
        if v.failsafe.rc_enabled and not pilot:
            fail(PreArm.RC)
        mx = v.mixer
        if mx.pwm_spin_min_us <= mx.pwm_spin_arm_us - 1e-9 or (
            mx.pwm_max_us <= mx.pwm_spin_min_us + 100.0
        ):
            fail(PreArm.PARAMS, "need MOT_SPIN_ARM ≤ MOT_SPIN_MIN < MOT_PWM_MAX")
        volts = v._battery_v
        if self.batt_min_v > 0.0 and not volts >= self.batt_min_v:
            fail(PreArm.BATTERY, f"{volts:.1f} V < {self.batt_min_v:.1f} V")
        f = v.fence
        if f.enabled:
            pos = v.pos
            if f.types & (CIRCLE | ZONES) and not pos.pos_ok:
                fail(PreArm.FENCE, "needs a position estimate (GPS)")
            else:  # home (the circle's centre) is set where it arms
                bits = f.outside(pos.pn_m, pos.pe_m, 0.0, pos.pn_m, pos.pe_m, pos.pos_ok)
                if bits:
                    fail(PreArm.FENCE, "vehicle outside the fence: " + f.describe(
                        bits, pos.pn_m, pos.pe_m, 0.0, pos.pn_m, pos.pe_m))  # fmt: skip
        if mode is None or not mode.armable:
            fail(PreArm.MODE, mode_name(v.mode))
        else:
            why = mode.requires()  # the mode itself says what it lacks
            if why:
                fail(PreArm.MODE, f"{mode_name(v.mode)}: {why}")
        return fails

    def arm(self, force: bool = False, by_command: bool = False) -> ArmResult:
        """Arm, running the pre-arm checks unless ``force``; ``by_command``: asked by a GCS or
        script (MAV_CMD_COMPONENT_ARM_DISARM), not by the stick combo."""
        v = self.v
        if v.armed:
            return ArmResult(True, (), "already armed")
        if not force:
            fails = self.prearm_failures(by_command)
            if fails:
                for f in fails:
                    v._event(SEVERITY_CRITICAL, f.message)
                return ArmResult(False, tuple(fails), fails[0].message)
        if not v.est.healthy:
            # Even a forced arm never flies on garbage.
            v._event(SEVERITY_CRITICAL, "Arm: refused, no valid sensor data")
            return ArmResult(False, (PreArmFailure(PreArm.SENSORS, "no valid sensor data"),))
        v.armed = True
        v._armed_at_us = v.t_us
        v.motor_state = MOTORS_ARM_DELAY
        v.land.reset(True)
        v.fence.breached = 0  # a new flight: the first breach of it acts
        v._landed_idle_since_us = -1
        v._reset_controllers()
        v.yaw_target_deg = v.est.yaw_rad * RAD2DEG
        v.alt_target_m = v.est.alt_m
        v.nav.armed = True
        if v.pos.pos_ok:
            v.nav.set_home_here()  # home is where the vehicle arms (ArduCopter)
        v.mode_obj.enter()
        v._event(SEVERITY_INFO, "Arming motors" + (" (forced)" if force else ""))
        return ArmResult(True, (), "armed")

    def disarm(self, force: bool = False, reason: str = "") -> ArmResult:
        """Disarm. In the air only with ``force`` (it stops the motors and the vehicle falls);
        the stick combo checks its own conditions (landed, or a manual-throttle mode)."""
        v = self.v
        if not v.armed:
            return ArmResult(True, (), "already disarmed")
        if not force and not v.land.landed:
            text = "Disarm: refused, vehicle is flying"
            v._event(SEVERITY_WARNING, text)
            return ArmResult(False, (), text)
        v.armed = False
        v.nav.armed = False
        v.motor_state = MOTORS_STOPPED
        v.failsafe.reset()
        v._fs_reported = 0
        v._event(SEVERITY_INFO, "Disarming motors" + (f": {reason}" if reason else ""))
        return ArmResult(True, (), "disarmed")
