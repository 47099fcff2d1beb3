"""Robustness of the real processes together: ``python -m sim`` + ``python -m autopilot.service``
over loopback (and a pseudo-terminal), the test playing the ground station.

1. a serial ground endpoint for real, over an ``os.openpty()`` pair;
2. garbage datagrams at both of the autopilot's ports, then the vehicle still flies and serves;
3. the same seed gives the same recorded truth at ``--speedup max`` and ``--speedup 1``.

Every wait is a poll with a deadline; every process is killed by PID in teardown (``procs``).
"""

from __future__ import annotations

import contextlib
import os
import random
import re
import select
import signal
import socket
import subprocess
import sys
import time
import tty
from collections.abc import Callable
from pathlib import Path

from protocol.link import mavutil
from tests.sitl.conftest import Proc, Procs, free_udp_port, sim_command

ML = mavutil.mavlink
SYSID = 7
STARTUP_S = 30.0  # generous bound for a process start on a busy machine
ACCEPTED = ML.MAV_RESULT_ACCEPTED
ARMED = ML.MAV_MODE_FLAG_SAFETY_ARMED
GYRO = ML.MAV_SYS_STATUS_SENSOR_3D_GYRO
RC_IDLE = [1500, 1500, 1000, 1500, 1000, 0, 0, 0]  # throttle 1000: arming allowed


def autopilot_command(sim_port: int, state_dir: Path, *outs: str) -> list[str]:
    cmd = [sys.executable, "-m", "autopilot.service", "--sim", f"udpin:127.0.0.1:{sim_port}",
           "--sysid", str(SYSID), "--state-dir", str(state_dir), "-v"]  # fmt: skip
    for out in outs:
        cmd += ["--out", out]
    return cmd


def _alive(*ps: Proc) -> None:
    for p in ps:
        assert p.popen.poll() is None, f"exited {p.popen.returncode}: {p.stderr()[-2000:]!r}"


class Gcs:
    """A pymavlink ground station on a udpin socket (the autopilot's ``--out udpout:`` peer)."""

    def __init__(self) -> None:
        self.conn = mavutil.mavlink_connection(
            "udpin:127.0.0.1:0", source_system=255, source_component=190, dialect="ardupilotmega"
        )
        self.conn.mav.WIRE_PROTOCOL_VERSION = "2.0"
        self.port = self.conn.port.getsockname()[1]
        self.mav = self.conn.mav

    def close(self) -> None:
        self.conn.close()

    def wait(self, pred: Callable, timeout: float, what: str):
        end = time.monotonic() + timeout
        while (left := end - time.monotonic()) > 0:
            m = self.conn.recv_match(blocking=True, timeout=min(left, 0.1))
            if m is not None and m.get_srcSystem() == SYSID and pred(m):
                return m
        raise AssertionError(f"timed out ({timeout} s) waiting for {what}")

    def collect(self, seconds: float, rc: list[int] | None = None) -> list:
        out, end, next_rc = [], time.monotonic() + seconds, 0.0
        while (now := time.monotonic()) < end:
            if rc is not None and now >= next_rc:
                self.mav.rc_channels_override_send(SYSID, 1, *rc)
                next_rc = now + 0.05
            m = self.conn.recv_match(blocking=True, timeout=0.02)
            if m is not None and m.get_srcSystem() == SYSID:
                out.append(m)
        return out

    def command(self, cmd: int, *params: float, timeout: float = 10.0):
        p = [*params, *([0.0] * (7 - len(params)))]
        self.mav.command_long_send(SYSID, 1, cmd, 0, *p)
        return self.wait(
            lambda m: m.get_type() == "COMMAND_ACK" and m.command == cmd, timeout, f"ACK {cmd}"
        )


# ---- 1. serial ground endpoint over a pseudo-terminal ----------------------------------------
def _pty_read(master: int, mav, timeout: float) -> list:
    if not select.select([master], [], [], timeout)[0]:
        return []
    try:
        data = os.read(master, 4096)
    except OSError:  # EIO: the slave side is not open (yet / any more)
        return []
    return [m for m in (mav.parse_buffer(data) or ()) if m.get_type() != "BAD_DATA"]


