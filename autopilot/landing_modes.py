"""The modes that bring the vehicle down, with ArduCopter's numbers and behaviour.

* LAND (9): descend (``WPNAV_SPEED_DN`` above ``LAND_ALT_LOW``, then ``LAND_SPEED``) holding
  position (sticks reposition it; without a position estimate they lean it), disarm on
  touchdown. Needs no GPS, so it is where the others fall back to. Not armable.
* RTL (6): stop, climb to ``RTL_ALT`` (if lower; never above the fence's ceiling less
  ``FENCE_MARGIN``), fly home — or to the nearest rally point when one is nearer — at
  ``RTL_SPEED`` (0: ``WPNAV_SPEED``), wait ``RTL_LOIT_TIME``, land there. Not armable.
"""

from __future__ import annotations

from math import sqrt

from autopilot.geofence import ALT
from autopilot.modes import Mode, ModeTargets
from autopilot.nav import (
    LAND,
    NO_POSITION,
    RTL,
    RTL_CLIMB_DONE_M,
    STICK_DEAD,
    Nav,
    PositionMode,
    hold_targets,
)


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
            # The target stays where it was: a gust that only looked like touchdown hands back
            # to position control on the same point (not wherever the gust had pushed it).
            Mode.targets(self, t, 0.0, 0.0, yaw, 0.0)
            t.manual_throttle = False
            t.angle_boost = False
            self.vdn = self.vde = 0.0
        elif nav.pos.pos_ok:
            wn, we = self.stick_velocity(roll, pitch, 0.5 * nav.loit_speed)
            sticks = roll * roll + pitch * pitch > STICK_DEAD * STICK_DEAD
            self.move_target(wn, we, nav.loit_acc if sticks else self.brake_accel())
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

    @property
    def landing(self) -> bool:
        return True


STOPPED_MPS = 0.1  # RTL returns once its braking target has stopped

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

    @property
    def landing(self) -> bool:
        return self.phase == R_LAND

    def enter(self) -> None:
        PositionMode.enter(self)
        nav = self.nav
        alt = max(nav.est.alt_m, nav.home_alt_m + nav.rtl_alt_m)
        f = nav.fence
        if f.enabled and f.types & ALT:  # never up into the ceiling
            alt = min(alt, nav.home_alt_m + f.alt_max_m - f.margin_m)
        self.alt_target_m = alt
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
        if ph == R_CLIMB:  # stop (the target brakes), climb, then return
            self.move_target(0.0, 0.0, self.brake_accel())
            self.fly_target(t, 0.0)
            t.climb_mps = nav.climb_to(self.alt_target_m)
            t.wants_up = not nav.landed and t.climb_mps > 0.0
            stopped = self.vdn * self.vdn + self.vde * self.vde < STOPPED_MPS * STOPPED_MPS
            if stopped and nav.est.alt_m > self.alt_target_m - RTL_CLIMB_DONE_M:
                p = nav.pos
                hn, he = nav.fence.nearest_rally(p.pn_m, p.pe_m, nav.home_n_m, nav.home_e_m)
                dn, de = hn - p.pn_m, he - p.pe_m
                d = sqrt(dn * dn + de * de)
                v0 = (p.vn_mps * dn + p.ve_mps * de) / d if d > 1e-6 else 0.0
                nav.track.start(p.pn_m, p.pe_m, hn, he, v0)
                self.phase = R_RETURN
            return
        if ph == R_RETURN:
            done = self.follow_track(t, nav.rtl_speed if nav.rtl_speed > 0.0 else nav.wp_speed)
            self.vdn = self.vde = 0.0
            if done:
                self.phase = R_LOITER
                self._loiter_since_us = nav.t_us
            return
        hold_targets(t, self.tn, self.te, nav.wp_speed)  # R_LOITER: above home
        if nav.t_us - self._loiter_since_us >= nav.rtl_loit_us:
            self.phase = R_LAND
