"""The modes that fly on the position estimate, with ArduCopter's numbers and behaviour.

* LOITER (5): sticks are a velocity (``LOIT_SPEED`` at full stick, ``LOIT_ACC_MAX``), released
  they brake (``LOIT_BRK_ACCEL``) and the vehicle holds where it stopped; throttle as ALT_HOLD.
* POSHOLD (16): sticks are lean angles as in STABILIZE; released, it brakes and holds (LOITER).
* BRAKE (17): stop as hard as ``BRAKE_ACCEL`` allows and hold; sticks ignored. Not armable.
* GUIDED (4): a GCS or script flies it — take-off to an altitude, go to a point along a straight
  leg at ``WPNAV_SPEED`` (or the speed ``DO_CHANGE_SPEED`` set), fly a velocity (for 3 s after
  the last one, then stop), or a position with a velocity; holds when it has nothing to do.
* LAND (9): descend (``WPNAV_SPEED_DN`` above ``LAND_ALT_LOW``, then ``LAND_SPEED``) holding
  position (sticks reposition it; without a position estimate they lean it), disarm on
  touchdown. Needs no GPS, so it is where the others fall back to. Not armable.
* RTL (6): climb to ``RTL_ALT`` (if lower), fly home at ``RTL_SPEED`` (0: ``WPNAV_SPEED``), wait
  ``RTL_LOIT_TIME``, land there. Not armable.

Each fills :class:`~autopilot.modes.ModeTargets` with position/velocity targets for the position
controller (:mod:`autopilot.position_control`) and a climb rate for the height hold; the
:class:`Nav` they share holds the estimate, the home and the navigation parameters.
"""

from __future__ import annotations

from collections.abc import Mapping
from math import cos, sin, sqrt

from autopilot.estimator import Estimator
from autopilot.modes import Mode, ModeTargets, climb_rate_from_stick, make_modes
from autopilot.params import ParamDecl
from autopilot.position_control import PositionController, Track
from autopilot.position_estimator import PositionEstimator
from protocol.modes import FlightMode

GUIDED = int(FlightMode.GUIDED)
LOITER = int(FlightMode.LOITER)
RTL = int(FlightMode.RTL)
LAND = int(FlightMode.LAND)
POSHOLD = int(FlightMode.POSHOLD)
BRAKE = int(FlightMode.BRAKE)

STICK_DEAD = 0.05  # POSHOLD: sticks inside this are released
LEASH_M = 3.0  # a stick-moved target never runs further than this ahead of the vehicle
GUIDED_VEL_TIMEOUT_US = 3_000_000  # ArduCopter: a velocity target lasts 3 s
TAKEOFF_DONE_M = 0.1  # take-off complete within this of the target altitude
RTL_CLIMB_DONE_M = 0.3
NO_POSITION = "no position estimate (GPS)"
GPS_SETTLING = "position estimate settling (GPS)"

PARAMS = (
    ParamDecl("RTL_ALT", 1500.0, 200.0, 30000.0, "cm", "RTL: climb to at least this above home"),
    ParamDecl("RTL_SPEED", 0.0, 0.0, 2000.0, "cm/s", "RTL: return speed (0: WPNAV_SPEED)"),
    ParamDecl("RTL_LOIT_TIME", 2000.0, 0.0, 60000.0, "ms", "RTL: wait above home before landing"),
    ParamDecl("LAND_SPEED", 50.0, 30.0, 200.0, "cm/s", "LAND: final descent speed"),
    ParamDecl("LAND_ALT_LOW", 1000.0, 100.0, 10000.0, "cm", "LAND: slow descent below this"),
)


