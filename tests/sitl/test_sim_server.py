"""The simulator process (``python -m sim``) over real loopback UDP, the test playing the
autopilot (:class:`tests.sitl.conftest.FakeAutopilot`). The fast framing against pymavlink is
checked in :mod:`tests.protocol.test_fastframe`.

Every wait has a timeout; every started process is killed by PID in teardown (``procs``).
"""

from __future__ import annotations

import contextlib
import itertools
import math
import os
import signal
import subprocess
import sys
import time

import pytest

from protocol.hil import CMD_SIM_PUSH, CMD_SIM_WIND
from protocol.link import mavutil
from tests.sitl.conftest import FakeAutopilot, sim_command

ML = mavutil.mavlink
STARTUP_S = 30.0  # generous bound for a process start (numba cache load) on a busy machine


# ---- the command line ----------------------------------------------------------------------
@pytest.mark.parametrize(
    "bad",
    [
        ["--speedup", "0"],
        ["--speedup", "fast"],
        ["--rate-hz", "nan"],
        ["--rate-hz", "5"],
        ["--sysid", "300"],
        ["--wind", "-1"],
        ["--home", "47.3,8.5"],
        ["--start-ned", "0,0,5"],
        ["--duration", "0"],
        ["--out", "udpout:127.0.0.1"],
        ["--battery-mah", "inf"],
    ],
)
def test_bad_flags_exit_2_with_a_message(procs, bad):
    p = procs.start([sys.executable, "-m", "sim", *bad], name="bad")
    assert p.wait(timeout=STARTUP_S) == 2
    assert "error: argument" in p.stderr()


def test_help_documents_every_flag(procs):
    p = procs.start([sys.executable, "-m", "sim", "--help"], name="help")
    assert p.wait(timeout=STARTUP_S) == 0
    text = p.stdout()
    for flag in (
        "--out", "--sysid", "--rate-hz", "--speedup", "--seed", "--wind", "--wind-from",
        "--gust", "--battery-mah", "--home", "--start-ned", "--no-noise", "--duration",
        "--record", str(CMD_SIM_PUSH), str(CMD_SIM_WIND),
    ):  # fmt: skip
        assert flag in text, flag


# ---- lockstep over UDP ---------------------------------------------------------------------
def _command_long(ap: FakeAutopilot, command: int, *params: float):
    p = [*params, *([0.0] * (7 - len(params)))]
    ap.send(ap.link.mav.command_long_encode(1, 1, command, 0, *p))


def test_lockstep_gps_battery_push_and_wind(procs, autopilot, tmp_path):
    """Max speed, 2 s of sim: one period per answer, resends before the first answer,
    HIL_GPS/BATTERY_STATUS at 10 Hz, a push changes the true body rates, commands ACKed."""
    ap = autopilot
    sent_at_t0: list[int] = []

    def answer(m) -> bool:
        if m.time_usec == 0:
            sent_at_t0.append(0)
            return len(sent_at_t0) >= 3  # let the sim resend the first sample twice
        if m.time_usec == 500_000:  # commands arrive before the answer: applied at 0.5 s
            _command_long(ap, CMD_SIM_PUSH, 0.0, 0.0, 0.0, 0.1, 0.5, 0.0, 0.0)
            _command_long(ap, CMD_SIM_WIND, math.nan, 0.0, 0.0)
            _command_long(ap, CMD_SIM_WIND, 3.0, 90.0, 0.5)
        return True

    ap.answer = answer
    p = procs.start(
        sim_command(ap.port, "--speedup", "max", "--duration", "2", "--no-noise",
                    "--start-ned", "0,0,-50"),
        name="sim",
    )  # fmt: skip
    ap.pump(lambda: p.popen.poll() is not None, timeout=STARTUP_S)
    assert p.wait(timeout=10) == 0, p.stderr()
    summary = p.summary()
    assert summary["steps"] == "800" and summary["late_steps"] == "0"
    assert int(summary["resends"]) >= 2 and summary["commands"] == "2"
    assert summary["denied"] == "1"

    # lockstep: exactly one period (2500 us) per answer, each sample answered once
    times = ap.sensor_times
    assert times[:3] == [0, 0, 0]
    distinct = sorted(set(times))
    assert distinct == [k * 2500 for k in range(801)]
    assert times[2:] == distinct  # after the first answer: no resend, no skipped sample

    gps = ap.received["HIL_GPS"]
    assert [g.time_usec for g in gps] == [k * 100_000 for k in range(21)]
    g = gps[0]
    assert (g.fix_type, g.satellites_visible, g.eph, g.epv) == (3, 10, 100, 100)
    assert abs(g.lat - 473977420) <= 1 and abs(g.lon - 85455940) <= 1
    assert g.alt == 488_000 + 50_000
    bats = ap.received["BATTERY_STATUS"]
    assert len(bats) == 21 and all(b.id == 0 for b in bats)
    assert 14_000 < bats[-1].voltages[0] < 17_000 and bats[-1].voltages[1] == 65535
    assert bats[-1].current_battery > 0 and 90 <= bats[-1].battery_remaining <= 100

    truth = {m.time_usec: m for m in ap.received["HIL_STATE_QUATERNION"]}
    assert sorted(truth) == distinct
    before = [truth[t].rollspeed for t in distinct if t <= 500_000]
    assert max(abs(r) for r in before) < 1e-3
    assert truth[600_000].rollspeed > 1.0  # 0.5 N·m for 0.1 s on Jx ≈ 0.01 kg·m²
    assert abs(truth[0].attitude_quaternion[0] - 1.0) < 1e-6
    assert -1100 < truth[400_000].zacc < -900  # hovering-ish: ~ -1 g specific force (mG)

    acks = [(a.command, a.result) for a in ap.received["COMMAND_ACK"]]
    assert acks == [(CMD_SIM_PUSH, 0), (CMD_SIM_WIND, 2), (CMD_SIM_WIND, 0)]


