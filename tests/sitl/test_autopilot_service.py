"""The vehicle process over real sockets: ``python -m autopilot.service`` with a lockstep fake
sim (a real :class:`sim.world.Simulation` in a thread) and pymavlink as the GCS.

Plus the pure parts (scheduler, pilot mapping, param and command servers) without sockets.
Every wait is bounded; every process is killed by PID in teardown.
"""

from __future__ import annotations

import itertools
import math
import os
import random
import signal
import socket
import statistics
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

import protocol.link  # noqa: F401
from autopilot.params import make_registry
from autopilot.service import scheduler as sch
from autopilot.service.command_server import ACCEPTED, DENIED, UNSUPPORTED, CommandServer
from autopilot.service.param_server import ParamServer, f32, from_wire
from autopilot.service.param_store import load_state
from autopilot.service.pilot import PilotMapper
from autopilot.vehicle import Vehicle
from protocol.hil import (
    CMD_SIM_PUSH,
)
from tests.sitl._fake_sim import FakeSim
from tests.sitl.conftest import Nth, VehicleWindow, free_udp_port, rig_fixture, wait_until

ROOT = Path(__file__).resolve().parents[2]
SYSID = 1
WAIT_S = 15.0  # bound of a wait for something the vehicle sends every second or less often
RC_IDLE = [1500, 1500, 1000, 1500, 1000, 0, 0, 0]
RESULTS: dict[str, float] = {}


# ---------------------------------------------------------------------------- pure parts
def test_scheduler_defaults_intervals_and_streams() -> None:
    s = sch.Scheduler()
    counts: dict[int, int] = {}
    for t in range(0, 2_000_000, 2500):  # 2 s at 400 Hz
        for m in s.due(t):
            counts[m] = counts.get(m, 0) + 1
    assert counts[sch.HEARTBEAT] == 2 and counts[sch.ATTITUDE] == 40
    assert counts[sch.SYS_STATUS] == 4 and counts[sch.VFR_HUD] == 8
    assert s.set_interval(sch.ATTITUDE, 500_000, 2_000_000)
    assert not s.set_interval(9999, 1000) and not s.set_interval(sch.ATTITUDE, math.nan)
    n = sum(sch.ATTITUDE in s.due(t) for t in range(2_000_000, 4_000_000, 2500))
    assert n == 4
    assert s.set_interval(sch.ATTITUDE, -1) and s.get_interval(sch.ATTITUDE) == -1
    assert not any(sch.ATTITUDE in s.due(t) for t in range(4_000_000, 5_000_000, 2500))
    assert s.set_interval(sch.ATTITUDE, 0) and s.get_interval(sch.ATTITUDE) == 50_000
    assert s.set_stream(6, 1.0, True) and s.get_interval(sch.GLOBAL_POSITION_INT) == 1_000_000
    assert s.set_stream(0, 0, False) and s.get_interval(sch.VFR_HUD) == -1
    assert s.get_interval(sch.HEARTBEAT) == 1_000_000  # not part of any stream


def test_pilot_mapping_rc_override_and_manual_control() -> None:
    p = PilotMapper()
    assert not p.input.present
    p.rc_override([2000, 1000, 1500, 1750, 1800], 123)
    i = p.input
    assert (i.roll, i.pitch, i.throttle, i.yaw, i.mode_pwm_us) == (1.0, -1.0, 0.5, 0.5, 1800)
    assert i.present and i.time_us == 123
    p.rc_override([65535, 65535, 2500, 65535, 65535], 200)  # 2500 µs refused, rest unchanged
    assert p.rejected == 1 and i.throttle == 0.5 and i.roll == 1.0
    p.rc_override([0, 0, 0, 0, 65535], 300)  # release all sticks
    assert not p.input.present
    p.manual_control(500, -1000, 1000, 32767, 400)
    assert (i.pitch, i.roll, i.throttle) == (-0.5, -1.0, 1.0) and i.present


