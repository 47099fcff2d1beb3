"""The vehicle's commands: flight-mode changes, the GUIDED targets, heading targets, and the
event queue that becomes STATUSTEXT; arm/disarm are the arming component's
(:mod:`autopilot.arming_control`), reached through the same methods. Mixed into
:class:`~autopilot.vehicle.Vehicle` (the state lives there; the control step is in
``vehicle.py``)."""

from __future__ import annotations

import math

from autopilot import modes as m
from autopilot import nav_modes as nm
from autopilot.altitude import AltitudeController
from autopilot.arming import ArmResult, LandDetector, PreArmFailure
from autopilot.arming_control import ArmingControl
from autopilot.attitude import AttitudeController
from autopilot.auto_mode import MS_ACTIVE, Auto
from autopilot.estimator import Estimator
from autopilot.failsafe import FailsafeMonitor
from autopilot.geofence import ACTION_BRAKE, ACTION_REPORT, ACTION_RTL, Geofence
from autopilot.mixer import Mixer
from autopilot.nav import PositionMode, wrap180
from autopilot.nav_modes import Guided, Nav
from autopilot.position_control import PositionController
from autopilot.position_estimator import PositionEstimator
from autopilot.types import SEVERITY_CRITICAL, SEVERITY_INFO, SEVERITY_WARNING, Event
from protocol.modes import mode_name

RAD2DEG = 180.0 / math.pi
GUIDED = nm.GUIDED
AUTO = nm.AUTO
MAX_ALT_M = 1000.0  # GUIDED targets: at most this far above/below home
MAX_RANGE_M = 10_000.0  # and this far from it
MAX_SPEED_MPS = 20.0
NO_POSITION = nm.NO_POSITION