def test_same_seed_same_flight_at_speedup_1_and_max(procs, tmp_path):
    """Lockstep determinism: recorded truth identical, byte for byte. 100 Hz control so the
    paced run's 10 ms deadlines are not missed on a loaded CI machine (a late step would
    change the flight by design)."""
    runs = {}
    aps = {mode: FakeAutopilot() for mode in ("max", "1")}
    try:
        for mode, ap in aps.items():  # start both: their start-up overlaps
            rec = tmp_path / f"truth-{mode}.csv"
            flags = ("--speedup", mode, "--duration", "1", "--rate-hz", "100", "--seed", "7",
                     "--wind", "2", "--gust", "1", "--start-ned", "0,0,-10", "--record", str(rec))  # fmt: skip
            runs[mode] = (procs.start(sim_command(ap.port, *flags), name=f"det{mode}"), rec)
        for mode, ap in aps.items():
            p, _ = runs[mode]
            ap.pump(lambda p=p: p.popen.poll() is not None, timeout=STARTUP_S)
            assert p.wait(timeout=10) == 0, p.stderr()
            assert p.summary()["late_steps"] == "0"
    finally:
        for ap in aps.values():
            ap.close()
    a, b = runs["max"][1].read_text(), runs["1"][1].read_text()
    assert a.count("\n") == 102  # header + t = 0 + 100 steps
    assert a == b


def test_slow_responder_paced_counts_late_steps_and_sigterm_summary(procs, autopilot):
    """Real time, an autopilot that answers only every 4th sample: the sim keeps the wall
    clock, steps on the last command, counts late steps; SIGTERM ends it cleanly."""
    ap = autopilot
    ap.answer = lambda m: (m.time_usec // 2500) % 4 == 0
    p = procs.start(sim_command(ap.port, "--speedup", "1"), name="paced")
    ap.pump(lambda: bool(ap.sensor_times) and ap.sensor_times[-1] >= 400_000, timeout=STARTUP_S)
    t_first = time.monotonic()
    ap.pump(lambda: ap.sensor_times[-1] >= 700_000, timeout=5)
    wall = time.monotonic() - t_first
    os.kill(p.pid, signal.SIGTERM)
    assert p.wait(timeout=10) == 0, p.stderr()
    s = p.summary()
    steps, late = int(s["steps"]), int(s["late_steps"])
    assert steps >= 280 and late >= steps // 2
    assert 0.2 < wall < 1.5  # ~0.3 s of sim took ~0.3 s of wall: paced, not blocked
    distinct = sorted(set(ap.sensor_times))
    assert all(b - a == 2500 for a, b in itertools.pairwise(distinct))


def test_sim_waits_for_a_late_autopilot_then_runs(procs):
    """Nobody listening at first (ICMP refusals): the sim keeps resending, then runs."""
    port_holder = FakeAutopilot()
    port = port_holder.port
    port_holder.close()  # the port is free now; the autopilot "starts later" on it
    p = procs.start(sim_command(port, "--speedup", "max", "--duration", "0.1"), name="late")
    deadline = time.monotonic() + STARTUP_S
    while p.stdout() == "" and time.monotonic() < deadline:  # until the sim has started
        with contextlib.suppress(subprocess.TimeoutExpired):
            p.wait(timeout=0.05)
    ap = FakeAutopilot(url=f"udpin:127.0.0.1:{port}")
    try:
        ap.pump(lambda: p.popen.poll() is not None, timeout=STARTUP_S)
    finally:
        ap.close()
    assert p.wait(timeout=10) == 0
    assert p.summary()["steps"] == "40"