def test_param_server_set_read_list() -> None:
    reg = make_registry()
    saved: list[tuple[str, float]] = []
    ps = ParamServer(reg, lambda name, value: saved.append((name, value)))
    assert from_wire(f32(0.15)) == 0.15
    msg, reason = ps.set(b"ANGLE_MAX\x00", f32(35.5))
    assert reason == "" and msg.param_value == 35.5 and saved == [("ANGLE_MAX", 35.5)]
    msg, reason = ps.set("ANGLE_MAX", math.nan)
    assert "NaN" in reason and msg.param_value == 35.5
    msg, reason = ps.set("PILOT_THR_DZ", f32(0.4))  # the max, as float32
    assert reason == "" and reg["PILOT_THR_DZ"] == 0.4
    assert ps.set("NO_SUCH", 1.0)[0] is None
    assert ps.request_read("", 0).param_index == 0
    assert ps.request_read("ANGLE_MAX", -1).param_index == reg.index("ANGLE_MAX")
    ps.request_list("a")
    ps.request_list("b")
    got = []
    while ps.pending():
        batch = ps.pump(8)
        assert len(batch) <= 8
        got += batch
    assert len(got) == 2 * len(reg)
    assert sorted(m.param_index for k, m in got if k == "a") == list(range(len(reg)))


def test_command_server_results_and_retry() -> None:
    v = Vehicle(make_registry())
    relayed = []
    cs = CommandServer(
        v, sch.Scheduler(), lambda m: None, lambda: True, lambda c, p: relayed.append(c)
    )
    nan = math.nan
    assert cs.handle((1, 1), 176, [1, 2, nan, nan, nan, nan, nan])[0] == ACCEPTED and v.mode == 2
    assert cs.handle((1, 1), 176, [1, 6, 0, 0, 0, 0, 0])[0] == DENIED
    assert cs.handle((1, 1), 42424, [0] * 7)[0] == UNSUPPORTED
    assert cs.handle((1, 1), 22, [0] * 7)[0] == DENIED
    assert cs.handle((1, 1), CMD_SIM_PUSH, [1] * 7)[0] == ACCEPTED
    assert cs.handle((1, 1), CMD_SIM_PUSH, [1] * 7, confirmation=1)[0] == ACCEPTED
    assert relayed == [CMD_SIM_PUSH]
    assert cs.handle((1, 1), 400, [1, 0, 0, 0, 0, 0, 0])[0] != ACCEPTED  # no sensors: refused
    assert any(e.text.startswith("PreArm") for e in v.pop_events())


