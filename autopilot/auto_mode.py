"""AUTO (3): fly the uploaded mission, as ArduCopter does (docs/architecture.md §3, Missions).

The mission is a list of :class:`protocol.mission_item.MissionItem` (item 0 is home and is never
flown). *Nav* commands move the vehicle, one at a time; the *do* and *condition* commands after
a nav command run while it flies, in order, each condition holding back the ones after it; what
of them is left when the nav command completes is dropped (ArduPilot's rule). The do commands
before the first nav command run as the mission starts. ``DO_JUMP`` is followed when the next
nav command is looked for.

* ``NAV_TAKEOFF`` z: climb straight up to z (done within ``TAKEOFF_DONE_M``).
* ``NAV_WAYPOINT`` p1 hold s, p2 acceptance radius m (0: ``WPNAV_RADIUS``), p4 heading deg (NaN:
  ``WP_YAW_BEHAVIOR``): a straight leg whose target point stops on the waypoint; reached when
  the vehicle is within the radius (3-D) of it, then on to the next at once (or after p1).
* ``NAV_LOITER_TIME`` p1 s, ``NAV_LOITER_UNLIM``: fly there and hold (for p1 s / for ever).
* ``NAV_LAND``: fly there (lat/lon 0: here) at the altitude it has, land, disarm.
* ``NAV_RETURN_TO_LAUNCH``: RTL (climb to ``RTL_ALT``, return, land) — the RTL mode's phases.
* ``NAV_DELAY`` p1 s: hold where it is.
* ``DO_CHANGE_SPEED`` p2 m/s (−2: back to ``WPNAV_SPEED``), ``DO_JUMP`` p1 seq, p2 repeats (−1:
  for ever), ``CONDITION_DELAY`` p1 s, ``CONDITION_YAW`` p1 deg, p2 deg/s, p3 direction, p4
  relative.

Locations: lat = lon = 0 means "where the last target was", altitude 0 "at the last target's
altitude" (ArduPilot). Relative-altitude frames are above home, global ones AMSL.
Entering AUTO resumes the mission at its current item (``MIS_RESTART`` 0) or restarts it (1); a
finished mission restarts. On the ground it must start with a take-off. Finished in the air,
the vehicle holds where it is.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from autopilot.landing_modes import R_LAND, Land, Rtl
from autopilot.mission_walk import (
    COMMAND_NAMES,
    LAND_CMD,
    LOITER_TIME,
    LOITER_UNLIM,
    NAV_COMMANDS,
    NAV_DELAY,
    RELATIVE_FRAMES,
    RETURN_TO_LAUNCH,
    TAKEOFF,
    WAYPOINT,
    MissionWalker,
)
from autopilot.modes import ModeTargets
from autopilot.nav import AUTO, NO_POSITION, TAKEOFF_DONE_M, Nav, hold_targets, wrap180
from autopilot.params import ParamDecl
from autopilot.types import SEVERITY_INFO
from protocol.mission_item import MissionItem

PARAMS = (
    ParamDecl("WP_YAW_BEHAVIOR", 2.0, 0.0, 2.0, "", "AUTO heading: 0 keep, 1 or 2 face the next "
              "waypoint (RTL keeps its heading; a waypoint's p4 overrides)"),
    ParamDecl("MIS_RESTART", 0.0, 0.0, 1.0, "", "entering AUTO: 0 resume at the current item, "
              "1 restart from item 1"),
)  # fmt: skip

# MISSION_CURRENT.mission_state
MS_NO_MISSION = 1
MS_NOT_STARTED = 2
MS_ACTIVE = 3
MS_PAUSED = 4
MS_COMPLETE = 5

# phases of the nav command flown
P_APPROACH = 0
P_HOLD = 1
P_TAKEOFF = 2
P_LAND = 3
P_RTL = 4
P_DONE = 5

YAW_SLEW_DPS = 60.0  # default heading change rate
FACE_LEG_MIN_M = 2.0  # shorter legs keep the heading


class Auto(Land):
    """The mission executor (a mode); the service loads the list and reads the progress."""

    needs_position = True
    armable = False

    def __init__(self, nav: Nav) -> None:
        super().__init__(nav, AUTO)
        self.rtl = Rtl(nav)
        self.items: list[MissionItem] = []
        self.current = 0  # seq of the nav command flown or next (MISSION_CURRENT.seq)
        self.state = MS_NO_MISSION
        self.reached: list[int] = []  # seqs reached since the service last drained it
        self.active = False
        self.yaw_behavior = 2
        self.restart = False
        self._nav_i = -1
        self.walk = MissionWalker(nav)
        self._phase = P_DONE
        self._hold_us = 0
        self._hold_until_us = -1
        self._radius_m = 2.0
        self._tgt_n = self._tgt_e = self._tgt_alt = 0.0  # the last target (defaults for 0s)
        self.alt_target_m = 0.0
        self._yaw_fixed = False
        self._heading_deg = 0.0
        self._yaw_slew_dps = YAW_SLEW_DPS

    def configure(self, v: Mapping[str, float]) -> None:
        Land.configure(self, v)
        self.rtl.configure(v)
        self.yaw_behavior = int(v["WP_YAW_BEHAVIOR"])
        self.restart = v["MIS_RESTART"] >= 0.5

    # ------------------------------------------------------------------ the list
    def load(self, items: list[MissionItem]) -> None:
        """A new mission (an upload or a clear). Flying it, the vehicle carries on at the same
        item number (if there is one), else holds; otherwise it starts at item 1."""
        self.items = list(items)
        n = len(self.items)
        self.walk.load(self.items)
        has_nav = self.has_nav()
        if self.active and self.state == MS_ACTIVE:
            if has_nav and 0 < self.current < n:
                self._start(self.current)
            else:
                self._complete("mission replaced")
            return
        self.current = 1 if n > 1 else 0
        self.state = MS_NOT_STARTED if has_nav else MS_NO_MISSION

    def has_nav(self) -> bool:
        return any(it.command in NAV_COMMANDS for it in self.items[1:])

    def set_current(self, seq: int) -> bool:
        """MISSION_SET_CURRENT: fly item ``seq`` now (in AUTO) or when AUTO starts."""
        if not 0 < seq < len(self.items):
            return False
        self.current = seq
        if self.active and self.nav.armed:
            self._start(seq)
        elif self.state == MS_COMPLETE:
            self.state = MS_PAUSED  # resume there, not from the top
        return True

    def start_index(self) -> int:
        resume = self.state in (MS_NOT_STARTED, MS_PAUSED) and not self.restart
        return self.current if resume and 0 < self.current < len(self.items) else 1

    # ------------------------------------------------------------------ the mode
    def requires(self) -> str:
        nav = self.nav
        if not nav.pos.pos_ok:
            return NO_POSITION
        if not nav.home_set:
            return "no home position"
        if not self.has_nav():
            return "no mission"
        if nav.armed and nav.landed:
            i = self.walk.next_nav(self.start_index(), False)
            if i < 0 or self.items[i].command != TAKEOFF:
                return "mission does not start with a take-off (on the ground)"
        return ""

    def enter(self) -> None:
        Land.enter(self)
        self.active = True
        self._start(self.start_index())

    def exit(self) -> None:
        self.active = False
        if self.state == MS_ACTIVE:
            self.state = MS_PAUSED

    @property
    def taking_off(self) -> bool:
        return self._phase == P_TAKEOFF

    @property
    def landing(self) -> bool:
        return self._phase == P_LAND or (self._phase == P_RTL and self.rtl.phase == R_LAND)

    # ------------------------------------------------------------------ walking the list
    def _start(self, i: int) -> None:
        nav = self.nav
        p = nav.pos
        if self.state == MS_COMPLETE or i <= 1:
            self.walk.reset_jumps()
        self.tn, self.te = p.pn_m, p.pe_m
        self.vdn = self.vde = 0.0
        self._tgt_n, self._tgt_e = p.pn_m, p.pe_m
        self._tgt_alt = nav.est.alt_m
        self.alt_target_m = nav.est.alt_m
        self._begin_nav(self.walk.next_nav(i, True))
        self.walk.start_block(i)  # the do commands before the first nav command run now

    def _next(self) -> None:
        """The nav command flown is done: on to the next one (its do commands follow it)."""
        i = self.walk.next_nav(self._nav_i + 1, True)
        self._begin_nav(i)
        self.walk.start_block(i + 1 if i >= 0 else -1)

    def _locate(self, it: MissionItem) -> tuple[float, float, float]:
        """The item's point: local north/east (m) and altitude (estimator frame, m)."""
        nav = self.nav
        n, e = self._tgt_n, self._tgt_e
        if it.x != 0 or it.y != 0:
            n, e = nav.pos.local_ne(it.x * 1e-7, it.y * 1e-7)
        alt = self._tgt_alt
        if it.z != 0.0:
            if it.frame in RELATIVE_FRAMES:
                alt = nav.home_alt_m + it.z
            else:
                alt = it.z - nav.pos.origin_alt_m
        return n, e, alt

    def _begin_nav(self, i: int) -> None:
        if i < 0:
            self._complete("")
            return
        nav = self.nav
        it = self.items[i]
        self._nav_i = i
        self.current = i
        self.state = MS_ACTIVE
        self._yaw_fixed = False
        self._yaw_slew_dps = YAW_SLEW_DPS
        cmd = it.command
        nav.say(SEVERITY_INFO, f"Mission: {i} {COMMAND_NAMES.get(cmd, str(cmd))}")
        if cmd == RETURN_TO_LAUNCH:
            self.rtl.enter()
            self._phase = P_RTL
            return
        if cmd == NAV_DELAY:
            self._hold(max(it.param1, 0.0))
            return
        if cmd == TAKEOFF:
            p = nav.pos
            self.tn, self.te = p.pn_m, p.pe_m
            self._tgt_n, self._tgt_e = p.pn_m, p.pe_m
            _, _, alt = self._locate(it)
            self._tgt_alt = self.alt_target_m = alt
            self._phase = P_TAKEOFF
            return
        n, e, alt = self._locate(it)
        if cmd == LAND_CMD:
            alt = self.alt_target_m  # fly there at the altitude it has
            if it.x == 0 and it.y == 0:
                self._phase = P_LAND
                return
        self._hold_us = 0
        self._radius_m = nav.wp_radius_m
        if cmd == WAYPOINT:
            self._hold_us = int(max(it.param1, 0.0) * 1e6)
            if it.param2 > 0.0:
                self._radius_m = it.param2
        elif cmd == LOITER_TIME:
            self._hold_us = int(max(it.param1, 0.0) * 1e6)
        self._fly_to(n, e, alt, it.param4 if cmd == WAYPOINT else math.nan)

    def _fly_to(self, n: float, e: float, alt: float, heading_deg: float) -> None:
        nav = self.nav
        p = nav.pos
        dn, de = n - self.tn, e - self.te
        d = math.sqrt(dn * dn + de * de)
        v0 = (p.vn_mps * dn + p.ve_mps * de) / d if d > 1e-6 else 0.0
        nav.track.start(self.tn, self.te, n, e, v0)
        self._tgt_n, self._tgt_e, self._tgt_alt = n, e, alt
        self.alt_target_m = alt
        if heading_deg == heading_deg:
            self._face(heading_deg)
        elif self.yaw_behavior != 0 and d >= FACE_LEG_MIN_M:
            self._face(math.degrees(math.atan2(de, dn)))
        self._phase = P_APPROACH

    def _face(self, heading_deg: float) -> None:
        self._yaw_fixed = True
        self._heading_deg = wrap180(heading_deg)

    def _hold(self, seconds: float) -> None:
        self._phase = P_HOLD
        self._hold_until_us = self.nav.t_us + int(seconds * 1e6) if seconds >= 0.0 else -1

    def _complete(self, why: str) -> None:
        self.state = MS_COMPLETE
        self._phase = P_DONE
        self._nav_i = -1
        self.walk.start_block(-1)
        self.nav.say(SEVERITY_INFO, f"Mission complete{': ' + why if why else ''}")

    # ------------------------------------------------------------------ every step
    def targets(self, t: ModeTargets, roll: float, pitch: float, yaw: float, thr: float) -> None:
        nav = self.nav
        w = self.walk
        if w.do_i >= 0:
            w.run_do(self._nav_i)
            if w.yaw_request:  # a CONDITION_YAW: the heading (and rate) to turn to
                w.yaw_request = False
                self._face(w.yaw_deg)
                if w.yaw_rate_dps > 0.0:
                    self._yaw_slew_dps = w.yaw_rate_dps
        ph = self._phase
        if ph == P_RTL:
            self.rtl.targets(t, 0.0, 0.0, 0.0, thr)
            self.tn, self.te = self.rtl.tn, self.rtl.te
            if nav.landed and self.rtl.phase == R_LAND:
                self.reached.append(self._nav_i)
                self._complete("landed")
            return
        if ph == P_LAND:
            self.land_here(t, 0.0, 0.0, 0.0)
            if nav.landed:
                self.reached.append(self._nav_i)
                self._complete("landed")
            return
        t.disarm_on_land = False
        t.wants_up = False
        if ph == P_APPROACH:
            self.follow_track(t, nav.leg_speed())
            t.climb_mps = nav.climb_to(self.alt_target_m)
            if self._arrived(nav.track.remaining_m):
                self._on_arrival()
        else:
            hold_targets(t, self.tn, self.te, nav.wp_speed)
            t.climb_mps = nav.climb_to(self.alt_target_m)
            if ph == P_TAKEOFF:
                t.wants_up = True
                if nav.landed:
                    self.tn, self.te = nav.pos.pn_m, nav.pos.pe_m
                elif abs(nav.est.alt_m - self.alt_target_m) < TAKEOFF_DONE_M:
                    self.reached.append(self._nav_i)
                    self._next()
            elif ph == P_HOLD and 0 <= self._hold_until_us <= nav.t_us:
                self._next()
        t.yaw_rate_dps = self._yaw_rate()

    def _arrived(self, remaining_m: float) -> bool:
        nav = self.nav
        p = nav.pos
        r = self._radius_m
        if remaining_m > 0.0:  # the target point is on it first
            return False
        dn, de = self._tgt_n - p.pn_m, self._tgt_e - p.pe_m
        dz = self.alt_target_m - nav.est.alt_m
        return dn * dn + de * de + dz * dz <= r * r

    def _on_arrival(self) -> None:
        i = self._nav_i
        cmd = self.items[i].command
        if cmd == LAND_CMD:
            self._phase = P_LAND
            return
        self.reached.append(i)
        if cmd == LOITER_UNLIM:
            self._hold(-1.0)
        elif self._hold_us > 0:
            self._hold(self._hold_us * 1e-6)
        else:
            self._next()

    def _yaw_rate(self) -> float:
        if not self._yaw_fixed:
            return 0.0
        err = wrap180(self._heading_deg - math.degrees(self.nav.est.yaw_rad))
        rate = 2.0 * err
        lim = self._yaw_slew_dps
        return lim if rate > lim else -lim if rate < -lim else rate