def test_serial_ground_endpoint_over_a_pty(procs: Procs, tmp_path: Path) -> None:
    master, slave = os.openpty()
    try:
        tty.setraw(slave)  # pyserial sets raw mode too; no echo before it has opened the port
        slave_name = os.ttyname(slave)
        sim_port = free_udp_port()
        ap = procs.start(
            autopilot_command(sim_port, tmp_path, f"{slave_name},57600"), name="ap-serial"
        )
        sim = procs.start(
            sim_command(sim_port, "--speedup", "1", "--seed", "3", "--sysid", str(SYSID)),
            name="sim-serial",
        )
        mav = ML.MAVLink(None, 255, 190)
        mav.robust_parsing = True
        got: dict[str, list] = {}
        sent = False
        end = time.monotonic() + STARTUP_S
        while not ("COMMAND_ACK" in got and "AUTOPILOT_VERSION" in got):
            left = end - time.monotonic()
            assert left > 0, f"timed out; got {sorted(got)}; ap={ap.stderr()[-2000:]!r}"
            for m in _pty_read(master, mav, min(left, 0.1)):
                if m.get_srcSystem() != SYSID:
                    continue
                kind = m.get_type()
                got.setdefault(kind, []).append(m)
                if kind == "HEARTBEAT" and not sent:
                    req = mav.command_long_encode(SYSID, 1, 512, 0, 148, 0, 0, 0, 0, 0, 0)
                    os.write(master, req.pack(mav))
                    sent = True
        hb = got["HEARTBEAT"][0]
        assert hb.type == ML.MAV_TYPE_QUADROTOR and hb.get_srcComponent() == 1
        acks = [a for a in got["COMMAND_ACK"] if a.command == 512]
        assert [a.result for a in acks] == [ACCEPTED]
        assert acks[0].target_system == 255 and acks[0].target_component == 190
        (ver,) = got["AUTOPILOT_VERSION"]
        assert ver.capabilities & ML.MAV_PROTOCOL_CAPABILITY_MAVLINK2
        assert all(m.get_msgbuf()[0] == 0xFD for ms in got.values() for m in ms)  # MAVLink 2
        _alive(ap, sim)
    finally:
        procs.kill_all()  # before the pty goes away under the service
        os.close(master)
        os.close(slave)


# ---- 2. garbage at both ports ---------------------------------------------------------------
N_GARBAGE = 10_000
BIG = 60_000


def _garbage(rng: random.Random, i: int, valid: bytes, v1: bytes, wrong: bytes) -> bytes:
    k = i % 6
    if k == 0:
        return rng.randbytes(rng.randint(1, 300))  # random bytes
    if k == 1:
        return valid[: rng.randint(1, len(valid) - 1)]  # truncated valid frame
    if k == 2:
        b = bytearray(valid)
        b[-1 - rng.randint(0, 1)] ^= 1 << rng.randint(0, 7)  # one CRC byte flipped
        return bytes(b)
    if k == 3:
        return v1  # a valid MAVLink 1 frame
    if k == 4:
        if i % 60 == 4:
            return rng.randbytes(BIG)  # 60 kB datagram
        return b"\xfd" + rng.randbytes(rng.randint(1, 60))  # a v2 magic, then junk
    return wrong  # a valid MAVLink 2 frame for system 42


def _stat(body: str, key: str) -> int:
    m = re.search(rf"\b{key}=(\d+)", body)
    assert m is not None, (key, body)
    return int(m.group(1))