# ---------------------------------------------------------------------------- the rig
class Rig:
    def __init__(self, state_dir: Path, logdir: Path, sim: bool = True) -> None:
        self.sim_port = free_udp_port()
        self.gcs = mavutil.mavlink_connection(
            "udpin:127.0.0.1:0", source_system=255, source_component=190, dialect="ardupilotmega"
        )
        self.gcs.mav.WIRE_PROTOCOL_VERSION = "2.0"
        self.gcs_port = self.gcs.port.getsockname()[1]
        self.gcs2 = mavutil.mavlink_connection(  # a second ground endpoint (an API script)
            "udpin:127.0.0.1:0", source_system=254, source_component=191, dialect="ardupilotmega"
        )
        self.gcs2.mav.WIRE_PROTOCOL_VERSION = "2.0"
        gcs2_port = self.gcs2.port.getsockname()[1]
        cmd = [
            sys.executable, "-m", "autopilot.service", "--sim", f"udpin:127.0.0.1:{self.sim_port}",
            "--out", f"udpout:127.0.0.1:{self.gcs_port}", "--state-dir", str(state_dir),
            "--sysid", str(SYSID), "-v", "--out", f"udpout:127.0.0.1:{gcs2_port}",
        ]  # fmt: skip
        self.err = open(logdir / f"service-{self.sim_port}.err", "wb")  # noqa: SIM115
        env = {**os.environ, "PYTHONPATH": str(ROOT)}
        self.proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=self.err, stderr=self.err)
        self.fake: FakeSim | None = None
        self.closed = False
        self.texts: list[str] = []
        try:  # a failed start must not leave the service (or the fake sim) running
            if sim:
                self.fake = FakeSim(self.sim_port).start()
            self.wait(lambda m: m.get_type() == "HEARTBEAT", 30)
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        if self.proc.poll() is None:
            os.kill(self.proc.pid, signal.SIGKILL)
        self.proc.wait(timeout=10)
        if self.fake is not None:
            self.fake.stop()
        self.gcs.close()
        self.gcs2.close()
        self.err.close()

    # --- receive
    def recv(self, timeout: float):
        m = self.gcs.recv_match(blocking=True, timeout=timeout)
        if m is not None and m.get_type() == "STATUSTEXT":
            self.texts.append(m.text)
        return m

    def wait(self, pred, timeout: float, what: str = ""):
        end = time.monotonic() + timeout
        while (left := end - time.monotonic()) > 0:
            m = self.recv(min(left, 0.1))
            if m is not None and m.get_srcSystem() == SYSID and pred(m):
                return m
        raise AssertionError(f"timed out ({timeout} s) waiting for {what}")

    def collect(
        self,
        seconds: float,
        kind: str | None = None,
        rc: list[int] | None = None,
        stop=None,
    ) -> list:
        """Receive for ``seconds`` of wall time (RC override resent at 20 Hz), or until
        ``stop(m)`` (then the messages up to it; failing after ``seconds``)."""
        out, end, next_rc = [], time.monotonic() + seconds, 0.0
        while (now := time.monotonic()) < end:
            if rc is not None and now >= next_rc:
                self.rc(rc)
                next_rc = now + 0.05
            m = self.recv(0.02)
            if m is None or m.get_srcSystem() != SYSID:
                continue
            if kind is None or m.get_type() == kind:
                out.append(m)
            if stop is not None and stop(m):
                return out
        if stop is not None:
            raise AssertionError(f"timed out after {seconds} s")
        return out

    def collect_vehicle(self, seconds: float, kind: str | None = None, rc=None) -> list:
        """What the vehicle sends in ``seconds`` of its own clock (see
        :class:`tests.sitl.conftest.VehicleWindow`), however slowly the machine runs it."""
        return self.collect(WAIT_S + 4 * seconds, kind, rc, VehicleWindow(seconds).done)

    def heartbeat(self):
        return self.wait(lambda m: m.get_type() == "HEARTBEAT", WAIT_S, "heartbeat")

    # --- send
    def rc(self, chans: list[int]) -> None:
        self.gcs.mav.rc_channels_override_send(SYSID, 1, *chans)

    def command(self, cmd: int, *params: float, confirmation: int = 0, timeout: float = 10.0):
        p = [*params, *([0.0] * (7 - len(params)))]
        self.gcs.mav.command_long_send(SYSID, 1, cmd, confirmation, *p)
        return self.wait(
            lambda m: m.get_type() == "COMMAND_ACK" and m.command == cmd, timeout, f"ACK {cmd}"
        )


rig = rig_fixture(Rig)  # module-scoped, closed at teardown; ``state_dir`` from conftest


# ---------------------------------------------------------------------------- over sockets
def test_heartbeat_identity_and_mode(rig: Rig) -> None:
    hb = rig.heartbeat()
    assert hb.get_srcComponent() == 1
    assert hb.type == mavlink.MAV_TYPE_QUADROTOR
    assert hb.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert hb.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.custom_mode == 0 and hb.system_status == mavlink.MAV_STATE_STANDBY


def test_arm_refused_with_prearm_text_then_accepted(rig: Rig) -> None:
    rig.texts.clear()
    ack = rig.command(400, 1)  # no pilot input yet
    assert ack.result == mavlink.MAV_RESULT_FAILED
    assert any(t.startswith("PreArm: ") for t in rig.texts), rig.texts  # sent before the ACK
    rig.collect(0.3, rc=RC_IDLE)
    end = time.monotonic() + 30
    while (ack := rig.command(400, 1)).result != ACCEPTED and time.monotonic() < end:
        rig.collect(0.2, rc=RC_IDLE)  # estimator still calibrating (on the vehicle clock)
    assert ack.result == ACCEPTED
    armed = rig.wait(lambda m: m.get_type() == "HEARTBEAT" and m.base_mode & 128, WAIT_S, "armed")
    assert armed
    assert rig.command(400, 0).result == ACCEPTED
    rig.wait(lambda m: m.get_type() == "HEARTBEAT" and not m.base_mode & 128, WAIT_S, "disarmed")


