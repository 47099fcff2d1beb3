"""End to end in a real terminal: ``quadpilot sitl`` (sim + autopilot + the GCS) in tmux at
80×24, keys sent with ``send-keys``, the screen read with ``capture-pane``: the README's flight
followed literally (take off, fly, land, disarm), the map opened on its key, a mission. A private tmux server
(``-L``) per test, killed at the end with everything in it; every process of the pane (the
launcher and its children, seen while the test ran) is then killed by its PID if still alive.
"""

from __future__ import annotations

import contextlib
import math
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from tests.sitl.conftest import alive, sitl_ports_free

ROOT = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.skipif(shutil.which("tmux") is None, reason="tmux is not installed")


def _tree(pid: int) -> list[int]:
    """``pid`` and its descendants now (from /proc; the ones gone are not followed)."""
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        for task in Path(f"/proc/{p}/task").glob("*/children"):
            with contextlib.suppress(OSError):
                todo += [int(x) for x in task.read_text().split()]
    return out


class Tmux:
    def __init__(self, name: str) -> None:
        self.name = name

    def run(self, *args: str) -> str:
        out = subprocess.run(["tmux", "-L", self.name, *args], capture_output=True, text=True,
                             timeout=10, check=False)  # fmt: skip
        return out.stdout

    def screen(self) -> str:
        return self.run("capture-pane", "-p", "-t", "qp")

    def keys(self, *keys: str) -> None:
        self.run("send-keys", "-t", "qp", *keys)

    def press_until(self, key: str, cond: Callable[[str], bool], what: str, presses: int,
                    gap_s: float) -> str:  # fmt: skip
        """``key`` pressed again every ``gap_s`` (a person's presses, or a held key's repeats)
        until ``cond`` holds on the screen; at most ``presses`` times."""
        text = ""
        for _ in range(presses):
            self.keys(key)
            deadline = time.monotonic() + gap_s
            while time.monotonic() < deadline:
                text = self.screen()
                if cond(text):
                    return text
                time.sleep(0.05)  # polling the terminal: there is no event to wait on
        raise AssertionError(f"{presses} × {key}: never {what}; screen:\n{text}")

    def wait_for(self, cond: Callable[[str], bool], what: str, timeout_s: float = 20.0) -> str:
        deadline = time.monotonic() + timeout_s
        text = ""
        while time.monotonic() < deadline:
            text = self.screen()
            if cond(text):
                return text
            time.sleep(0.1)  # polling the terminal: there is no event to wait on
        raise AssertionError(f"timed out waiting for {what}; screen:\n{text}")


@contextlib.contextmanager
def sitl_in_tmux(tmp_path: Path, *flags: str):  # type: ignore[no-untyped-def]
    """``quadpilot sitl`` with the GCS in a private tmux server at 80×24: yields (tmux, the
    pane's PIDs seen); everything in it is killed at the end, by PID too."""
    rng = random.Random(os.getpid() + len(flags))  # seeded: a free instance per process
    instance = next(n for n in (rng.randrange(100, 201) for _ in range(50)) if sitl_ports_free(n))
    tm = Tmux(f"qp-test-{os.getpid()}-{len(flags)}")
    cmd = (f"cd {ROOT} && exec {sys.executable} -m quadpilot.cli sitl -I {instance} "
           f"--state-dir {tmp_path} {' '.join(flags)}")  # fmt: skip
    seen: set[int] = set()  # every PID of the pane's tree: killed at the end if still alive
    pane: list[str] = []
    try:
        tm.run("new-session", "-d", "-s", "qp", "-x", "80", "-y", "24", cmd)
        pane = tm.run("list-panes", "-t", "qp", "-F", "#{pane_pid}").split()
        tm.wait_for(lambda s: f"#{1 + instance} quad" in s, "the vehicle on the link line")
        seen.update(q for p in pane for q in _tree(int(p)))  # the launcher's children are up
        yield tm, seen
    finally:
        seen.update(q for p in pane for q in _tree(int(p)))  # as now, if the test failed early
        tm.run("kill-server")
        for pid in seen:
            if alive(pid):
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGKILL)
        sock_dir = Path(os.environ.get("TMUX_TMPDIR", "/tmp")) / f"tmux-{os.getuid()}"
        (sock_dir / tm.name).unlink(missing_ok=True)  # the dead server's socket file


def _number(screen: str, pattern: str) -> float:
    """A figure read off the screen (NaN when it is not there)."""
    found = re.search(pattern, screen)
    return float(found.group(1)) if found else math.nan