def test_garbage_at_both_ports_vehicle_still_flies_and_serves(procs: Procs, tmp_path: Path) -> None:
    gcs = Gcs()
    ground_q = free_udp_port()
    sim_port = free_udp_port()
    try:
        ap = procs.start(
            autopilot_command(sim_port, tmp_path, f"udpout:127.0.0.1:{gcs.port}",
                              f"udpin:127.0.0.1:{ground_q}"),
            name="ap-garbage",
        )  # fmt: skip
        sim = procs.start(
            sim_command(sim_port, "--speedup", "1", "--seed", "5", "--sysid", str(SYSID)),
            name="sim-garbage",
        )
        ss = gcs.wait(
            lambda m: m.get_type() == "SYS_STATUS" and m.onboard_control_sensors_health & GYRO,
            STARTUP_S, "SYS_STATUS with the sim attached",
        )  # fmt: skip
        t0_ms = gcs.wait(lambda m: m.get_type() == "ATTITUDE", 10, "ATTITUDE").time_boot_ms

        # frames that would arm the vehicle (force code) if they were taken
        mav = ML.MAVLink(None, 255, 190)
        arm = ML.MAVLink_command_long_message(SYSID, 1, 400, 0, 1, 21196, 0, 0, 0, 0, 0)
        valid = bytes(arm.pack(mav))
        v1 = bytes(arm.pack(mav, force_mavlink1=True))
        wrong = bytes(ML.MAVLink_command_long_message(42, 1, 400, 0, 1, 21196, 0, 0, 0, 0, 0)
                      .pack(mav))  # fmt: skip
        assert v1[0] == 0xFE and valid[0] == wrong[0] == 0xFD
        rng = random.Random(20261213)
        targets = [("127.0.0.1", ground_q), ("127.0.0.1", sim_port)]
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(("127.0.0.1", 0))
            for i in range(N_GARBAGE):  # bounded in count; how fast it goes out is no matter
                data = _garbage(rng, i, valid, v1, wrong)
                for t in targets:
                    with contextlib.suppress(OSError):  # ICMP refusals, full buffers
                        s.sendto(data, t)
        _alive(ap, sim)

        # nothing armed it, and it recovers: heartbeats, sim attached, clock advancing
        msgs = [gcs.wait(lambda m: m.get_type() == "HEARTBEAT", 15, "a heartbeat after it")]
        msgs += gcs.collect(0.5)
        assert not any(m.get_type() == "COMMAND_ACK" and m.command == 400 for m in msgs)
        hbs = [m for m in msgs if m.get_type() == "HEARTBEAT"]
        assert hbs and not any(m.base_mode & ARMED for m in hbs)
        ss = gcs.wait(
            lambda m: m.get_type() == "SYS_STATUS" and m.onboard_control_sensors_health & GYRO,
            15, "SYS_STATUS with the sim attached after the garbage",
        )  # fmt: skip
        t1_ms = gcs.wait(lambda m: m.get_type() == "ATTITUDE", 10, "ATTITUDE").time_boot_ms
        t2_ms = gcs.wait(
            lambda m: m.get_type() == "ATTITUDE" and m.time_boot_ms > t1_ms + 200, 10,
            "ATTITUDE 0.2 s later",
        ).time_boot_ms  # fmt: skip
        assert t0_ms < t1_ms < t2_ms
        assert ss.onboard_control_sensors_present & GYRO

        # parameters served on both ground endpoints
        gcs.mav.param_request_read_send(SYSID, 1, b"ANGLE_MAX", -1)
        pv = gcs.wait(lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == "ANGLE_MAX", 10,
                      "PARAM_VALUE on the udpout endpoint")  # fmt: skip
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as q:
            q.bind(("127.0.0.1", 0))
            qmav = ML.MAVLink(None, 250, 190)
            req = qmav.param_request_read_encode(SYSID, 1, b"ANGLE_MAX", -1)
            q.sendto(req.pack(qmav), ("127.0.0.1", ground_q))
            end = time.monotonic() + 10.0
            answer = None
            while answer is None and (left := end - time.monotonic()) > 0:
                if not select.select([q], [], [], min(left, 0.1))[0]:
                    continue
                data = q.recv(65535)
                for m in qmav.parse_buffer(data) or ():
                    if m.get_type() == "PARAM_VALUE" and m.param_id == "ANGLE_MAX":
                        answer = m
            assert answer is not None, "no PARAM_VALUE on the udpin endpoint"
            assert answer.param_value == pv.param_value

        # arming works (pilot input with throttle low first; the estimator may still settle)
        gcs.collect(0.3, rc=RC_IDLE)
        end = time.monotonic() + 30.0
        while (ack := gcs.command(400, 1)).result != ACCEPTED and time.monotonic() < end:
            gcs.collect(0.2, rc=RC_IDLE)
        assert ack.result == ACCEPTED
        gcs.wait(lambda m: m.get_type() == "HEARTBEAT" and m.base_mode & ARMED, 15, "armed")
        assert gcs.command(400, 0, 21196).result == ACCEPTED
        _alive(ap, sim)

        # the counters saw the garbage (printed on a clean exit with -v)
        os.kill(ap.pid, signal.SIGTERM)
        assert ap.wait(timeout=10) == 0
        stats = {url: body for url, body in re.findall(r"^(\S+): LinkStats\((.*)\)$",
                                                       ap.stderr(), re.M)}  # fmt: skip
        ground = stats[f"udpin:127.0.0.1:{ground_q}"]
        simlink = stats[f"udpin:127.0.0.1:{sim_port}"]
        assert _stat(ground, "bad") > 0 and _stat(ground, "wrong_target") > 0
        assert _stat(simlink, "bad") > 0
    finally:
        gcs.close()


# ---- 3. determinism over the real processes -------------------------------------------------
def test_same_seed_same_truth_at_speedup_max_and_1_with_the_real_autopilot(
    procs: Procs, tmp_path: Path, cpu_hog: list[Proc]
) -> None:
    """The real autopilot, every core loaded by another process: the lockstep at 1x waits for
    each answer, so the truth is the max run's (the vehicle is disarmed here: pilot input over
    the ground link would arrive at wall-clock moments; tests/sitl/test_sim_server.py flies a
    sample-dependent control law through the same lockstep)."""
    runs = {}
    for mode in ("max", "1"):  # start both pairs: their start-ups overlap
        port = free_udp_port()
        state = tmp_path / f"state-{mode}"
        state.mkdir()
        rec = tmp_path / f"truth-{mode}.csv"
        procs.start(autopilot_command(port, state, "udpout:127.0.0.1:9"), name=f"ap-{mode}")
        flags = ("--speedup", mode, "--duration", "1.0", "--seed", "11", "--sysid", str(SYSID),
                 "--wind", "2", "--gust", "1", "--start-ned", "0,0,-10", "--record", str(rec))  # fmt: skip
        runs[mode] = (procs.start(sim_command(port, *flags), name=f"sim-{mode}"), rec)
    for p, _rec in runs.values():
        try:
            rc = p.wait(timeout=STARTUP_S)
        except subprocess.TimeoutExpired:
            raise AssertionError(f"sim did not finish: {p.stdout()!r} {p.stderr()!r}") from None
        assert rc == 0, p.stderr()
        assert p.summary()["steps"] == "400"
    a = runs["max"][1].read_text().splitlines()
    b = runs["1"][1].read_text().splitlines()
    assert len(a) == 402  # header + t = 0 + 400 steps
    for i, (la, lb) in enumerate(zip(a, b, strict=True)):
        assert la == lb, f"line {i}: {la!r} != {lb!r}"