@pytest.mark.parametrize("code", [21196, 2989])
def test_arm_by_force_codes(rig: Rig, code: int) -> None:
    rig.rc([0] * 8)  # release the sticks: a normal arm is refused
    rig.collect(0.1)
    assert rig.command(400, 1).result != ACCEPTED
    assert rig.command(400, 1, code).result == ACCEPTED
    assert rig.command(400, 0, 21196).result == ACCEPTED


def test_mode_changes_reflected_in_heartbeat(rig: Rig) -> None:
    nan = math.nan
    assert rig.command(176, 1, 2, nan, nan, nan, nan, nan).result == ACCEPTED
    rig.wait(lambda m: m.get_type() == "HEARTBEAT" and m.custom_mode == 2, WAIT_S, "ALT_HOLD")
    rig.gcs.mav.set_mode_send(SYSID, 1, 1)
    ack = rig.wait(lambda m: m.get_type() == "COMMAND_ACK" and m.command == 11, 10, "SET_MODE")
    assert ack.result == ACCEPTED
    rig.wait(lambda m: m.get_type() == "HEARTBEAT" and m.custom_mode == 1, WAIT_S, "ACRO")
    assert rig.command(176, 1, 7).result == DENIED  # CIRCLE: not available
    assert rig.command(176, 1, 3).result == DENIED  # AUTO: refused, there is no mission
    assert rig.command(176, 1, 0).result == ACCEPTED


def test_commands_one_ack_each_unsupported_retry_and_version(rig: Rig) -> None:
    fake = rig.fake
    assert fake is not None
    n0 = len(fake.relayed)
    sent = [(42424, 0), (22, 0), (CMD_SIM_PUSH, 0), (CMD_SIM_PUSH, 1), (512, 0)]
    for cmd, conf in sent:
        p = [148.0] if cmd == 512 else [0.0, 0.0, 0.0, 0.1]
        rig.gcs.mav.command_long_send(SYSID, 1, cmd, conf, *p, *([0.0] * (7 - len(p))))
    msgs = rig.collect(10.0, stop=Nth("COMMAND_ACK", len(sent)))  # the version comes first
    msgs += rig.collect(0.3)  # anything more (a second ACK, a second version) would show here
    wait_until(lambda: len(fake.relayed) > n0, "the push relayed to the sim", 10.0)
    acks = [m for m in msgs if m.get_type() == "COMMAND_ACK"]
    by_cmd = {c: [a.result for a in acks if a.command == c] for c, _ in sent}
    assert by_cmd[42424] == [UNSUPPORTED]
    assert by_cmd[22] == [DENIED]
    assert by_cmd[CMD_SIM_PUSH] == [ACCEPTED, ACCEPTED]  # the retry is ACKed again…
    assert len(fake.relayed) - n0 == 1  # …but relayed once
    assert by_cmd[512] == [ACCEPTED]
    assert all(a.target_system == 255 and a.target_component == 190 for a in acks)
    ver = [m for m in msgs if m.get_type() == "AUTOPILOT_VERSION"]
    assert len(ver) == 1
    caps = ver[0].capabilities
    for bit in ("MAVLINK2", "MISSION_INT", "COMMAND_INT", "PARAM_ENCODE_C_CAST"):
        assert caps & getattr(mavlink, f"MAV_PROTOCOL_CAPABILITY_{bit}"), bit
    # COMMAND_INT gets its ACK too
    rig.gcs.mav.command_int_send(SYSID, 1, 0, 520, 0, 0, 0, 0, 0, 0, 0, 0, 0)
    rig.wait(lambda m: m.get_type() == "COMMAND_ACK" and m.command == 520, 10, "ACK 520")
    rtts = []
    for _ in range(30):
        t0 = time.perf_counter()
        rig.command(42424)
        rtts.append(time.perf_counter() - t0)
    RESULTS["ack_rtt_median_ms"] = statistics.median(rtts) * 1e3
    print(f"COMMAND_ACK round trip median {RESULTS['ack_rtt_median_ms']:.2f} ms")


