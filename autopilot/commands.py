"""The vehicle's commands: arm/disarm with pre-arm checks, flight-mode changes, heading
targets, and the event queue that becomes STATUSTEXT. Mixed into :class:`~autopilot.vehicle.Vehicle`
(the state lives there; the control step is in ``vehicle.py``)."""

from __future__ import annotations

import math

from autopilot import modes as m
from autopilot.altitude import AltitudeController
from autopilot.arming import (
    MOTORS_ARM_DELAY,
    MOTORS_STOPPED,
    PREARM_TEXT,
    STICK_LOW,
    ArmResult,
    LandDetector,
    PreArm,
    PreArmFailure,
)
from autopilot.attitude import AttitudeController
from autopilot.estimator import Estimator
from autopilot.failsafe import FailsafeMonitor
from autopilot.mixer import Mixer
from autopilot.types import SEVERITY_CRITICAL, SEVERITY_INFO, SEVERITY_WARNING, Event
from protocol.modes import mode_name

RAD2DEG = 180.0 / math.pi


def _wrap_deg(a: float) -> float:
    a = math.fmod(a + 180.0, 360.0)
    if a < 0.0:
        a += 360.0
    return a - 180.0


class VehicleCommands:
    """Command handling of the flight core (see :class:`~autopilot.vehicle.Vehicle`, which
    sets every attribute declared here)."""

    est: Estimator
    att: AttitudeController
    alt: AltitudeController
    mixer: Mixer
    failsafe: FailsafeMonitor
    land: LandDetector
    events: list[Event]
    t_us: int
    mode: int
    modes: dict[int, m.Mode]
    mode_obj: m.Mode
    armed: bool
    motor_state: int
    stick_throttle: float
    yaw_target_deg: float
    alt_target_m: float
    _armed_at_us: int
    _landed_idle_since_us: int
    _fs_reported: int
    _climb_cmd_mps: float
    _pilot_ok: bool
    _battery_v: float
    _arming_check: int
    _arm_tilt_deg: float
    _thr_dz: float
    _batt_arm_v: float

    # ------------------------------------------------------------------ events
    def _event(self, severity: int, text: str) -> None:
        self.events.append(Event(self.t_us, severity, text))

    def pop_events(self) -> list[Event]:
        ev, self.events = self.events, []
        return ev

    # ------------------------------------------------------------------ commands
    def prearm_failures(self) -> list[PreArmFailure]:
        """The pre-arm checks that fail right now (those enabled in ARMING_CHECK)."""
        fails: list[PreArmFailure] = []
        mask = self._arming_check

        def fail(code: PreArm, detail: str = "") -> None:
            if mask & code:
                text = PREARM_TEXT[code] + (f" ({detail})" if detail else "")
                fails.append(PreArmFailure(code, text))

        est = self.est
        if not (est.healthy and est.calibrated):
            fail(PreArm.SENSORS, "calibrating" if est.healthy else "no valid samples")
        tilt = max(abs(est.roll_rad), abs(est.pitch_rad)) * RAD2DEG
        if tilt > self._arm_tilt_deg:
            fail(PreArm.ATTITUDE, f"{tilt:.0f} deg > {self._arm_tilt_deg:.0f}")
        if not est.gyro_still:
            fail(PreArm.GYRO)
        throttle_limit = 0.5 - self._thr_dz if self.mode == m.ALT_HOLD else STICK_LOW
        if self._pilot_present() and self.stick_throttle > throttle_limit:
            fail(PreArm.THROTTLE)
        if self.failsafe.rc_enabled and not self._pilot_present():
            fail(PreArm.RC)
        if self.mixer.pwm_spin_min_us <= self.mixer.pwm_spin_arm_us - 1e-9 or (
            self.mixer.pwm_max_us <= self.mixer.pwm_spin_min_us + 100.0
        ):
            fail(PreArm.PARAMS, "need MOT_SPIN_ARM ≤ MOT_SPIN_MIN < MOT_PWM_MAX")
        v = self._battery_v
        if self._batt_arm_v > 0.0 and not v >= self._batt_arm_v:
            fail(PreArm.BATTERY, f"{v:.1f} V < {self._batt_arm_v:.1f} V")
        mode = self.modes.get(self.mode)
        if mode is None:
            fail(PreArm.MODE, mode_name(self.mode))
        else:
            why = mode.requires()  # the mode itself says what it lacks
            if why:
                fail(PreArm.MODE, f"{mode_name(self.mode)}: {why}")
        return fails

    def prearm_ok(self) -> bool:
        return not self.prearm_failures()

    def arm(self, force: bool = False) -> ArmResult:
        """Arm, running the pre-arm checks unless ``force``."""
        if self.armed:
            return ArmResult(True, (), "already armed")
        if not force:
            fails = self.prearm_failures()
            if fails:
                for f in fails:
                    self._event(SEVERITY_CRITICAL, f.message)
                return ArmResult(False, tuple(fails), fails[0].message)
        if not self._sensors_usable():
            # Even a forced arm never flies on garbage.
            self._event(SEVERITY_CRITICAL, "Arm: refused, no valid sensor data")
            return ArmResult(False, (PreArmFailure(PreArm.SENSORS, "no valid sensor data"),))
        self.armed = True
        self._armed_at_us = self.t_us
        self.motor_state = MOTORS_ARM_DELAY
        self.land.reset(True)
        self._landed_idle_since_us = -1
        self._reset_controllers()
        self.yaw_target_deg = self.est.yaw_rad * RAD2DEG
        self.alt_target_m = self.est.alt_m
        self._event(SEVERITY_INFO, "Arming motors" + (" (forced)" if force else ""))
        return ArmResult(True, (), "armed")

    def disarm(self, force: bool = False, reason: str = "") -> ArmResult:
        """Disarm. In the air only with ``force`` (it stops the motors and the vehicle falls);
        the stick combo checks its own conditions (landed, or a manual-throttle mode)."""
        if not self.armed:
            return ArmResult(True, (), "already disarmed")
        if not force and not self.land.landed:
            text = "Disarm: refused, vehicle is flying"
            self._event(SEVERITY_WARNING, text)
            return ArmResult(False, (), text)
        self.armed = False
        self.motor_state = MOTORS_STOPPED
        self.failsafe.reset()
        self._fs_reported = 0
        self._event(SEVERITY_INFO, "Disarming motors" + (f": {reason}" if reason else ""))
        return ArmResult(True, (), "disarmed")

    def set_mode(self, mode: int) -> tuple[bool, str]:
        """Change flight mode; refused (with the reason) when the mode is not available."""
        mode = int(mode)
        if mode not in self.modes:
            text = f"Mode change to {mode_name(mode)} refused: not available"
            self._event(SEVERITY_WARNING, text)
            return False, text
        if mode == self.mode:
            return True, ""
        new = self.modes[mode]
        reason = new.requires()
        if reason:
            text = f"Mode change to {mode_name(mode)} refused: {reason}"
            self._event(SEVERITY_WARNING, text)
            return False, text
        self.mode = mode
        self.mode_obj = new
        self._reset_controllers()
        self.yaw_target_deg = self.est.yaw_rad * RAD2DEG
        self.alt_target_m = self.est.alt_m
        self._event(SEVERITY_INFO, f"Mode {mode_name(mode)}")
        return True, f"mode {mode_name(mode)}"

    def set_heading_target(self, heading_deg: float) -> None:
        """Hold this heading in STABILIZE/ALT_HOLD (as MAV_CMD_CONDITION_YAW does)."""
        if math.isfinite(heading_deg):
            self.yaw_target_deg = _wrap_deg(heading_deg)

    # ------------------------------------------------------------------ helpers
    def _reset_controllers(self) -> None:
        self._climb_cmd_mps = 0.0
        self.att.reset()
        self.alt.reset()
        self.mixer.clear_limits()

    def _pilot_present(self) -> bool:
        return self._pilot_ok

    def _sensors_usable(self) -> bool:
        return self.est.healthy