class Nav:
    """What the position modes share: estimates, controller, home, clock and parameters."""

    def __init__(self, est: Estimator, pos: PositionEstimator, psc: PositionController) -> None:
        self.est = est
        self.pos = pos
        self.psc = psc
        self.track = Track()
        self.dt_s = 0.0025
        self.t_us = 0
        self.landed = True
        self.touching_down = False  # the throttle sits at its floor: the ground may have us
        self.armed = False
        self.home_set = False
        self.home_n_m = self.home_e_m = 0.0
        self.home_alt_m = 0.0  # in the estimator's altitude frame (baro, 0 at start)
        self.speed_override_mps = 0.0  # DO_CHANGE_SPEED (0: none)
        self.wp_speed = 5.0
        self.wp_accel = 2.5
        self.speed_up = 2.5
        self.speed_dn = 1.5
        self.accel_z = 2.5
        self.wp_radius_m = 2.0
        self.loit_speed = 5.0
        self.loit_acc = 5.0
        self.loit_brk = 2.5
        self.brake_acc = 7.5
        self.rtl_alt_m = 15.0
        self.rtl_speed = 0.0
        self.rtl_loit_us = 2_000_000
        self.land_speed = 0.5
        self.land_alt_low_m = 10.0
        self.dead_band = 0.1
        self.pilot_up = 2.5
        self.pilot_dn = 1.5

    def configure(self, v: Mapping[str, float]) -> None:
        self.wp_speed = v["WPNAV_SPEED"] * 0.01
        self.wp_accel = v["WPNAV_ACCEL"] * 0.01
        self.speed_up = v["WPNAV_SPEED_UP"] * 0.01
        self.speed_dn = v["WPNAV_SPEED_DN"] * 0.01
        self.wp_radius_m = v["WPNAV_RADIUS"] * 0.01
        self.loit_speed = v["LOIT_SPEED"] * 0.01
        self.loit_acc = v["LOIT_ACC_MAX"] * 0.01
        self.loit_brk = v["LOIT_BRK_ACCEL"] * 0.01
        self.brake_acc = v["BRAKE_ACCEL"] * 0.01
        self.accel_z = v["PILOT_ACCEL_Z"]
        self.rtl_alt_m = v["RTL_ALT"] * 0.01
        self.rtl_speed = v["RTL_SPEED"] * 0.01
        self.rtl_loit_us = int(v["RTL_LOIT_TIME"] * 1000.0)
        self.land_speed = v["LAND_SPEED"] * 0.01
        self.land_alt_low_m = v["LAND_ALT_LOW"] * 0.01
        self.dead_band = v["PILOT_THR_DZ"]
        self.pilot_up = v["PILOT_SPEED_UP"]
        self.pilot_dn = v["PILOT_SPEED_DN"]

    def leg_speed(self) -> float:
        return self.speed_override_mps if self.speed_override_mps > 0.0 else self.wp_speed

    def set_home_here(self) -> None:
        self.home_set = True
        self.home_n_m = self.pos.pn_m
        self.home_e_m = self.pos.pe_m
        self.home_alt_m = self.est.alt_m

    def climb_to(self, target_alt_m: float) -> float:
        """Climb rate that flies to ``target_alt_m`` (estimator frame) without overshoot."""
        return self.psc.climb_demand(
            self.est.alt_m, target_alt_m, self.speed_up, self.speed_dn, 0.5 * self.accel_z
        )


def _hold(t: ModeTargets, n: float, e: float, speed: float) -> None:
    t.position = True
    t.use_pos = True
    t.pos_n_m = n
    t.pos_e_m = e
    t.vel_n_mps = t.vel_e_mps = 0.0
    t.acc_n_mps2 = t.acc_e_mps2 = 0.0
    t.speed_mps = speed
    t.rates = False
    t.manual_throttle = False
    t.angle_boost = False