def test_default_telemetry_and_prearm_bit(rig: Rig) -> None:
    msgs = rig.collect_vehicle(2.1, rc=RC_IDLE)  # the 1 Hz messages twice
    kinds = {m.get_type() for m in msgs}
    for k in ("HEARTBEAT", "SYS_STATUS", "ATTITUDE", "ATTITUDE_TARGET", "GLOBAL_POSITION_INT",
              "LOCAL_POSITION_NED", "VFR_HUD", "SERVO_OUTPUT_RAW", "RC_CHANNELS",
              "BATTERY_STATUS", "EXTENDED_SYS_STATE", "GPS_RAW_INT", "EKF_STATUS_REPORT"):  # fmt: skip
        assert k in kinds, k
    last = {m.get_type(): m for m in msgs}
    assert abs(last["GLOBAL_POSITION_INT"].lat - 47e7) < 1e4  # from the sim's HIL_GPS
    gps = last["GPS_RAW_INT"]
    assert gps.fix_type == 3 and gps.satellites_visible == 10 and abs(gps.lat - 47e7) < 1e4
    assert last["EKF_STATUS_REPORT"].flags & mavlink.EKF_POS_HORIZ_ABS  # fused: a position
    assert last["SERVO_OUTPUT_RAW"].servo1_raw == 1100  # disarmed
    assert last["RC_CHANNELS"].chan3_raw == 1000 and last["RC_CHANNELS"].chan1_raw == 1500
    assert 15.0 < last["BATTERY_STATUS"].voltages[0] / 1000 < 17.5
    assert last["EXTENDED_SYS_STATE"].landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND
    ss = last["SYS_STATUS"]
    assert ss.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_PREARM_CHECK
    assert ss.onboard_control_sensors_present & mavlink.MAV_SYS_STATUS_PREARM_CHECK
    assert 15000 < ss.voltage_battery < 17500
    rig.gcs.mav.command_long_send(SYSID, 1, 512, 0, 242, 0, 0, 0, 0, 0, 0)
    ack = rig.collect(10.0, stop=lambda m: m.get_type() == "COMMAND_ACK" and m.command == 512)
    got = {m.get_type(): m for m in ack}  # HOME_POSITION goes out before its ACK
    assert got["COMMAND_ACK"].result == ACCEPTED
    assert abs(got["HOME_POSITION"].latitude - 47e7) < 1e4


def test_two_ground_endpoints_replies_go_to_the_sender(rig: Rig) -> None:
    g2 = rig.gcs2
    while g2.recv_match(blocking=False) is not None:  # drain what queued up
        pass
    assert g2.recv_match(type="HEARTBEAT", blocking=True, timeout=WAIT_S) is not None
    g2.mav.command_long_send(SYSID, 1, 42425, 0, 0, 0, 0, 0, 0, 0, 0)
    ack = g2.recv_match(type="COMMAND_ACK", blocking=True, timeout=10)
    assert ack is not None and ack.command == 42425 and ack.result == UNSUPPORTED
    assert ack.target_system == 254 and ack.target_component == 191
    msgs = rig.collect(0.5)
    assert not any(m.get_type() == "COMMAND_ACK" and m.command == 42425 for m in msgs)


def test_request_data_stream_sets_a_group(rig: Rig) -> None:
    """Rates counted on the vehicle's clock: after a barrier (a command's ACK, which comes after
    the stream request was served on the same link), a window of vehicle time."""
    rig.gcs.mav.request_data_stream_send(SYSID, 1, mavlink.MAV_DATA_STREAM_EXTRA2, 1, 1)
    assert rig.command(42424).result == UNSUPPORTED  # barrier
    n = len(rig.collect_vehicle(3.0, "VFR_HUD"))  # 4 Hz by default, now 1 Hz
    assert 2 <= n <= 4, n
    rig.gcs.mav.request_data_stream_send(SYSID, 1, mavlink.MAV_DATA_STREAM_EXTRA2, 0, 0)
    assert rig.command(42424).result == UNSUPPORTED
    assert not rig.collect_vehicle(1.5, "VFR_HUD")
    assert rig.command(511, 74, 0).result == ACCEPTED  # back to the default
    assert 11 <= len(rig.collect_vehicle(3.0, "VFR_HUD")) <= 13


def _spacing_ms(msgs: list) -> list[int]:
    return [b.time_boot_ms - a.time_boot_ms for a, b in itertools.pairwise(msgs)]