class VehicleCommands:
    """Command handling of the flight core (see :class:`~autopilot.vehicle.Vehicle`, which
    sets every attribute declared here)."""

    est: Estimator
    pos: PositionEstimator
    psc: PositionController
    nav: Nav
    fence: Geofence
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
    _accel_z: float
    _pilot_ok: bool
    _battery_v: float
    arming: ArmingControl

    # ------------------------------------------------------------------ events
    def _event(self, severity: int, text: str) -> None:
        self.events.append(Event(self.t_us, severity, text))

    def pop_events(self) -> list[Event]:
        ev, self.events = self.events, []
        return ev

    # ------------------------------------------------------------------ commands
    def prearm_failures(self, by_command: bool = False) -> list[PreArmFailure]:
        """The pre-arm checks that fail right now (see ``arming_control``)."""
        return self.arming.prearm_failures(by_command)

    def prearm_ok(self) -> bool:
        return not self.arming.prearm_failures()

    def arm(self, force: bool = False, by_command: bool = False) -> ArmResult:
        """Arm, running the pre-arm checks unless ``force``; ``by_command``: a GCS's or script's
        arm command, not the stick combo (see ``arming_control``)."""
        return self.arming.arm(force, by_command)

    def disarm(self, force: bool = False, reason: str = "") -> ArmResult:
        """Disarm; in the air only with ``force`` (see ``arming_control``)."""
        return self.arming.disarm(force, reason)

    def set_mode(self, mode: int) -> tuple[bool, str]:
        """Change flight mode; refused (with the reason) when the mode is not available."""
        mode = int(mode)
        if mode not in self.modes:
            text = f"Mode change to {mode_name(mode)} refused: not available"
            self._event(SEVERITY_WARNING, text)
            return False, text
        if mode == self.mode:
            return True, ""
        reason = self.modes[mode].requires()
        if reason:
            text = f"Mode change to {mode_name(mode)} refused: {reason}"
            self._event(SEVERITY_WARNING, text)
            return False, text
        self._switch_mode(mode, False)
        return True, f"mode {mode_name(mode)}"

    def _fall_back(self, mode: int, why: str) -> None:
        """Leave the mode flown for ``mode`` (its requirements are gone), saying why."""
        old = self.mode
        if self._switch_mode(mode, True):
            self._event(
                SEVERITY_WARNING, f"{mode_name(old)}: {why}, switching to {mode_name(mode)}"
            )

    # ------------------------------------------------------------------ the geofence
    def _check_fence(self) -> None:
        """Act on a breach (docs/architecture.md §3, Geofence): where the vehicle would stop
        if it braked now is outside the fence → FENCE_ACTION, in this control step."""
        f = self.fence
        nav, pos, est = self.nav, self.pos, self.est
        sn, se, salt = f.stopping_point(
            pos.pn_m, pos.pe_m, pos.vn_mps, pos.ve_mps, est.alt_m - nav.home_alt_m,
            est.climb_mps, nav.brake_acc, self.psc.angle_max_deg, self._accel_z,
        )  # fmt: skip
        bits = f.outside(sn, se, salt, nav.home_n_m, nav.home_e_m, pos.pos_ok)
        old = f.breached
        if bits == old:
            return
        f.breached = bits
        if not bits:
            self._event(SEVERITY_INFO, "Fence: back inside")
            return
        if not bits & ~old:
            return  # fewer of the limits than before: acted on already
        f.breaches += 1
        what = f.describe(bits, sn, se, salt, nav.home_n_m, nav.home_e_m)
        action = f.action
        target = nm.LAND
        if action == ACTION_REPORT:
            target = -1
        elif action == ACTION_RTL and not self.modes[nm.RTL].requires():
            target = nm.RTL
        elif action == ACTION_BRAKE and pos.pos_ok:
            target = nm.BRAKE
        if target < 0 or self.mode in (target, nm.LAND):
            self._event(SEVERITY_CRITICAL, f"Fence breach: {what} where it would stop")
            return
        self._switch_mode(target, True)
        mode = self.mode_obj
        if isinstance(mode, PositionMode):
            mode.hard_stop = True
        self._event(
            SEVERITY_CRITICAL, f"Fence breach: {what} where it would stop, {mode_name(target)}"
        )

    def _switch_mode(self, mode: int, fallback: bool) -> bool:
        """Fly ``mode`` from the next step (its checks already passed, or a fallback)."""
        if mode == self.mode or mode not in self.modes:
            return False
        new = self.modes[mode]
        self.mode_obj.exit()
        self.mode = mode
        self.mode_obj = new
        self._reset_controllers()
        est = self.est
        self.yaw_target_deg = est.yaw_rad * RAD2DEG
        self.alt_target_m = est.alt_m
        new.enter()
        self.psc.seed_integrator(est.roll_rad * RAD2DEG, est.pitch_rad * RAD2DEG, est.yaw_rad)
        if not fallback:
            self._event(SEVERITY_INFO, f"Mode {mode_name(mode)}")
        return True

    # ------------------------------------------------------------------ GUIDED
    def _guided(self, what: str, flying: bool) -> tuple[object | None, str]:
        """The GUIDED mode object when ``what`` can be done now, else (None, the reason)."""
        if self.mode != GUIDED:
            return None, f"{what}: refused, mode {mode_name(self.mode)} is not GUIDED"
        if not self.armed:
            return None, f"{what}: refused, not armed"
        if flying and self.land.landed:
            return None, f"{what}: refused, on the ground (take off first)"
        if not self.pos.pos_ok:
            return None, f"{what}: refused, {NO_POSITION}"
        return self.modes[GUIDED], ""

    def _refuse(self, text: str) -> tuple[bool, str]:
        self._event(SEVERITY_WARNING, text)
        return False, text

    def statustext_refusal(self, text: str) -> None:
        """Tell the operator why a request was refused (a warning STATUSTEXT)."""
        self._event(SEVERITY_WARNING, text)

    def guided_takeoff(self, alt_above_home_m: float) -> tuple[bool, str]:
        """MAV_CMD_NAV_TAKEOFF: climb to this height above home (GUIDED, armed, landed)."""
        g, why = self._guided("Takeoff", False)
        if g is None:
            return self._refuse(why)
        if not self.land.landed:
            return self._refuse("Takeoff: refused, already flying")
        if not (math.isfinite(alt_above_home_m) and 0.5 <= alt_above_home_m <= MAX_ALT_M):
            return self._refuse(
                f"Takeoff: refused, altitude {alt_above_home_m:g} m not in 0.5..{MAX_ALT_M:g}"
            )
        assert isinstance(g, Guided)
        g.takeoff(self.nav.home_alt_m + alt_above_home_m)
        self._event(SEVERITY_INFO, f"Takeoff to {alt_above_home_m:.1f} m")
        return True, ""

    def guided_goto(self, n_m: float, e_m: float, alt_m: float) -> tuple[bool, str]:
        """Fly a straight leg to a local point (NED metres from the EKF origin; ``alt_m`` in the
        estimator's altitude frame) at WPNAV_SPEED."""
        g, why = self._guided("Go to", True)
        if g is None:
            return self._refuse(why)
        bad = self._bad_target(n_m, e_m, alt_m)
        if bad:
            return self._refuse(f"Go to: refused, {bad}")
        assert isinstance(g, Guided)
        g.goto(n_m, e_m, alt_m)
        return True, ""

    def guided_velocity(self, vn: float, ve: float, vd: float) -> tuple[bool, str]:
        """Fly this NED velocity (m/s) for 3 s (repeat to keep it)."""
        g, why = self._guided("Velocity", True)
        if g is None:
            return self._refuse(why)
        lim = MAX_SPEED_MPS
        if not all(math.isfinite(x) and abs(x) <= lim for x in (vn, ve, vd)):
            return self._refuse(f"Velocity: refused, needs finite values within ±{lim:g} m/s")
        assert isinstance(g, Guided)
        g.velocity(vn, ve, vd)
        return True, ""

    def guided_pos_vel(
        self, n_m: float, e_m: float, alt_m: float, vn: float, ve: float
    ) -> tuple[bool, str]:
        """Be at this point, moving at this velocity (a trajectory the caller streams)."""
        g, why = self._guided("Position target", True)
        if g is None:
            return self._refuse(why)
        bad = self._bad_target(n_m, e_m, alt_m)
        if not bad and not all(math.isfinite(x) and abs(x) <= MAX_SPEED_MPS for x in (vn, ve)):
            bad = f"velocity needs finite values within ±{MAX_SPEED_MPS:g} m/s"
        if bad:
            return self._refuse(f"Position target: refused, {bad}")
        assert isinstance(g, Guided)
        g.pos_vel(n_m, e_m, alt_m, vn, ve)
        return True, ""

    # ------------------------------------------------------------------ AUTO
    @property
    def auto(self) -> Auto:
        """The AUTO mode: the mission, its current item and progress."""
        a = self.modes[AUTO]
        assert isinstance(a, Auto)
        return a

    def mission_start(self, first_seq: int = 0) -> tuple[bool, str]:
        """MAV_CMD_MISSION_START (ArduCopter's rule): armed, switch to AUTO and fly the
        mission — from item ``first_seq`` when it is one, else where AUTO would."""
        if not self.armed:
            return self._refuse("Mission start: refused, not armed")
        auto = self.auto
        if first_seq > 0 and not auto.set_current(first_seq):
            return self._refuse(f"Mission start: refused, no item {first_seq}")
        if self.mode == AUTO:
            if auto.state != MS_ACTIVE:
                auto.enter()
            return True, ""
        return self.set_mode(AUTO)

    def mission_set_current(self, seq: int) -> tuple[bool, str]:
        """MISSION_SET_CURRENT / MAV_CMD_DO_SET_MISSION_CURRENT: fly item ``seq`` next."""
        if not self.auto.set_current(seq):
            return self._refuse(f"Set mission item: refused, no item {seq}")
        self._event(SEVERITY_INFO, f"Mission: next item {seq}")
        return True, ""

    def set_speed(self, speed_mps: float) -> tuple[bool, str]:
        """MAV_CMD_DO_CHANGE_SPEED: the horizontal speed of GUIDED/RTL legs from now on."""
        if not (math.isfinite(speed_mps) and 0.2 <= speed_mps <= MAX_SPEED_MPS):
            return self._refuse(
                f"Change speed: refused, {speed_mps:g} m/s not in 0.2..{MAX_SPEED_MPS:g}"
            )
        self.nav.speed_override_mps = speed_mps
        self._event(SEVERITY_INFO, f"Speed {speed_mps:.1f} m/s")
        return True, ""

    def _bad_target(self, n_m: float, e_m: float, alt_m: float) -> str:
        if not all(math.isfinite(x) for x in (n_m, e_m, alt_m)):
            return "target not finite"
        dn, de = n_m - self.nav.home_n_m, e_m - self.nav.home_e_m
        if dn * dn + de * de > MAX_RANGE_M * MAX_RANGE_M:
            return f"target more than {MAX_RANGE_M / 1000:g} km from home"
        nav = self.nav
        alt = alt_m - nav.home_alt_m
        if not -MAX_ALT_M <= alt <= MAX_ALT_M:
            return f"altitude {alt:g} m above home out of range"
        f = self.fence
        if f.enabled:
            bits = f.outside(n_m, e_m, alt, nav.home_n_m, nav.home_e_m, True)
            if bits:
                return (
                    "outside the fence ("
                    + f.describe(bits, n_m, e_m, alt, nav.home_n_m, nav.home_e_m)
                    + ")"
                )
        return ""

    def set_heading_target(self, heading_deg: float) -> None:
        """Hold this heading in STABILIZE/ALT_HOLD (as MAV_CMD_CONDITION_YAW does)."""
        if math.isfinite(heading_deg):
            self.yaw_target_deg = wrap180(heading_deg)

    # ------------------------------------------------------------------ helpers
    def _reset_controllers(self) -> None:
        self._climb_cmd_mps = 0.0
        self.psc.reset()
        self.att.reset()
        self.alt.reset()
        self.mixer.clear_limits()
