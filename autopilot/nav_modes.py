"""The modes that fly on the position estimate, with ArduCopter's numbers and behaviour.

* LOITER (5): sticks are a velocity (``LOIT_SPEED`` at full stick, ``LOIT_ACC_MAX``), released
  they brake (``LOIT_BRK_ACCEL``) and the vehicle holds where it stopped; throttle as ALT_HOLD.
* POSHOLD (16): sticks are lean angles as in STABILIZE; released, it brakes and holds (LOITER).
* BRAKE (17): stop as hard as ``BRAKE_ACCEL`` allows and hold; sticks ignored. Not armable.
* GUIDED (4): a GCS or script flies it — take-off to an altitude, go to a point along a straight
  leg at ``WPNAV_SPEED`` (or the speed ``DO_CHANGE_SPEED`` set), fly a velocity (for 3 s after
  the last one, then stop), or a position with a velocity; holds when it has nothing to do.
* LAND (9) and RTL (6): :mod:`autopilot.landing_modes`.

Each fills :class:`~autopilot.modes.ModeTargets` with position/velocity targets for the position
controller (:mod:`autopilot.position_control`) and a climb rate for the height hold; the
:class:`~autopilot.nav.Nav` they share holds the estimate, the home and the parameters.
"""

from __future__ import annotations

from math import sqrt

from autopilot.auto_mode import Auto
from autopilot.landing_modes import Land, Rtl
from autopilot.modes import Mode, ModeTargets, make_modes
from autopilot.nav import (
    AUTO,
    BRAKE,
    GPS_SETTLING,
    GUIDED,
    GUIDED_VEL_TIMEOUT_US,
    LAND,
    LOITER,
    NO_POSITION,
    POSHOLD,
    RTL,
    STICK_DEAD,
    TAKEOFF_DONE_M,
    Nav,
    PositionMode,
    hold_targets,
)

__all__ = [  # the mode numbers and Nav are used from here too
    "AUTO", "BRAKE", "GPS_SETTLING", "GUIDED", "LAND", "LOITER", "NO_POSITION", "POSHOLD", "RTL", "Nav",
    "make_all_modes",
]  # fmt: skip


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
            done = self.follow_track(t, nav.leg_speed())
            t.climb_mps = nav.climb_to(self.alt_target_m)
            t.wants_up = False
            if done:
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
            hold_targets(t, self.tn, self.te, nav.wp_speed)
            t.vel_n_mps, t.vel_e_mps = self.vdn, self.vde
            self.tn += self.vdn * nav.dt_s
            self.te += self.vde * nav.dt_s
            t.climb_mps = nav.climb_to(self.alt_target_m)
            t.wants_up = False
            return
        hold_targets(t, self.tn, self.te, nav.wp_speed)
        t.climb_mps = nav.climb_to(self.alt_target_m)
        t.wants_up = st == G_TAKEOFF
        if st == G_TAKEOFF:
            if nav.landed:
                self.tn, self.te = nav.pos.pn_m, nav.pos.pe_m
            elif abs(nav.est.alt_m - self.alt_target_m) < TAKEOFF_DONE_M:
                self.state = G_HOLD


def make_all_modes(nav: Nav) -> dict[int, Mode]:
    """Every selectable mode, by ArduCopter number."""
    modes = make_modes()
    modes_made = (
        Loiter(nav),
        PosHold(nav),
        Brake(nav),
        Guided(nav),
        Land(nav),
        Rtl(nav),
        Auto(nav),
    )
    for mode in modes_made:
        modes[mode.number] = mode
    return modes
