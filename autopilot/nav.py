"""What the position modes share: :class:`Nav` (the estimates, the position controller, home,
the clock and the navigation parameters), :class:`PositionMode` (a mode whose sticks move a
held point) and the mode numbers. The modes are in :mod:`autopilot.nav_modes` (LOITER, POSHOLD,
BRAKE, GUIDED) and :mod:`autopilot.landing_modes` (LAND, RTL); docs/architecture.md §3.
"""

from __future__ import annotations

from collections.abc import Mapping
from math import cos, fmod, sin, sqrt

from autopilot.estimator import Estimator
from autopilot.geofence import Geofence
from autopilot.modes import Mode, ModeTargets, climb_rate_from_stick
from autopilot.params import ParamDecl
from autopilot.position_control import PositionController, Track
from autopilot.position_estimator import PositionEstimator
from protocol.modes import FlightMode

AUTO = int(FlightMode.AUTO)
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


def wrap180(a_deg: float) -> float:
    """An angle in degrees brought into [−180, 180)."""
    a = fmod(a_deg + 180.0, 360.0)
    if a < 0.0:
        a += 360.0
    return a - 180.0


class Nav:
    """What the position modes share: estimates, controller, home, clock and parameters."""

    def __init__(self, est: Estimator, pos: PositionEstimator, psc: PositionController) -> None:
        self.est = est
        self.pos = pos
        self.psc = psc
        self.fence = Geofence(pos)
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
        self.messages: list[tuple[int, str]] = []  # (severity, text) for the operator

    def say(self, severity: int, text: str) -> None:
        """Queue a message for the operator (the vehicle turns it into an event)."""
        self.messages.append((severity, text))

    def configure(self, v: Mapping[str, float]) -> None:
        self.fence.configure(v)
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


def hold_targets(t: ModeTargets, n: float, e: float, speed: float) -> None:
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
        self.hard_stop = False  # brake at BRAKE_ACCEL (a fence breach), not LOIT_BRK_ACCEL

    def requires(self) -> str:
        pos = self.nav.pos
        if not pos.pos_ok:
            return NO_POSITION
        return "" if pos.settled or self.nav.armed else GPS_SETTLING

    def enter(self) -> None:
        p = self.nav.pos
        self.tn, self.te = p.pn_m, p.pe_m
        self.vdn, self.vde = p.vn_mps, p.ve_mps
        self.hard_stop = False

    def brake_accel(self) -> float:
        nav = self.nav
        return nav.brake_acc if self.hard_stop else nav.loit_brk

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

    def follow_track(self, t: ModeTargets, speed: float) -> bool:
        """Fly the leg in ``nav.track`` for one step at ``speed``: its moving target point, with
        its velocity and acceleration as feed-forward. True once the point is at the end."""
        nav = self.nav
        tr = nav.track
        tr.advance(nav.dt_s, speed, nav.wp_accel)
        hold_targets(t, tr.n, tr.e, nav.wp_speed)
        t.vel_n_mps, t.vel_e_mps = tr.vn, tr.ve
        t.acc_n_mps2, t.acc_e_mps2 = tr.an, tr.ae
        self.tn, self.te = tr.n, tr.e
        return tr.done()

    def fly_target(self, t: ModeTargets, yaw: float) -> None:
        hold_targets(t, self.tn, self.te, self.nav.wp_speed)
        t.vel_n_mps = self.vdn
        t.vel_e_mps = self.vde
        t.yaw_rate_dps = yaw * self.yaw_dps
        t.disarm_on_land = False