def test_set_message_interval_changes_a_rate(rig: Rig) -> None:
    """Stamped messages: the interval is read off ``time_boot_ms`` itself."""
    before = rig.collect(WAIT_S, "ATTITUDE", stop=Nth("ATTITUDE", 8))
    assert set(_spacing_ms(before)) == {50}  # 20 Hz by default
    assert rig.command(511, 30, 500_000).result == ACCEPTED  # 2 Hz
    after = rig.collect(WAIT_S, "ATTITUDE", stop=Nth("ATTITUDE", 4))
    assert set(_spacing_ms(after)[1:]) == {500}, _spacing_ms(after)  # the first may be shorter
    assert rig.command(511, 30, 0).result == ACCEPTED  # back to the default
    assert rig.command(511, 9999, 1000).result == DENIED
    # SYSTEM_TIME: off by default, streamed when asked (10 Hz here), on the vehicle clock
    assert rig.command(511, 2, 100_000).result == ACCEPTED
    st = rig.collect(WAIT_S, "SYSTEM_TIME", stop=Nth("SYSTEM_TIME", 4))
    assert set(_spacing_ms(st)[1:]) == {100} and st[0].time_unix_usec == 0
    assert rig.command(511, 2, -1).result == ACCEPTED


def test_full_param_download(rig: Rig) -> None:
    n = len(make_registry())
    rig.collect(0.05)
    t0 = time.perf_counter()
    rig.gcs.mav.param_request_list_send(SYSID, 1)
    seen: dict[int, str] = {}
    end = time.monotonic() + 20
    while len(seen) < n and time.monotonic() < end:
        m = rig.recv(0.1)
        if m is not None and m.get_type() == "PARAM_VALUE":
            assert m.param_count == n and m.param_type == mavlink.MAV_PARAM_TYPE_REAL32
            seen[m.param_index] = m.param_id
    RESULTS["param_download_ms"] = (time.perf_counter() - t0) * 1e3
    print(f"full param download ({n}) {RESULTS['param_download_ms']:.1f} ms")
    assert sorted(seen) == list(range(n))
    assert [seen[i] for i in range(n)] == list(make_registry().names())
    rig.gcs.mav.param_request_read_send(SYSID, 1, b"ANGLE_MAX", -1)
    m = rig.wait(lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == "ANGLE_MAX", 10)
    rig.gcs.mav.param_request_read_send(SYSID, 1, b"", m.param_index)
    rig.wait(lambda x: x.get_type() == "PARAM_VALUE" and x.param_index == m.param_index, 10)


def _param_set(rig: Rig, name: str, value: float):
    rig.gcs.mav.param_set_send(SYSID, 1, name.encode(), value, mavlink.MAV_PARAM_TYPE_REAL32)
    return rig.wait(lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == name, 10, name)


def test_param_set_accepted_refused_and_persisted(rig: Rig, state_dir: Path) -> None:
    assert _param_set(rig, "ANGLE_MAX", 35.0).param_value == 35.0
    reg = make_registry()  # the echo came: the value is on disk already (.parm + journal)
    assert load_state(state_dir / f"params-{SYSID}.parm", reg)[0] == [] and reg["ANGLE_MAX"] == 35
    rig.texts.clear()
    assert _param_set(rig, "ANGLE_MAX", math.nan).param_value == 35.0
    assert _param_set(rig, "ANGLE_MAX", 500.0).param_value == 35.0
    rig.collect(0.3)
    assert any("NaN" in t for t in rig.texts) and any("out of range" in t for t in rig.texts)
    parm = state_dir / f"params-{SYSID}.parm"

    def saved() -> bool:  # the journal compacted into the .parm once the sets pause
        return parm.exists() and any(
            line.split() == ["ANGLE_MAX", "35"] for line in parm.read_text().splitlines()
        )

    deadline = time.monotonic() + 10.0
    while not saved() and time.monotonic() < deadline:
        rig.collect(0.1)
    assert saved(), parm.read_text() if parm.exists() else "no parameter file"


def test_rc_override_throttle_climbs_in_alt_hold(rig: Rig) -> None:
    fake = rig.fake
    assert fake is not None
    assert rig.command(176, 1, 2).result == ACCEPTED
    rig.collect(0.3, rc=RC_IDLE)
    assert rig.command(400, 1).result == ACCEPTED
    rig.collect_vehicle(1.2, rc=RC_IDLE)  # ARMING_DELAY_S
    z0 = fake.truth().z_m
    rig.collect_vehicle(2.5, rc=[1500, 1500, 1900, 1500, 1000, 0, 0, 0])
    climbed = z0 - fake.truth().z_m
    assert climbed > 1.0, climbed
    rig.command(400, 0, 21196)
    assert rig.command(176, 1, 0).result == ACCEPTED