class PositionMode(Mode):
    """A mode that needs the position estimate; the pilot's sticks move a target point."""

    needs_position = True

    def __init__(self, number: int, nav: Nav) -> None:
        super().__init__(number, False)
        self.nav = nav
        self.tn = self.te = 0.0  # the held point
        self.vdn = self.vde = 0.0  # the target point's velocity (stick or braking)

    def requires(self) -> str:
        pos = self.nav.pos
        if not pos.pos_ok:
            return NO_POSITION
        return "" if pos.settled or self.nav.armed else GPS_SETTLING

    def enter(self) -> None:
        p = self.nav.pos
        self.tn, self.te = p.pn_m, p.pe_m
        self.vdn, self.vde = p.vn_mps, p.ve_mps

    def move_target(self, want_n: float, want_e: float, accel: float) -> None:
        """Slew the target's velocity toward ``want`` at ``accel``, move the target by it (kept
        within ``LEASH_M`` of the vehicle)."""
        nav = self.nav
        dt = nav.dt_s
        dn = want_n - self.vdn
        de = want_e - self.vde
        d = sqrt(dn * dn + de * de)
        step = accel * dt
        if d > step:
            dn *= step / d
            de *= step / d
        self.vdn += dn
        self.vde += de
        p = nav.pos
        if nav.landed:  # on the ground the target sits on the vehicle
            self.tn, self.te = p.pn_m, p.pe_m
            self.vdn = self.vde = 0.0
            return
        tn = self.tn + self.vdn * dt
        te = self.te + self.vde * dt
        en = tn - p.pn_m
        ee = te - p.pe_m
        lead = sqrt(en * en + ee * ee)
        if lead > LEASH_M:
            tn = p.pn_m + en * LEASH_M / lead
            te = p.pe_m + ee * LEASH_M / lead
        self.tn, self.te = tn, te

    def stick_velocity(self, roll: float, pitch: float, speed: float) -> tuple[float, float]:
        """Sticks → NED velocity: pitch forward (stick < 0) flies the nose's way."""
        yaw = self.nav.est.yaw_rad
        fwd = -pitch * speed
        right = roll * speed
        c, s = cos(yaw), sin(yaw)
        return fwd * c - right * s, fwd * s + right * c

    def pilot_vertical(self, t: ModeTargets, thr: float) -> None:
        nav = self.nav
        t.climb_mps = climb_rate_from_stick(thr, nav.dead_band, nav.pilot_up, nav.pilot_dn)
        t.wants_up = t.climb_mps > 0.0

    def fly_target(self, t: ModeTargets, yaw: float) -> None:
        _hold(t, self.tn, self.te, self.nav.wp_speed)
        t.vel_n_mps = self.vdn
        t.vel_e_mps = self.vde
        t.yaw_rate_dps = yaw * self.yaw_dps
        t.disarm_on_land = False


class Loiter(PositionMode):
    def __init__(self, nav: Nav) -> None:
        super().__init__(LOITER, nav)

    def targets(self, t: ModeTargets, roll: float, pitch: float, yaw: float, thr: float) -> None:
        nav = self.nav
        wn, we = self.stick_velocity(roll, pitch, nav.loit_speed)
        sticks = roll * roll + pitch * pitch > STICK_DEAD * STICK_DEAD
        self.move_target(wn, we, nav.loit_acc if sticks else nav.loit_brk)
        self.fly_target(t, yaw)
        self.pilot_vertical(t, thr)


class PosHold(PositionMode):
    def __init__(self, nav: Nav) -> None:
        super().__init__(POSHOLD, nav)

    def targets(self, t: ModeTargets, roll: float, pitch: float, yaw: float, thr: float) -> None:
        nav = self.nav
        if abs(roll) > STICK_DEAD or abs(pitch) > STICK_DEAD:
            Mode.targets(self, t, roll, pitch, yaw, thr)  # the pilot leans it
            t.manual_throttle = False
            t.angle_boost = False
            PositionMode.enter(self)  # released, it brakes from the velocity it has then
        else:
            self.move_target(0.0, 0.0, nav.loit_brk)
            self.fly_target(t, yaw)
        self.pilot_vertical(t, thr)


class Brake(PositionMode):
    armable = False

    def __init__(self, nav: Nav) -> None:
        super().__init__(BRAKE, nav)

    def targets(self, t: ModeTargets, roll: float, pitch: float, yaw: float, thr: float) -> None:
        self.move_target(0.0, 0.0, self.nav.brake_acc)
        self.fly_target(t, 0.0)
        t.climb_mps = 0.0
        t.wants_up = False


# GUIDED sub-states
G_HOLD = 0
G_TAKEOFF = 1
G_GOTO = 2
G_VELOCITY = 3
G_POSVEL = 4


