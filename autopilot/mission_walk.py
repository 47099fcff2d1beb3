"""Walking an AUTO mission (docs/architecture.md §3, AUTO), apart from flying it: which nav
command comes next — DO_JUMP followed, each jump's repeats counted — and the do/condition
commands after the nav command flown, run in order beside it (a condition holds back the ones
after it; the block ends at the next nav command or a jump). Pure, on the vehicle clock."""

from __future__ import annotations

import math

from autopilot.nav import Nav, wrap180
from autopilot.types import SEVERITY_INFO, SEVERITY_WARNING
from protocol.mission_item import MissionItem

# MAV_CMD numbers (the core does not import the dialect)
WAYPOINT = 16
LOITER_UNLIM = 17
LOITER_TIME = 19
RETURN_TO_LAUNCH = 20
LAND_CMD = 21
TAKEOFF = 22
NAV_DELAY = 93
CONDITION_DELAY = 112
CONDITION_YAW = 115
DO_JUMP = 177
DO_CHANGE_SPEED = 178
NAV_COMMANDS = frozenset(
    {WAYPOINT, LOITER_UNLIM, LOITER_TIME, RETURN_TO_LAUNCH, LAND_CMD, TAKEOFF, NAV_DELAY}
)
COMMAND_NAMES = {
    WAYPOINT: "WP", LOITER_UNLIM: "LOITER_UNLIM", LOITER_TIME: "LOITER_TIME",
    RETURN_TO_LAUNCH: "RTL", LAND_CMD: "LAND", TAKEOFF: "TAKEOFF", NAV_DELAY: "DELAY",
}  # fmt: skip
RELATIVE_FRAMES = (3, 6)  # MAV_FRAME_GLOBAL_RELATIVE_ALT(_INT); 0 and 5 are AMSL

YAW_DONE_DEG = 2.0  # CONDITION_YAW is satisfied within this
DO_PER_STEP = 8  # do commands started per control step at most


class MissionWalker:
    """The list, the jump counters and the do/condition block in progress."""

    def __init__(self, nav: Nav) -> None:
        self.nav = nav
        self.items: list[MissionItem] = []
        self.jumps: list[int] = []
        self.do_i = -1  # the next do/condition command to run (−1: the block is done)
        self._do_started = False
        self._cond_until_us = -1
        self.yaw_request = False  # a CONDITION_YAW asks for yaw_deg (at yaw_rate_dps if > 0)
        self.yaw_deg = 0.0
        self.yaw_rate_dps = 0.0

    def load(self, items: list[MissionItem]) -> None:
        self.items = items
        self.reset_jumps()
        self.do_i = -1

    def reset_jumps(self) -> None:
        self.jumps = [0] * len(self.items)

    def next_nav(self, i: int, take_jumps: bool) -> int:
        """Index of the nav command flown from ``i`` on (following DO_JUMP; counting the jumps
        only when ``take_jumps``), −1 at the end."""
        items = self.items
        n = len(items)
        jumps = self.jumps if take_jumps else list(self.jumps)
        for _ in range(4 * n + 4):
            if i < 1:
                i = 1
            if i >= n:
                return -1
            it = items[i]
            if it.command in NAV_COMMANDS:
                return i
            if it.command == DO_JUMP:
                repeat = int(it.param2)
                if repeat < 0 or jumps[i] < repeat:
                    jumps[i] += 1
                    target = int(it.param1)
                    i = target if 0 < target < n else i + 1
                    continue
            i += 1
        self.nav.say(SEVERITY_WARNING, "Mission: DO_JUMP loop without a nav command")
        return -1

    def start_block(self, i: int) -> None:
        """Run the do/condition commands from ``i`` (−1: none)."""
        self.do_i = i
        self._do_started = False

    def run_do(self, nav_i: int) -> None:
        """Start and check the block's commands for this step (``nav_i``: the nav command
        flown, skipped over)."""
        items = self.items
        n = len(items)
        nav = self.nav
        for _ in range(DO_PER_STEP):
            i = self.do_i
            if i < 0:
                return
            if i >= n:
                self.do_i = -1
                return
            if i == nav_i:
                self.do_i = i + 1
                continue
            it = items[i]
            cmd = it.command
            if cmd in NAV_COMMANDS or cmd == DO_JUMP:
                self.do_i = -1  # the block ends at the next nav command (or a jump)
                return
            if not self._do_started:
                self._do_started = True
                self._start(it)
            done = True
            if cmd == CONDITION_DELAY:
                done = nav.t_us >= self._cond_until_us
            elif cmd == CONDITION_YAW:
                err = wrap180(self.yaw_deg - math.degrees(nav.est.yaw_rad))
                done = abs(err) <= YAW_DONE_DEG
            if not done:
                return
            self.do_i = i + 1
            self._do_started = False

    def _start(self, it: MissionItem) -> None:
        nav = self.nav
        cmd = it.command
        if cmd == DO_CHANGE_SPEED:
            speed = it.param2
            if speed == -2.0:
                nav.speed_override_mps = 0.0
            elif 0.2 <= speed <= 20.0:
                nav.speed_override_mps = speed
                nav.say(SEVERITY_INFO, f"Speed {speed:.1f} m/s")
        elif cmd == CONDITION_DELAY:
            self._cond_until_us = nav.t_us + int(max(it.param1, 0.0) * 1e6)
        elif cmd == CONDITION_YAW:
            angle = it.param1
            if it.param4 >= 0.5:  # relative to the heading now
                direction = -1.0 if it.param3 < 0.0 else 1.0
                angle = math.degrees(nav.est.yaw_rad) + direction * angle
            self.yaw_deg = wrap180(angle)
            self.yaw_rate_dps = it.param2
            self.yaw_request = True