def test_sim_stopped_statustext_and_heartbeats_continue(rig: Rig) -> None:
    fake = rig.fake
    assert fake is not None
    fake.pause()
    try:
        rig.wait(lambda m: m.get_type() == "STATUSTEXT" and "Sim link lost" in m.text, 10, "lost")
        msgs = rig.collect(WAIT_S, stop=Nth("HEARTBEAT", 2))  # 1 Hz of wall time now
        ss = [m for m in msgs if m.get_type() == "SYS_STATUS"]
        assert ss and not ss[-1].onboard_control_sensors_health & 1  # gyro health cleared
        assert rig.command(42424).result == UNSUPPORTED  # still served
        assert rig.command(CMD_SIM_PUSH).result == DENIED  # no sim attached
    finally:
        fake.resume()
    back = rig.wait(lambda m: m.get_type() == "STATUSTEXT" and "Sim link back" in m.text, 10,
                    "back")  # fmt: skip
    gap_s = float(back.text.split("after ")[1].split(" s:")[0])  # the pair's end says how long
    assert gap_s > 0.5, back.text


def test_garbage_at_both_ports_still_serving(rig: Rig) -> None:
    fake = rig.fake
    assert fake is not None
    rig.collect(0.2)
    service_addr = next(iter(rig.gcs.clients))  # where the service's ground link sends from
    targets = [("127.0.0.1", rig.sim_port), service_addr]
    rng = random.Random(1)
    mav = mavlink.MAVLink(None, 255, 190)
    good = mavlink.MAVLink_command_long_message(SYSID, 1, 400, 0, 1, 21196, 0, 0, 0, 0, 0)
    wrong = mavlink.MAVLink_command_long_message(42, 1, 400, 0, 1, 21196, 0, 0, 0, 0, 0)
    buf = bytearray(good.pack(mav))
    kinds = []
    for i in range(2000):
        k = i % 6
        if k == 0:
            data = bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 300)))
        elif k == 1:
            data = bytes(buf[: rng.randint(1, len(buf) - 1)])  # truncated
        elif k == 2:
            b = bytearray(buf)
            b[-1] ^= 0xFF  # bad CRC
            data = bytes(b)
        elif k == 3:
            data = bytes(good.pack(mav, force_mavlink1=True))  # MAVLink 1
        elif k == 4:
            data = (
                bytes(60000)
                if i % 60 == 4
                else b"\xfd" + bytes(rng.getrandbits(8) for _ in range(40))
            )
        else:
            data = bytes(wrong.pack(mav))  # valid, addressed to system 42
        kinds.append(k)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            for t in targets:
                s.sendto(data, t)
    steps0 = fake.steps
    msgs = rig.collect(0.5)
    assert rig.proc.poll() is None
    rig.heartbeat()
    assert rig.command(42424).result == UNSUPPORTED
    msgs += rig.collect(0.2)
    assert not any(m.get_type() == "COMMAND_ACK" and m.command == 400 for m in msgs)
    wait_until(lambda: fake.steps > steps0 + 50, "the sim still answered", 20.0)
    hb = rig.heartbeat()
    assert not hb.base_mode & 128  # nothing armed it


def test_param_survives_restart_and_bad_lines_reported(rig: Rig, state_dir: Path) -> None:
    rig.close()
    parm = state_dir / f"params-{SYSID}.parm"
    parm.write_text(parm.read_text() + "THIS LINE IS BAD\nNOT_A_PARAM 3\n")
    r2 = Rig(state_dir, state_dir, sim=False)
    try:
        r2.rc(RC_IDLE)
        r2.gcs.mav.param_request_read_send(SYSID, 1, b"ANGLE_MAX", -1)
        m = r2.wait(lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == "ANGLE_MAX", 10)
        assert m.param_value == 35.0
        r2.collect(0.2)
        assert any(t.startswith("Params:") for t in r2.texts), r2.texts
    finally:
        r2.close()
