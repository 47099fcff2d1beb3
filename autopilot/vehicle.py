"""``Vehicle.step(sensors, pilot, t_us) -> outputs``: the whole flight core in one pure call.

Per step: estimate → failsafes → pilot input and arming → the mode (a
:class:`~autopilot.modes.Mode`, or the failsafe descent) fills the targets → cascade attitude
control → throttle (manual or height hold) → mixer → land detector. Everything runs on the clock
passed in (``t_us``, the sim's ``time_usec`` in SITL); nothing here reads a clock, a socket or a
thread. Commands (arm, disarm, mode) are methods; what the operator must be told is queued as
:class:`~autopilot.types.Event` and drained with :meth:`Vehicle.pop_events`.
"""

from __future__ import annotations

import math

from autopilot import modes as m
from autopilot import nav_modes as nm
from autopilot.altitude import AltitudeController
from autopilot.arming import (
    MOTORS_ARM_DELAY,
    MOTORS_FLYING,
    MOTORS_GROUND_IDLE,
    MOTORS_STOPPED,
    STICK_LOW,
    LandDetector,
    StickCombo,
)
from autopilot.arming_control import ArmingControl
from autopilot.attitude import AttitudeController
from autopilot.commands import VehicleCommands
from autopilot.estimator import Estimator
from autopilot.failsafe import Failsafe, FailsafeMonitor, failsafe_messages
from autopilot.failsafe_actions import ACTED_BITS, rc_plan, respond_all
from autopilot.mixer import Mixer
from autopilot.params import ParamRegistry, make_registry
from autopilot.position_control import PositionController
from autopilot.position_estimator import PositionEstimator
from autopilot.types import (
    SEVERITY_INFO,
    SEVERITY_WARNING,
    Event,
    Outputs,
    PilotInput,
)
from protocol.hil import GpsFix, SensorFrame

RAD2DEG = 180.0 / math.pi
NOMINAL_DT_S = 0.0025
MAX_DT_S = 0.05
YAW_LEAD_MAX_DEG = 45.0
TOUCHDOWN_SINK_MPS = 0.25  # heading target never runs further than this ahead of the vehicle

_FS_DESCENT = int(Failsafe.RC)  # level and descend, then disarm (pilot-flown modes)
_FS_SENSORS = int(Failsafe.SENSORS)
_FS_RC = int(Failsafe.RC)