def test_sitl_with_the_gcs_in_a_real_terminal(tmp_path: Path) -> None:
    """The README's flight, key for key: A, s, 2, w a few times, the arrows, s held until it
    lands, D; then the map, the command line and q."""
    with sitl_in_tmux(tmp_path) as (tm, _seen):
        tm.wait_for(lambda s: "ready to arm" in s, "ready to arm")  # the sim's radio: no sticks
        tm.keys("A")
        screen = tm.wait_for(lambda s: "ARMED " in s and "DISARMED" not in s, "armed")
        assert "arm: ACCEPTED" in screen
        tm.keys("s")  # the keyboard's sticks take over, at idle throttle
        tm.wait_for(lambda s: "ACTIVE · thr: manual" in s, "sticks active, manual throttle")
        tm.keys("2")
        tm.wait_for(lambda s: "ALT_HOLD" in s and "climb-rate" in s, "ALT_HOLD")
        alt = r"alt\s+(-?\d+\.\d+) m"
        tm.press_until("w", lambda s: _number(s, alt) > 1.0, "lifted off, above 1 m", 8, 0.4)
        # ("w a few times": each press a short climb, then mid-stick: the height held)
        tm.keys("q")  # in the air: it asks, and no keeps the GCS
        tm.wait_for(lambda s: "Quit while the vehicle is flying?" in s, "the quit question")
        tm.keys("n")
        tm.wait_for(lambda s: "quit cancelled" in s, "still running")
        roll = r"R\s+([-+]\d+\.\d)°"  # the attitude panel's readout
        tm.press_until("Right", lambda s: _number(s, roll) > 5.0, "banked right", 20, 0.1)
        tm.wait_for(lambda s: abs(_number(s, roll)) < 3.0, "level again")
        # s held (the terminal repeating it) until it has landed
        tm.press_until("s", lambda s: "Landed" in s, "landed", 300, 0.1)
        tm.wait_for(lambda s: "auto-disarm in" in s, "the auto-disarm countdown")
        tm.keys("D")  # on the ground: disarms without a question
        tm.wait_for(lambda s: "DISARMED" in s, "disarmed")
        tm.keys("g")  # the map: north up, home (the vehicle on it), a scale bar; g: back
        tm.wait_for(lambda s: "N↑" in s and "┤" in s and "m/col" in s, "the map")
        tm.wait_for(lambda s: re.search(r"home \d+ m", s) is not None and "H" in s,
                    "home on the map (flown a few metres from it)")  # fmt: skip
        tm.keys("g")
        tm.wait_for(lambda s: "why not ready?" in s, "the flight screen again")
        tm.keys(":")  # the command line; what is typed there is not a hotkey
        tm.wait_for(lambda s: ": command (help" in s, "the command line open")
        tm.keys("-l", "mode STABILIZE")
        tm.keys("Enter")
        tm.wait_for(lambda s: "mode STABILIZE: ACCEPTED" in s, "STABILIZE")
        tm.keys("q")
        tm.wait_for(lambda s: "#" not in s or "quad" not in s, "the GCS to quit", 10.0)
        deadline = time.monotonic() + 10.0
        while (
            tm.run("list-panes", "-a", "-F", "#{pane_pid}").strip() and time.monotonic() < deadline
        ):
            time.sleep(0.1)  # the session ends when the launcher has stopped its children
        assert not tm.run("list-panes", "-a", "-F", "#{pane_pid}").strip()
        assert list(tmp_path.rglob("*.tlog"))


def test_a_mission_flown_from_the_gcs_watched_on_the_map(tmp_path: Path) -> None:
    """:wp load the example square, GUIDED, arm, :mode AUTO; the map shows the legs, the
    vehicle and the waypoint flown to; the mission ends landed and disarmed."""
    with sitl_in_tmux(tmp_path, "--speedup", "8") as (tm, _seen):
        tm.wait_for(lambda s: "Home set" in s, "a home", 60.0)
        tm.keys(":")
        tm.wait_for(lambda s: ": command (help" in s, "the command line open")
        tm.keys("-l", f"wp load {ROOT / 'examples' / 'square.waypoints'}")
        tm.keys("Enter")
        tm.wait_for(lambda s: "items accepted" in s, "the upload accepted", 30.0)
        # at --speedup 8 the landed auto-disarm (10 s of vehicle time) is 1.25 s of ours: off
        tm.keys(":")
        tm.wait_for(lambda s: ": command (help" in s, "the command line open")
        tm.keys("-l", "param set DISARM_DELAY 0")
        tm.keys("Enter")
        tm.wait_for(lambda s: "DISARM_DELAY" in s and "0" in s, "DISARM_DELAY 0 confirmed")
        tm.keys("6")  # GUIDED
        tm.wait_for(lambda s: "GUIDED" in s, "GUIDED")
        tm.keys("A")
        tm.wait_for(lambda s: "ARMED " in s and "DISARMED" not in s, "armed")
        tm.keys(":")
        tm.wait_for(lambda s: ": command (help" in s, "the command line open")
        tm.keys("-l", "mode AUTO")
        tm.keys("Enter")
        tm.wait_for(lambda s: "Mode AUTO" in s, "AUTO", 30.0)
        tm.keys("g")
        screen = tm.wait_for(lambda s: "AUTO" in s and "→ wp 3" in s, "AUTO flying to wp 3", 60.0)
        assert all(mark in screen for mark in ("N↑", "2", "3", "┤")), screen
        tm.wait_for(lambda s: "→ wp 7" in s, "the landing item", 90.0)
        tm.keys("g")
        tm.wait_for(lambda s: "Mission complete: landed" in s and "DISARMED" in s,
                    "landed and disarmed", 90.0)  # fmt: skip