class Guided(PositionMode):
    """Flown by commands (:meth:`takeoff`, :meth:`goto`, :meth:`velocity`, :meth:`pos_vel`)."""

    def __init__(self, nav: Nav) -> None:
        super().__init__(GUIDED, nav)
        self.state = G_HOLD
        self.alt_target_m = 0.0
        self.cmd_vn = self.cmd_ve = self.cmd_vd = 0.0
        self._vel_at_us = 0

    def enter(self) -> None:
        PositionMode.enter(self)
        self.state = G_HOLD
        self.alt_target_m = self.nav.est.alt_m
        self.nav.speed_override_mps = 0.0

    # ---- commands (the service checks arming/landed first; these only set targets) ----
    def takeoff(self, alt_m: float) -> None:
        nav = self.nav
        p = nav.pos
        self.tn, self.te = p.pn_m, p.pe_m
        self.vdn = self.vde = 0.0
        self.alt_target_m = alt_m
        self.state = G_TAKEOFF

    def goto(self, n_m: float, e_m: float, alt_m: float) -> None:
        nav = self.nav
        p = nav.pos
        # the leg starts at the vehicle, at its speed along the leg
        dn, de = n_m - p.pn_m, e_m - p.pe_m
        d = sqrt(dn * dn + de * de)
        v0 = (p.vn_mps * dn + p.ve_mps * de) / d if d > 1e-6 else 0.0
        nav.track.start(p.pn_m, p.pe_m, n_m, e_m, v0)
        self.alt_target_m = alt_m
        self.state = G_GOTO

    def velocity(self, vn: float, ve: float, vd: float) -> None:
        self.cmd_vn, self.cmd_ve, self.cmd_vd = vn, ve, vd
        self._vel_at_us = self.nav.t_us
        if self.state != G_VELOCITY:
            p = self.nav.pos
            self.tn, self.te = p.pn_m, p.pe_m
            self.vdn, self.vde = p.vn_mps, p.ve_mps
        self.state = G_VELOCITY

    def pos_vel(self, n_m: float, e_m: float, alt_m: float, vn: float, ve: float) -> None:
        self.tn, self.te = n_m, e_m
        self.vdn, self.vde = vn, ve
        self.alt_target_m = alt_m
        self.state = G_POSVEL

    @property
    def taking_off(self) -> bool:
        return self.state == G_TAKEOFF

    def targets(self, t: ModeTargets, roll: float, pitch: float, yaw: float, thr: float) -> None:
        nav = self.nav
        st = self.state
        t.yaw_rate_dps = 0.0
        t.disarm_on_land = False
        if st == G_GOTO:
            tr = nav.track
            tr.advance(nav.dt_s, nav.leg_speed(), nav.wp_accel)
            _hold(t, tr.n, tr.e, nav.wp_speed)
            t.vel_n_mps, t.vel_e_mps = tr.vn, tr.ve
            t.acc_n_mps2, t.acc_e_mps2 = tr.an, tr.ae
            self.tn, self.te = tr.n, tr.e
            t.climb_mps = nav.climb_to(self.alt_target_m)
            t.wants_up = False
            if tr.done():
                self.state = G_HOLD
            return
        if st == G_VELOCITY:
            if nav.t_us - self._vel_at_us > GUIDED_VEL_TIMEOUT_US:
                self.cmd_vn = self.cmd_ve = self.cmd_vd = 0.0
            self.move_target(self.cmd_vn, self.cmd_ve, nav.wp_accel)
            self.fly_target(t, 0.0)
            t.climb_mps = -self.cmd_vd
            t.wants_up = False
            self.alt_target_m = nav.est.alt_m
            return
        if st == G_POSVEL:
            _hold(t, self.tn, self.te, nav.wp_speed)
            t.vel_n_mps, t.vel_e_mps = self.vdn, self.vde
            self.tn += self.vdn * nav.dt_s
            self.te += self.vde * nav.dt_s
            t.climb_mps = nav.climb_to(self.alt_target_m)
            t.wants_up = False
            return
        _hold(t, self.tn, self.te, nav.wp_speed)
        t.climb_mps = nav.climb_to(self.alt_target_m)
        t.wants_up = st == G_TAKEOFF
        if st == G_TAKEOFF:
            if nav.landed:
                self.tn, self.te = nav.pos.pn_m, nav.pos.pe_m
            elif abs(nav.est.alt_m - self.alt_target_m) < TAKEOFF_DONE_M:
                self.state = G_HOLD