class Vehicle(VehicleCommands):
    """The flight core. Construct with a parameter registry (or a preset name)."""

    def __init__(self, params: ParamRegistry | None = None, preset: str = "tuned") -> None:
        self.params = params if params is not None else make_registry(preset)
        self.est = Estimator()
        self.pos = PositionEstimator()
        self.psc = PositionController()
        self.nav = nm.Nav(self.est, self.pos, self.psc)
        self.fence = self.nav.fence
        self.att = AttitudeController()
        self.alt = AltitudeController()
        self.mixer = Mixer()
        self.failsafe = FailsafeMonitor()
        self.combo = StickCombo()
        self.land = LandDetector()
        self.arming = ArmingControl(self)
        self.outputs = Outputs()
        self.events: list[Event] = []
        self.mode = m.STABILIZE
        self.modes = nm.make_all_modes(self.nav)
        self.mode_obj: m.Mode = self.modes[m.STABILIZE]
        self._descent = m.FailsafeDescent()
        self._targets = m.ModeTargets()
        self.armed = False
        self.motor_state = MOTORS_STOPPED
        self.t_us = 0
        self._last_t_us = -1
        self._armed_at_us = 0
        self._landed_idle_since_us = -1
        self._mode_slot = 0
        self._fs_reported = 0
        # Pilot state: the last finite sticks (NaN/inf input is ignored and counted).
        self.stick_roll = self.stick_pitch = self.stick_yaw = 0.0
        self.stick_throttle = 0.0
        self.rejected_pilot_inputs = 0
        self._pilot_ok = False
        self._battery_v = math.nan
        # Targets (for ATTITUDE_TARGET telemetry and tests).
        self.roll_target_deg = self.pitch_target_deg = 0.0
        self.yaw_target_deg = 0.0
        self.alt_target_m = 0.0
        self.climb_target_mps = 0.0
        self._configure("")
        self.params.subscribe(self._on_param)

    # ------------------------------------------------------------------ parameters
    def _on_param(self, name: str, value: float) -> None:
        self._configure(name)

    def _configure(self, changed: str) -> None:
        """Copy parameter values into the controllers: on any change (rare), so the hot path
        does no lookups and a set takes effect on the next step."""
        v = self.params
        self.est.configure(v)
        self.pos.configure(v)
        self.psc.configure(v)
        self.nav.configure(v)
        self.att.configure(v)
        hover = self.alt.hover_throttle if self.armed else None
        self.alt.configure(v)
        if hover is not None and changed != "MOT_THST_HOVER":
            self.alt.set_hover_throttle(hover)
        self.mixer.configure(v)
        self.failsafe.configure(v)
        for mode in self.modes.values():
            mode.configure(v)
        self._descent.configure(v)
        self.combo.hold_s = v["ARMING_STICK_S"]
        self._thr_dz = v["PILOT_THR_DZ"]
        self._accel_z = v["PILOT_ACCEL_Z"]
        self._fltmodes = tuple(int(v[f"FLTMODE{i}"]) for i in range(1, 7))
        self.arming.configure(v)
        self._arm_delay_us = int(v["ARMING_DELAY_S"] * 1e6)
        self._disarm_delay_us = int(v["DISARM_DELAY"] * 1e6)

    # ------------------------------------------------------------------ the step
    def step(self, s: SensorFrame, pilot: PilotInput, t_us: int) -> Outputs:
        """Advance the flight core to ``t_us`` with one sensor sample and the pilot's sticks.

        The hot path of the whole stack: attribute lookups are cached in locals on purpose.
        """
        last = self._last_t_us
        dt = (t_us - last) * 1e-6 if last >= 0 else NOMINAL_DT_S
        if not 0.0 < dt <= MAX_DT_S:
            dt = NOMINAL_DT_S
        self._last_t_us = t_us
        self.t_us = t_us
        est = self.est
        land = self.land
        mixer = self.mixer
        est.flying = self.motor_state == MOTORS_FLYING and not land.landed
        est.update(s, dt)
        pos = self.pos
        if pos.has_origin:
            an, ae = est.ned_horizontal_accel(s.accel_x_mps2, s.accel_y_mps2, s.accel_z_mps2)
            pos.predict(an, ae, dt, t_us)
        nav = self.nav
        nav.dt_s = dt
        nav.t_us = t_us
        nav.landed = land.landed
        # The throttle at its floor while not sinking: the ground may have us (LAND levels then).
        # Sinking, the floor is only the attitude control asking for room (a gust): not that.
        nav.touching_down = mixer.limit_thr_low and est.climb_mps > -TOUCHDOWN_SINK_MPS
        bv = s.battery_voltage_v
        if bv == bv:
            self._battery_v = bv
        self._read_pilot(pilot, t_us)
        fs = self.failsafe.update(t_us, self._pilot_ok, pilot.time_us, est.healthy, bv, pos.pos_ok)
        if fs != self._fs_reported:
            self._report_failsafe(fs)
        out = self.outputs
        out.mode = self.mode
        thr_stick = self.stick_throttle

        # Stick combos (only with live pilot input, and only worth a call with throttle low).
        combo = self.combo
        if self._pilot_ok and (thr_stick < STICK_LOW or combo.active):
            which = combo.update(thr_stick, self.stick_yaw, t_us)
            if which > 0 and not self.armed:
                self.arm()
            elif which < 0 and self.armed:
                if land.landed or self.mode_obj.manual_throttle:
                    self.disarm(force=True, reason="stick combo")
                else:
                    self._event(SEVERITY_WARNING, "Disarm: refused, vehicle is flying")

        if not self.armed:
            out.motor_pwm_us = mixer.all_at(mixer.pwm_min_us)
            out.armed = False
            return out
        out.armed = True

        if self.motor_state == MOTORS_ARM_DELAY:
            if t_us - self._armed_at_us < self._arm_delay_us:
                out.motor_pwm_us = mixer.all_at(mixer.pwm_min_us)
                return out
            self.motor_state = MOTORS_GROUND_IDLE
        if fs & _FS_SENSORS:
            return self._sensor_failsafe(out)
        if self.mode_obj.needs_position and not pos.pos_ok:
            self._fall_back(nm.LAND, "position estimate lost")
        if nav.fence.enabled and not land.landed:
            self._check_fence()

        # The mode (or the failsafe descent) turns the sticks into targets.
        failsafe_descent = fs & _FS_DESCENT
        if failsafe_descent and (self.mode_obj.needs_position or self.mode == nm.LAND):
            failsafe_descent = self._position_failsafe(fs)
        tg = self._targets
        source = self._descent if failsafe_descent else self.mode_obj
        source.targets(tg, self.stick_roll, self.stick_pitch, self.stick_yaw, thr_stick)
        if nav.messages:
            self._drain_nav_messages()
        wants_up = tg.wants_up
        manual_thr = tg.manual_throttle
        climb_ff = tg.climb_mps

        # Landed with the throttle low: idle on the ground, controllers held in reset.
        if land.landed:
            if not wants_up:
                why = (
                    "failsafe, landed"
                    if failsafe_descent
                    else "landed"
                    if tg.disarm_on_land
                    else ""
                )
                return self._ground_idle(out, t_us, why)
            land.reset(False)  # take-off
            nav.landed = False
        self._landed_idle_since_us = -1
        self.motor_state = MOTORS_FLYING

        # Position modes: position P → velocity PID → acceleration → lean angles.
        if tg.position:
            psc = self.psc
            vn_cmd = tg.vel_n_mps
            ve_cmd = tg.vel_e_mps
            if tg.use_pos:
                dvn, dve = psc.velocity_demand(
                    pos.pn_m, pos.pe_m, tg.pos_n_m, tg.pos_e_m, tg.speed_mps
                )
                vn_cmd += dvn
                ve_cmd += dve
            tg.roll_deg, tg.pitch_deg = psc.lean_angles(
                vn_cmd, ve_cmd, pos.vn_mps, pos.ve_mps, tg.acc_n_mps2, tg.acc_e_mps2,
                est.yaw_rad, dt,
            )  # fmt: skip

        # Attitude: angle P → rate PID (ACRO: sticks → rates directly).
        att = self.att
        yaw_deg = est.yaw_rad * RAD2DEG
        if tg.rates:
            att.rate_target_roll_dps = tg.roll_rate_dps
            att.rate_target_pitch_dps = tg.pitch_rate_dps
            att.rate_target_yaw_dps = tg.yaw_rate_dps
            self.roll_target_deg = est.roll_rad * RAD2DEG
            self.pitch_target_deg = est.pitch_rad * RAD2DEG
            self.yaw_target_deg = yaw_deg
        else:
            yaw_rate_ff = tg.yaw_rate_dps
            roll_t = tg.roll_deg
            pitch_t = tg.pitch_deg
            yt = self.yaw_target_deg + yaw_rate_ff * dt
            yerr = yt - yaw_deg  # both in [-180, 180]: one wrap is enough
            if yerr > 180.0:
                yerr -= 360.0
            elif yerr < -180.0:
                yerr += 360.0
            if yerr > YAW_LEAD_MAX_DEG:
                yerr = YAW_LEAD_MAX_DEG
                yt = yaw_deg + yerr
            elif yerr < -YAW_LEAD_MAX_DEG:
                yerr = -YAW_LEAD_MAX_DEG
                yt = yaw_deg + yerr
            if yt > 180.0:
                yt -= 360.0
            elif yt < -180.0:
                yt += 360.0
            self.yaw_target_deg = yt
            self.roll_target_deg = roll_t
            self.pitch_target_deg = pitch_t
            att.angle_to_rate(
                roll_t - est.roll_rad * RAD2DEG,
                pitch_t - est.pitch_rad * RAD2DEG,
                yerr,
                yaw_rate_ff,
                dt,
            )
        att.rate_to_output(
            est.roll_rate_rps * RAD2DEG,
            est.pitch_rate_rps * RAD2DEG,
            est.yaw_rate_rps * RAD2DEG,
            dt,
            mixer,
        )

        # Throttle: manual through the hover-centred curve, or height hold.
        tilt_cos = est.tilt_cos
        alt = self.alt
        lo = mixer.pwm_min_us
        if manual_thr:
            thr = m.manual_throttle(thr_stick, alt.hover_throttle)
            if tg.angle_boost and tilt_cos > 0.5:
                thr /= tilt_cos  # angle boost
            throttle_us = lo + thr * (mixer.pwm_max_us - lo)
            self.alt_target_m = est.alt_m
            self.climb_target_mps = 0.0
        else:
            # Slew the pilot's climb rate so the target starts and stops like a real vehicle
            # can (no overshoot when the stick is centred at full climb).
            dv = self._accel_z * dt
            c = self._climb_cmd_mps
            climb_ff = c + dv if climb_ff > c + dv else c - dv if climb_ff < c - dv else climb_ff
            self._climb_cmd_mps = climb_ff
            # Keep the target within reach so releasing the stick stops promptly.
            alt_m = est.alt_m
            at = self.alt_target_m + climb_ff * dt
            at = alt_m + 1.5 if at > alt_m + 1.5 else alt_m - 1.5 if at < alt_m - 1.5 else at
            self.alt_target_m = at
            throttle_us = alt.update(
                at,
                climb_ff,
                alt_m,
                est.climb_mps,
                tilt_cos,
                dt,
                mixer.limit_thr_low,
                mixer.limit_thr_high,
                (climb_ff - c) / dt,
            )
            self.climb_target_mps = alt.climb_target_mps

        out.motor_pwm_us = mixer.mix(throttle_us, att.out_roll_us, att.out_pitch_us, att.out_yaw_us)

        # Land detector: throttle at its floor, not moving vertically, ≈ 1 g.
        if not wants_up and (
            mixer.limit_thr_low or mixer.throttle_out_us < lo + 0.5 * (alt.hover_us - lo)
        ):
            a2 = s.accel_x_mps2**2 + s.accel_y_mps2**2 + s.accel_z_mps2**2
            if land.update(True, est.climb_mps, a2, t_us):
                self._event(SEVERITY_INFO, "Landed")
        elif land.timing:
            land.update(False, 0.0, 0.0, t_us)
        return out

    # ------------------------------------------------------------------ position
    def feed_gps(self, fix: GpsFix) -> bool:
        """One GPS fix (as it arrived, ``fix.time_us`` on the vehicle clock); False if refused.
        The first usable fix sets the EKF origin; once the estimate has settled, home is set
        there (while disarmed; arming sets it again)."""
        ok = self.pos.fuse(fix)
        if ok and not self.armed and not self.nav.home_set and self.pos.settled:
            self.nav.set_home_here()
            self._event(SEVERITY_INFO, "Home set (GPS)")
        return ok

    def reset_world(self, reason: str) -> None:
        """The world under the vehicle is a new one (a restarted sim): what the vehicle knew of
        the old one must not fly the new. Disarmed (forced: the vehicle it flew is gone), and
        forgotten: the attitude and altitude estimate (recalibrated from the next samples), the
        position estimate and its origin, home, the controllers' integrators and targets, the
        land detector (landed), the failsafes' state and the step clock. Kept: the parameters,
        the mode, and the learned hover throttle (the airframe's, as ArduCopter keeps
        MOT_THST_HOVER)."""
        self.disarm(force=True, reason=reason)
        self.est.reset()
        self.pos.reset()
        nav = self.nav
        nav.home_set = False
        nav.home_n_m = nav.home_e_m = nav.home_alt_m = 0.0
        nav.landed = True
        self._reset_controllers()
        self.land.reset(True)
        self.combo = StickCombo()
        self.combo.hold_s = self.params["ARMING_STICK_S"]
        self.failsafe.reset()
        self.failsafe._seen_healthy = False  # booting again: no sensor failsafe while calibrating
        self._fs_reported = 0
        self._last_t_us = -1
        self._landed_idle_since_us = -1
        self.yaw_target_deg = self.roll_target_deg = self.pitch_target_deg = 0.0
        self.alt_target_m = self.climb_target_mps = 0.0

    def _position_failsafe(self, fs: int) -> int:
        """RC loss in a mode that flies itself, instead of the level descent: what
        :func:`~autopilot.failsafe_actions.rc_plan` says (RTL, LAND, or the mode carries on).
        Returns the descent bits still to fly (0: the mode handles it). (The battery's, the
        GCS's and the position's failsafes act once, as they start:
        :mod:`autopilot.failsafe_actions`.)"""
        plan = rc_plan(self)
        if plan == "RTL" and self.mode != nm.RTL:
            self._fall_back(nm.RTL, "RC lost")
        elif plan == "LAND" and self.mode != nm.LAND:
            self._fall_back(nm.LAND, "RC lost")
        return 0

    def _ground_idle(self, out: Outputs, t_us: int, disarm_now: str) -> Outputs:
        """Armed, landed, throttle low: motors at MOT_SPIN_ARM, controllers held in reset;
        disarmed at once (``disarm_now`` is the reason) after a failsafe descent or LAND."""
        self.motor_state = MOTORS_GROUND_IDLE
        self._reset_controllers()
        est = self.est
        self.yaw_target_deg = est.yaw_rad * RAD2DEG
        self.alt_target_m = est.alt_m
        out.motor_pwm_us = self.mixer.all_at(self.mixer.pwm_spin_arm_us)
        self._auto_disarm(t_us, disarm_now)
        return out

    # ------------------------------------------------------------------ step parts
    def _read_pilot(self, pilot: PilotInput, t_us: int) -> None:
        r, p, y, thr = pilot.roll, pilot.pitch, pilot.yaw, pilot.throttle
        if not (-1.0 <= r <= 1.0 and -1.0 <= p <= 1.0 and -1.0 <= y <= 1.0 and 0.0 <= thr <= 1.0):
            # NaN, inf or out of range: keep the last good sticks, count the garbage.
            self.rejected_pilot_inputs += 1
        else:
            self.stick_roll = r
            self.stick_pitch = p
            self.stick_yaw = y
            self.stick_throttle = thr
        self._pilot_ok = pilot.present and t_us - pilot.time_us <= self.failsafe.rc_timeout_us
        if pilot.mode_pwm_us:
            slot = m.mode_slot_from_pwm(pilot.mode_pwm_us)
            if slot and slot != self._mode_slot:
                self._mode_slot = slot
                self.set_mode(self._fltmodes[slot - 1])

    def _auto_disarm(self, t_us: int, immediate: str) -> None:
        if immediate:
            self.disarm(reason=immediate)
            return
        if self._disarm_delay_us <= 0:
            return
        if self._landed_idle_since_us < 0:
            self._landed_idle_since_us = t_us
        elif t_us - self._landed_idle_since_us >= self._disarm_delay_us:
            self.disarm(reason="auto-disarm, landed")

    def _sensor_failsafe(self, out: Outputs) -> Outputs:
        """No usable sensor data: never control on garbage. On the ground stop; in the air hold
        equal motors just under hover (a slow, level-as-built sink) until data returns."""
        if self.land.landed:
            self.disarm(force=True, reason="sensor failure")
            out.motor_pwm_us = self.mixer.all_at(self.mixer.pwm_min_us)
            out.armed = False
            return out
        lo = self.mixer.pwm_min_us
        pwm = lo + 0.95 * (self.alt.hover_us - lo)
        out.motor_pwm_us = self.mixer.all_at(pwm)
        self._reset_controllers()
        return out

    def _drain_nav_messages(self) -> None:
        for severity, text in self.nav.messages:
            self._event(severity, text)
        self.nav.messages.clear()

    def _report_failsafe(self, fs: int) -> None:
        """Announce what started or cleared; act on what started while armed (the action is
        in its text, which goes out before what the action itself says, e.g. a disarm)."""
        old = self._fs_reported
        self._fs_reported = fs
        armed = self.armed
        started = fs & ~old & ACTED_BITS
        first = len(self.events)
        actions = respond_all(self, started) if started and armed else None
        if armed and fs & ~old & _FS_RC:
            if actions is None:
                actions = {}
            actions[_FS_RC] = rc_plan(self)
        for severity, text in failsafe_messages(old, fs, armed, actions):
            self.events.insert(first, Event(self.t_us, severity, text))
            first += 1
