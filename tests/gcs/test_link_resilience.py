"""The ground station's link when the other end goes away: the vehicle process killed and
restarted (TCP and UDP), the vehicle not there yet, the terminal lost (SIGHUP, as when an SSH
connection drops) and a connection string that cannot be opened.

Everything is on 127.0.0.1 with ports that were free a moment ago; every wait is bounded; every
process started here is killed by its PID at the end (the ``procs`` fixture, or ``finally``).
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from protocol.ground.link import RECONNECT_S, GcsLink, mavlink
from tests.gcs.vehicles import TestVehicle
from tests.sitl.conftest import (
    ROOT,
    Proc,
    Procs,
    alive,
    free_tcp_port,
    free_udp_port,
    wait_until,
)

STABILIZE, ALT_HOLD = 0, 2  # ArduCopter custom modes (ours speaks that dialect)


# ``procs`` (every process killed by its PID at teardown): tests/gcs/conftest.py


@pytest.fixture
def links() -> Iterator[list[GcsLink]]:
    """Links to stop at teardown, whatever happened."""
    started: list[GcsLink] = []
    try:
        yield started
    finally:
        for link in started:
            with contextlib.suppress(RuntimeError):
                link.stop()


def pause(seconds: float) -> None:
    """Let ``seconds`` pass (a duration, not a condition: nothing to poll for)."""
    time.sleep(seconds)


def start_autopilot(procs: Procs, out: str, state_dir: Path, name: str) -> Proc:
    sim = f"udpin:127.0.0.1:{free_udp_port()}"  # no sim ever comes: 1 Hz wall-time heartbeats
    cmd = [sys.executable, "-m", "autopilot.service", "--sim", sim, "--out", out,
           "--state-dir", str(state_dir)]  # fmt: skip
    return procs.start(cmd, name)


def kill(proc: Proc) -> None:
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=10)


def heartbeat_s(link: GcsLink) -> float:
    with link.lock:
        v = link.state.vehicle
        return -1.0 if v is None else v.last_heartbeat_s


def heard_since(link: GcsLink, t_s: float) -> Callable[[], bool]:
    return lambda: heartbeat_s(link) > t_s


class Tmux:
    """A private tmux server (``-L name``): killed with everything in it at the end."""

    def __init__(self, name: str) -> None:
        self.name = name

    def run(self, *args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run(["tmux", "-L", self.name, *args], capture_output=True, text=True,
                              timeout=10, check=False)  # fmt: skip


def stop_link(link: GcsLink) -> None:
    link.stop()
    assert not link._thread.is_alive(), f"the link thread did not end (status {link.status!r})"


# ---------------------------------------------------------------------------------- TCP
def test_tcp_vehicle_killed_and_restarted(procs: Procs, links: list[GcsLink],
                                          tmp_path: Path) -> None:  # fmt: skip
    port = free_tcp_port()
    out = f"tcpin:127.0.0.1:{port}"
    first = start_autopilot(procs, out, tmp_path / "a", "autopilot-1")
    link = GcsLink(url=f"tcp:127.0.0.1:{port}")
    links.append(link)
    # the vehicle may not be listening yet: pymavlink retries the connect, then the link does
    link.start()
    wait_until(heard_since(link, -1.0), "the first vehicle's heartbeat", 15.0)
    assert link._thread.is_alive()

    kill(first)
    t_kill = link.clock()

    def noticed() -> bool:
        lost = "lost" in link.status or "cannot" in link.status or "reconnect" in link.status
        return lost or link.clock() - heartbeat_s(link) > 3.0

    wait_until(noticed, "the link noticing the vehicle is gone", 30.0)
    # what the dead vehicle sent before it died has been read by now (TCP keeps order): from
    # here on no heartbeat may appear until a vehicle is back
    last_hb = heartbeat_s(link)
    with pytest.raises(AssertionError, match="timed out"):
        wait_until(lambda: heartbeat_s(link) != last_hb, "a heartbeat from a dead vehicle", 1.0)
    assert link._thread.is_alive(), f"the link thread died: {link.status!r}"

    start_autopilot(procs, out, tmp_path / "b", "autopilot-2")
    # within 15 s: wait_until fails otherwise (an `assert took < 15.0` here could never fail)
    wait_until(heard_since(link, t_kill), "heartbeats from the restarted vehicle", 15.0)
    assert link._thread.is_alive()
    stop_link(link)


def test_tcp_gcs_started_before_the_vehicle(procs: Procs, links: list[GcsLink],
                                            tmp_path: Path) -> None:  # fmt: skip
    port = free_tcp_port()
    link = GcsLink(url=f"tcp:127.0.0.1:{port}")
    links.append(link)
    link.start()
    # connection refused for a while: the link keeps trying, never raises out of its thread
    pause(2.0 * RECONNECT_S)  # a duration: what must NOT happen (the thread dying) meanwhile
    assert link._thread.is_alive(), f"the link thread died: {link.status!r}"
    assert heartbeat_s(link) == -1.0

    start_autopilot(procs, f"tcpin:127.0.0.1:{port}", tmp_path, "autopilot")
    wait_until(heard_since(link, -1.0), "the late vehicle's heartbeat", 15.0)
    stop_link(link)


# ---------------------------------------------------------------------------------- UDP
def _udp_first_vehicle(procs: Procs, link: GcsLink, out: str, state_dir: Path) -> Proc:
    first = start_autopilot(procs, out, state_dir, "autopilot-1")
    wait_until(heard_since(link, -1.0), "the first vehicle's heartbeat", 15.0)
    return first


def test_udp_vehicle_restarted_is_the_new_one(procs: Procs, links: list[GcsLink],
                                              tmp_path: Path) -> None:  # fmt: skip
    port = free_udp_port()
    out = f"udpout:127.0.0.1:{port}"
    link = GcsLink(url=f"udpin:127.0.0.1:{port}").start()
    links.append(link)
    first = _udp_first_vehicle(procs, link, out, tmp_path / "a")
    link.command(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, ALT_HOLD,
                 label="mode")  # fmt: skip
    wait_until(lambda: link.state.vehicle.custom_mode == ALT_HOLD,  # type: ignore[union-attr]
               "the first vehicle in ALT_HOLD", 10.0)  # fmt: skip

    kill(first)
    t_kill = link.clock()
    start_autopilot(procs, out, tmp_path / "b", "autopilot-2")  # a fresh one: STABILIZE
    wait_until(heard_since(link, t_kill), "heartbeats from the restarted vehicle", 15.0)
    wait_until(lambda: link.state.vehicle.custom_mode == STABILIZE,  # type: ignore[union-attr]
               "the new vehicle's mode", 5.0)  # fmt: skip
    with link.lock:
        assert sorted(link.state.vehicles) == [1]
        assert link.state.link.received > 0
    assert link._thread.is_alive(), f"the link thread died: {link.status!r}"
    stop_link(link)


def test_udp_restart_is_not_counted_as_loss(procs: Procs, links: list[GcsLink],
                                            tmp_path: Path) -> None:  # fmt: skip
    """A restarted vehicle counts its sequence from 0 again: that jump is not packet loss."""
    port = free_udp_port()
    out = f"udpout:127.0.0.1:{port}"
    link = GcsLink(url=f"udpin:127.0.0.1:{port}").start()
    links.append(link)
    first = _udp_first_vehicle(procs, link, out, tmp_path / "a")

    def received() -> int:
        with link.lock:
            return link.state.link.received

    link.send(lambda mav: mav.param_request_list_send(1, 1))  # 75 values: the sequence moves on
    wait_until(lambda: received() > 60, "a parameter download", 10.0)
    pause(2.5)  # the rate window (2 s) back at heartbeat rate, as a vehicle left idle
    with link.lock:
        lost_before = link.state.link.lost
    kill(first)
    t_kill = link.clock()
    start_autopilot(procs, out, tmp_path / "b", "autopilot-2")
    wait_until(heard_since(link, t_kill), "heartbeats from the restarted vehicle", 15.0)
    pause(1.0)  # a duration: a second of the new vehicle's traffic, counted (or not) as loss
    with link.lock:
        assert link.state.link.lost - lost_before <= 5, link.state.link
    stop_link(link)


@pytest.mark.skipif(shutil.which("tmux") is None, reason="tmux is not installed")
def test_terminal_lost_releases_the_sticks(tmp_path: Path) -> None:
    port = free_udp_port()
    tm = Tmux(f"qp-resil-{os.getpid()}-{port}")
    vehicle = TestVehicle("ardupilot", port)
    cmd = (f"cd {ROOT} && exec {sys.executable} -m quadpilot.cli gcs "
           f"--connect udpin:127.0.0.1:{port} --state-dir {tmp_path}")  # fmt: skip
    pid: int | None = None
    try:
        vehicle.start()
        started = tm.run("new-session", "-d", "-s", "t", "-x", "80", "-y", "24", cmd)
        assert started.returncode == 0, started.stderr
        pid = int(tm.run("list-panes", "-t", "t", "-F", "#{pane_pid}").stdout.split()[0])
        # the GCS answers only once it has heard the vehicle: its heartbeat means app + link up
        wait_until(lambda: vehicle.count("HEARTBEAT") > 0, "the GCS's heartbeat", 15.0)

        def sticks_live() -> bool:
            with vehicle.lock:
                return any(ch[2] > 1000 for ch in vehicle.rc_history)

        for _ in range(5):
            tm.run("send-keys", "-t", "t", "w")
            with contextlib.suppress(AssertionError):
                wait_until(sticks_live, "an RC override with throttle up", 3.0)
                break
        assert sticks_live(), "the 'w' key never reached the vehicle as an RC override"

        tm.run("kill-session", "-t", "t")  # the terminal goes: SIGHUP, as on an SSH drop
        wait_until(lambda: not alive(pid), "the GCS exiting after SIGHUP", 10.0)  # (a)

        def released_after_sticks() -> bool:
            with vehicle.lock:
                hist = list(vehicle.rc_history)
            live = [i for i, ch in enumerate(hist) if ch[2] > 1000]
            return any(all(c == 0 for c in ch[:4]) for ch in hist[live[-1] + 1 :])

        with contextlib.suppress(AssertionError):
            wait_until(released_after_sticks, "the release override", 2.0)
        assert released_after_sticks(), "the vehicle never got the sticks back (ch1-4 = 0)"  # (b)
    finally:
        tm.run("kill-server")
        sock_dir = Path(os.environ.get("TMUX_TMPDIR", "/tmp")) / f"tmux-{os.getuid()}"
        (sock_dir / tm.name).unlink(missing_ok=True)  # the dead server's socket file
        if pid is not None and alive(pid):
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        vehicle.stop()
    assert vehicle.error is None, f"vehicle thread failed: {vehicle.error!r}"


# ---------------------------------------------------------------------------------- bad URL
def test_bad_connection_string_is_reported_not_raised(links: list[GcsLink]) -> None:
    link = GcsLink(url="nonsense:")
    links.append(link)
    link.start()
    wait_until(lambda: link.status.startswith("cannot open"), "the 'cannot open' status", 5.0)
    assert "nonsense:" in link.status
    pause(1.5 * RECONNECT_S)  # a duration: at least one retry, and the thread still alive
    assert link._thread.is_alive(), "the link thread died on a bad connection string"
    assert link.status.startswith("cannot open")
    stop_link(link)


def test_bad_connection_string_app_keeps_running(tmp_path: Path) -> None:
    from gcs.app import build_app

    app = build_app("nonsense:", tmp_path)

    async def body() -> None:
        async with app.run_test(size=(80, 24)) as pilot:
            deadline = time.monotonic() + 5.0
            while not app.link.status.startswith("cannot open"):
                assert time.monotonic() < deadline, f"status stayed {app.link.status!r}"
                await pilot.pause(0.05)
            await pilot.pause(0.3)  # a few refreshes with the error on screen
            assert app.is_running
            assert app.link._thread.is_alive()

    try:
        asyncio.run(body())
    finally:
        with contextlib.suppress(RuntimeError):
            app.link.stop()
    assert app.return_code in (None, 0), f"the app exited with {app.return_code}"