class Land(PositionMode):
    """Descend and disarm; holds position when it has one, else the sticks lean it."""

    needs_position = False
    armable = False

    def __init__(self, nav: Nav, number: int = LAND) -> None:
        super().__init__(number, nav)

    def requires(self) -> str:
        return ""

    def land_here(self, t: ModeTargets, roll: float, pitch: float, yaw: float) -> None:
        nav = self.nav
        if nav.touching_down:
            # Throttle at its floor: the ground may be holding it. Level, no position control
            # (leaning against the ground rocks it and the land detector never sees it still).
            Mode.targets(self, t, 0.0, 0.0, yaw, 0.0)
            t.manual_throttle = False
            t.angle_boost = False
            p = nav.pos
            self.tn, self.te = p.pn_m, p.pe_m
            self.vdn = self.vde = 0.0
        elif nav.pos.pos_ok:
            wn, we = self.stick_velocity(roll, pitch, 0.5 * nav.loit_speed)
            sticks = roll * roll + pitch * pitch > STICK_DEAD * STICK_DEAD
            self.move_target(wn, we, nav.loit_acc if sticks else nav.loit_brk)
            self.fly_target(t, yaw)
        else:
            Mode.targets(self, t, roll, pitch, yaw, 0.0)
            t.manual_throttle = False
            t.angle_boost = False
        above_home = nav.est.alt_m - nav.home_alt_m
        t.climb_mps = -(nav.speed_dn if above_home > nav.land_alt_low_m else nav.land_speed)
        t.wants_up = False
        t.disarm_on_land = True

    def targets(self, t: ModeTargets, roll: float, pitch: float, yaw: float, thr: float) -> None:
        self.land_here(t, roll, pitch, yaw)


# RTL phases
R_CLIMB = 0
R_RETURN = 1
R_LOITER = 2
R_LAND = 3


class Rtl(Land):
    """Climb, return home, wait, land there."""

    needs_position = True

    def __init__(self, nav: Nav) -> None:
        super().__init__(nav, RTL)
        self.phase = R_CLIMB
        self.alt_target_m = 0.0
        self._loiter_since_us = 0

    def requires(self) -> str:
        if not self.nav.pos.pos_ok:
            return NO_POSITION
        return "" if self.nav.home_set else "no home position"

    def enter(self) -> None:
        PositionMode.enter(self)
        nav = self.nav
        self.alt_target_m = max(nav.est.alt_m, nav.home_alt_m + nav.rtl_alt_m)
        self.phase = R_LAND if nav.landed else R_CLIMB

    def targets(self, t: ModeTargets, roll: float, pitch: float, yaw: float, thr: float) -> None:
        nav = self.nav
        ph = self.phase
        if ph == R_LAND:
            self.land_here(t, 0.0, 0.0, 0.0)
            return
        t.disarm_on_land = True
        t.wants_up = False
        t.yaw_rate_dps = 0.0
        t.climb_mps = nav.climb_to(self.alt_target_m)
        if ph == R_CLIMB:
            self.move_target(0.0, 0.0, nav.loit_brk)
            self.fly_target(t, 0.0)
            t.climb_mps = nav.climb_to(self.alt_target_m)
            t.wants_up = not nav.landed and t.climb_mps > 0.0
            if nav.est.alt_m > self.alt_target_m - RTL_CLIMB_DONE_M:
                p = nav.pos
                dn, de = nav.home_n_m - p.pn_m, nav.home_e_m - p.pe_m
                d = sqrt(dn * dn + de * de)
                v0 = (p.vn_mps * dn + p.ve_mps * de) / d if d > 1e-6 else 0.0
                nav.track.start(p.pn_m, p.pe_m, nav.home_n_m, nav.home_e_m, v0)
                self.phase = R_RETURN
            return
        if ph == R_RETURN:
            tr = nav.track
            speed = nav.rtl_speed if nav.rtl_speed > 0.0 else nav.wp_speed
            tr.advance(nav.dt_s, speed, nav.wp_accel)
            _hold(t, tr.n, tr.e, nav.wp_speed)
            t.vel_n_mps, t.vel_e_mps = tr.vn, tr.ve
            t.acc_n_mps2, t.acc_e_mps2 = tr.an, tr.ae
            self.tn, self.te = tr.n, tr.e
            self.vdn = self.vde = 0.0
            if tr.done():
                self.phase = R_LOITER
                self._loiter_since_us = nav.t_us
            return
        _hold(t, self.tn, self.te, nav.wp_speed)  # R_LOITER: above home
        if nav.t_us - self._loiter_since_us >= nav.rtl_loit_us:
            self.phase = R_LAND


def make_all_modes(nav: Nav) -> dict[int, Mode]:
    """Every selectable mode, by ArduCopter number."""
    modes = make_modes()
    for mode in (Loiter(nav), PosHold(nav), Brake(nav), Guided(nav), Land(nav), Rtl(nav)):
        modes[mode.number] = mode
    return modes
