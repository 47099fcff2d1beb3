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
from tests.sitl.conftest import HOVER, FakeAutopilot, sim_command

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
        ["--speedup", "max", "--free-run"],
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
        "--record", "--free-run", str(CMD_SIM_PUSH), str(CMD_SIM_WIND),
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

    # lockstep: exactly one period (2500 us) per answer; a sample goes out again only as a
    # counted resend (before the first answer, or after 0.5 s of silence on a stalled machine)
    times = ap.sensor_times
    assert times.count(0) >= 3
    distinct = sorted(set(times))
    assert distinct == [k * 2500 for k in range(801)]
    assert [t for t, _ in itertools.groupby(times)] == distinct  # in order, none skipped
    assert len(times) == len(distinct) + int(summary["resends"])

    gps = ap.received["HIL_GPS"]
    # measured every 0.1 s of sim time, delivered 150 ms later (the receiver's latency)
    assert [g.time_usec for g in gps] == [250_000 + k * 100_000 for k in range(18)]
    g = gps[0]
    assert (g.fix_type, g.satellites_visible, g.eph, g.epv) == (3, 14, 80, 120)
    assert abs(g.lat - 473977420) < 200 and abs(g.lon - 85455940) < 300  # noise: metres
    assert abs(g.alt - (488_000 + 50_000)) < 3000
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


def _wobble_and_damp(m) -> list[float]:
    """Controls that depend on the sample (a 2 Hz roll wobble plus a roll-rate damper), so a
    held command flies differently from the answer it stands in for."""
    t_s = m.time_usec * 1e-6
    u = 0.03 * math.sin(4.0 * math.pi * t_s) - 0.02 * m.xgyro
    return [HOVER - u, HOVER + u, HOVER + u, HOVER - u]  # M2, M3 (left) up: roll right


def _slow_every(n: int, delay_s: float):
    """An answer rule: every ``n``-th sample is answered ``delay_s`` of wall time late (an
    autopilot that stalls on purpose, deterministically: the stall is the test's input)."""

    def answer(m) -> bool:
        if (m.time_usec // 2500) % n == n - 1:
            time.sleep(delay_s)
        return True

    return answer


DET_FLAGS = ("--duration", "1", "--seed", "7", "--wind", "2", "--gust", "1",
             "--start-ned", "0,0,-10")  # fmt: skip


def _fly_recorded(procs, tmp_path, name: str, ap: FakeAutopilot, *flags: str):
    """One sim run of :data:`DET_FLAGS` against ``ap``: (its summary, the recorded truth)."""
    rec = tmp_path / f"truth-{name}.csv"
    p = procs.start(sim_command(ap.port, *DET_FLAGS, *flags, "--record", str(rec)), name=name)
    try:
        ap.pump(lambda: p.popen.poll() is not None, timeout=STARTUP_S + 60)
    finally:
        ap.close()
    assert p.wait(timeout=10) == 0, p.stderr()
    return p.summary(), rec.read_text()


def test_same_seed_same_flight_at_speedup_1_and_max_on_a_busy_machine(procs, tmp_path, cpu_hog):
    """Lockstep at every speed: with every core loaded by another process and an autopilot
    that answers every 40th sample 12 ms late (ten late steps at least, at 400 Hz where a
    step is due within 2.5 ms), the paced run waits for each answer: the recorded truth is the
    max run's byte for byte, and the late steps are counted with their worst lag."""
    law = _wobble_and_damp
    s_max, truth_max = _fly_recorded(procs, tmp_path, "max", FakeAutopilot(control_law=law),
                                     "--speedup", "max")  # fmt: skip
    slow = FakeAutopilot(control_law=law, answer=_slow_every(40, 0.012))
    s_1x, truth_1x = _fly_recorded(procs, tmp_path, "1x", slow, "--speedup", "1")
    assert truth_max.count("\n") == 402  # header + t = 0 + 400 steps
    assert truth_1x == truth_max
    assert s_max["steps"] == s_1x["steps"] == "400"
    assert s_max["late_steps"] == "0"  # nothing is late without a deadline
    assert int(s_1x["late_steps"]) >= 10 and float(s_1x["max_lag_ms"]) >= 9.5
    assert all(h.popen.poll() is None for h in cpu_hog)  # the machine was busy throughout


def test_free_run_flies_on_the_last_command_when_an_answer_is_late(procs, tmp_path):
    """The real-time bench (``--free-run``) does not wait: the same stalls that the lockstep run
    absorbs change the flight here, and are counted as late steps."""
    law = _wobble_and_damp
    _, truth_max = _fly_recorded(procs, tmp_path, "max", FakeAutopilot(control_law=law),
                                 "--speedup", "max")  # fmt: skip
    slow = FakeAutopilot(control_law=law, answer=_slow_every(40, 0.012))
    s_free, truth_free = _fly_recorded(procs, tmp_path, "free", slow,
                                       "--speedup", "1", "--free-run")  # fmt: skip
    assert s_free["steps"] == "400" and int(s_free["late_steps"]) >= 10
    assert truth_free.count("\n") == 402
    assert truth_free != truth_max


def test_free_run_steps_on_without_answers_and_sigterm_summary(procs, autopilot):
    """``--free-run``, an autopilot that answers only every 4th sample: the sim publishes
    every sample once, one period apart, stepping on the last command; at least the three
    unanswered steps in four are counted late; SIGTERM ends it cleanly."""
    ap = autopilot
    ap.answer = lambda m: (m.time_usec // 2500) % 4 == 0
    p = procs.start(sim_command(ap.port, "--speedup", "1", "--free-run"), name="free")
    ap.pump(lambda: bool(ap.sensor_times) and ap.sensor_times[-1] >= 700_000, timeout=STARTUP_S)
    os.kill(p.pid, signal.SIGTERM)
    assert p.wait(timeout=10) == 0, p.stderr()
    s = p.summary()
    steps, late = int(s["steps"]), int(s["late_steps"])
    assert steps >= 280 and late >= steps // 2
    distinct = sorted(set(ap.sensor_times))
    assert all(b - a == 2500 for a, b in itertools.pairwise(distinct))
    assert len(distinct) > 2 * ap.answers  # stepped past unanswered samples: not lockstep


def test_paced_lockstep_waits_for_a_silent_autopilot(procs, autopilot):
    """Paced, not free-running: an autopilot that stops answering stops the physics (the sample
    is resent, never skipped) until it answers again."""
    ap = autopilot
    silent = {"on": False}
    ap.answer = lambda m: not silent["on"]
    p = procs.start(sim_command(ap.port, "--speedup", "4"), name="paced")
    ap.pump(lambda: bool(ap.sensor_times) and ap.sensor_times[-1] >= 100_000, timeout=STARTUP_S)
    silent["on"] = True  # the next sample is the first one left unanswered
    held = ap.sensor_times[-1] + 2500
    n = len(ap.sensor_times)
    ap.pump(lambda: len(ap.sensor_times) >= n + 3, timeout=10)  # sent, then resent twice
    assert set(ap.sensor_times[n:]) == {held}
    silent["on"] = False
    ap.pump(lambda: ap.sensor_times[-1] >= held + 50_000, timeout=STARTUP_S)
    os.kill(p.pid, signal.SIGTERM)
    assert p.wait(timeout=10) == 0, p.stderr()
    assert int(p.summary()["resends"]) >= 2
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
