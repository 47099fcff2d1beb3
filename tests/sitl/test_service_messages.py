"""The standard-modes messages, CONDITION_YAW, POSITION_TARGET_LOCAL_NED and the live
MOT_THST_HOVER: pure parts first, then over real sockets (``python -m autopilot.service`` with the
lockstep fake sim, a raw-UDP client speaking pymavlink's ``all`` dialect, which knows the
messages 435/436/437 that the service's ardupilotmega dialect lacks).

Every wait is bounded; the service is killed by PID in teardown.
"""

from __future__ import annotations

import itertools
import math
import os
import select
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import all as mavall
from pymavlink.dialects.v20 import ardupilotmega as mavlink

import protocol.link  # noqa: F401
from autopilot.params import make_registry
from autopilot.service import scheduler as sch
from autopilot.service import telemetry as tm
from autopilot.service.command_server import ACCEPTED, DENIED, CommandServer
from autopilot.service.param_server import ParamServer
from autopilot.service.param_store import load_state
from autopilot.service.pilot import PilotMapper
from autopilot.vehicle import Vehicle
from protocol.modes import MODE_TABLE, FlightMode
from tests.sitl._fake_sim import FakeSim
from tests.sitl.conftest import Nth, VehicleWindow, rig_fixture

ROOT = Path(__file__).resolve().parents[2]
SYSID = 1
WAIT_S = 15.0  # bound of a wait for something the vehicle sends every second or less often
NAN = math.nan
IMPLEMENTED = [m for m in MODE_TABLE if m.implemented]
CH5_ALT_HOLD = 1300  # FLTMODE2 (ALT_HOLD) band
CH5_STABILIZE = 1000  # FLTMODE1 (STABILIZE) band
IGNORED = 0b1101_1101_1011  # X Y VX VY AX AY AZ YAW YAW_RATE: all but z, vz (and FORCE_SET)


# ---------------------------------------------------------------------------- pure parts
def test_all_dialect_messages_pack_byte_for_byte_on_an_ardupilotmega_link() -> None:
    v = Vehicle(make_registry())
    msgs = [tm.current_mode(v), *tm.available_modes(0), tm.available_modes_monitor()]
    assert not hasattr(mavlink, "MAVLink_current_mode_message")  # why the `all` dialect
    apm = mavlink.MAVLink(None, SYSID, 1)
    ref = mavall.MAVLink(None, SYSID, 1)
    parser = mavall.MAVLink(None)
    for m in msgs:
        ours, theirs = m.pack(apm), m.pack(ref)
        assert ours == theirs, m
        back = parser.parse_char(ours)
        assert back is not None and back.get_msgId() == m.get_msgId()
        apm.seq = ref.seq = (apm.seq + 1) % 256


def test_standard_modes_and_available_modes_table() -> None:
    expect = {
        FlightMode.ALT_HOLD: 4, FlightMode.LOITER: 1, FlightMode.POSHOLD: 1, FlightMode.RTL: 5,
        FlightMode.AUTO: 6, FlightMode.LAND: 7, FlightMode.STABILIZE: 0, FlightMode.ACRO: 0,
        FlightMode.GUIDED: 0, FlightMode.BRAKE: 0,
    }  # fmt: skip
    assert {m: tm.standard_mode(m) for m in FlightMode} == expect
    assert tm.standard_mode(99) == 0
    allm = tm.available_modes(0)
    assert allm is not None and len(allm) == len(IMPLEMENTED)
    for i, (m, info) in enumerate(zip(allm, IMPLEMENTED, strict=True), 1):
        assert (m.number_modes, m.mode_index, m.custom_mode) == (len(IMPLEMENTED), i, info.mode)
        assert m.standard_mode == expect[info.mode]
        assert m.properties == (1 if info.mode == FlightMode.ACRO else 0)
    assert tm.available_modes(len(IMPLEMENTED) + 1) is None and tm.available_modes(-1) is None


def test_scheduler_watch_sends_on_change_even_when_off() -> None:
    s = sch.Scheduler()
    mode = [0]
    s.watch(sch.CURRENT_MODE, lambda: mode[0])
    assert s.get_interval(sch.POSITION_TARGET_LOCAL_NED) == -1  # off by default
    assert s.get_interval(sch.AVAILABLE_MODES_MONITOR) == 5_000_000
    assert not s.streamable(sch.AVAILABLE_MODES)
    assert sch.CURRENT_MODE in s.due(0)  # the stream's first one
    assert sch.CURRENT_MODE not in s.due(100_000)
    mode[0] = 2
    assert s.due(102_500).count(sch.CURRENT_MODE) == 1  # at once, once
    assert sch.CURRENT_MODE not in s.due(105_000)
    assert s.set_interval(sch.CURRENT_MODE, -1)
    mode[0] = 1
    assert sch.CURRENT_MODE in s.due(110_000)
    assert not any(sch.CURRENT_MODE in s.due(t) for t in range(112_500, 5_000_000, 2500))
    assert s.set_interval(sch.POSITION_TARGET_LOCAL_NED, 100_000, 5_000_000)
    n = sum(sch.POSITION_TARGET_LOCAL_NED in s.due(t) for t in range(5_000_000, 6_000_000, 2500))
    assert n == 10
    assert s.set_interval(sch.POSITION_TARGET_LOCAL_NED, 0)  # back to the default: off
    assert s.get_interval(sch.POSITION_TARGET_LOCAL_NED) == -1


def test_param_server_live_value() -> None:
    reg = make_registry()
    learned = [0.5123]
    ps = ParamServer(reg, None, live={"MOT_THST_HOVER": lambda: learned[0]})
    idx = reg.index("MOT_THST_HOVER")
    assert ps.request_read("MOT_THST_HOVER", -1).param_value == pytest.approx(0.5123, abs=1e-6)
    assert ps.request_read("", idx).param_value == pytest.approx(0.5123, abs=1e-6)
    ps.request_list("k")
    got = {m.param_index: m.param_value for _, m in ps.pump(10_000)}
    assert got[idx] == pytest.approx(0.5123, abs=1e-6)
    msg, reason = ps.set("MOT_THST_HOVER", 0.6)
    assert reason == "" and reg["MOT_THST_HOVER"] == 0.6  # the registry takes the set…
    assert msg.param_value == pytest.approx(0.5123, abs=1e-6)  # …the reply is the live value
    learned[0] = NAN  # no live value: the registry's
    assert ps.request_read("MOT_THST_HOVER", -1).param_value == pytest.approx(0.6, abs=1e-6)
    with pytest.raises(ValueError):
        ParamServer(reg, None, live={"NO_SUCH": lambda: 1.0})


def test_command_server_requests_and_condition_yaw_refusals() -> None:
    v = Vehicle(make_registry())
    s = sch.Scheduler()

    def build(msgid: int) -> object | None:
        return tm.build(msgid, v, PilotMapper(), tm.SimState(), SYSID)

    cs = CommandServer(v, s, build, lambda: True, lambda c, p: None)
    for p2, n in ((0, len(IMPLEMENTED)), (NAN, len(IMPLEMENTED)), (2, 1)):
        res, replies = cs.handle((1, 1), 512, [435, p2, 0, 0, 0, 0, 0])
        assert res == ACCEPTED and len(replies) == n
    assert replies[0].custom_mode == FlightMode.ACRO
    for p2 in (len(IMPLEMENTED) + 1, -1, 1.5):
        assert cs.handle((1, 1), 512, [435, p2, 0, 0, 0, 0, 0]) == (DENIED, [])
    for msgid, kind in ((436, "CURRENT_MODE"), (437, "AVAILABLE_MODES_MONITOR"),
                        (85, "POSITION_TARGET_LOCAL_NED")):  # fmt: skip
        res, replies = cs.handle((1, 1), 512, [msgid, 0, 0, 0, 0, 0, 0])
        assert res == ACCEPTED and replies[0].get_type() == kind
    assert cs.handle((1, 1), 512, [9999, 0, 0, 0, 0, 0, 0])[0] == DENIED
    assert cs.handle((1, 1), 115, [90, 0, 1, 0, 0, 0, 0]) == (DENIED, [])  # disarmed
    assert s.due(0).count(sch.CURRENT_MODE) == 1
    assert cs.handle((1, 1), 176, [1, 2, 0, 0, 0, 0, 0])[0] == ACCEPTED
    assert s.due(2500).count(sch.CURRENT_MODE) == 1  # the mode change, by command


def test_every_refused_command_says_why_and_polled_queries_stay_quiet() -> None:
    v = Vehicle(make_registry())
    cs = CommandServer(v, sch.Scheduler(), lambda m: None, lambda: False, lambda c, p: None)
    v.pop_events()
    refusals = [  # (command, params, what the STATUSTEXT says)
        (400, [7], "COMPONENT_ARM_DISARM: refused, param1 7 (1 arm, 0 disarm)"),
        (176, [1, 3.5], "DO_SET_MODE: refused, mode 3.5 is not a mode number"),
        (176, [1, 7], "Mode change to MODE(7) refused: not available"),
        (115, [90, 0, 1, 0], "CONDITION_YAW: refused, not armed"),
        (22, [0, 0, 0, 0, 0, 0, 10], "Takeoff: refused, mode STABILIZE is not GUIDED"),
        (300, [0, 0], "Mission start: refused, not armed"),
        (224, [9], "Set mission item: refused, no item 9"),
        (
            192,
            [-1, 0, 0, NAN, 0, 0, 10],
            "DO_REPOSITION: refused, mode STABILIZE is not GUIDED (param2 bit 0 switches)",
        ),
        (31010, [1, 0, 0, 0.5], "USER_1: refused, no sim attached"),
    ]
    for command, params, text in refusals:
        result, _ = cs.handle((255, 190), command, params + [0.0] * (7 - len(params)))
        assert result in (DENIED, mavlink.MAV_RESULT_FAILED), (command, result)
        said = [e.text for e in v.pop_events()]
        assert said == [text], (command, said)
    for command, params in ((512, [9999]), (511, [9999, 1000]), (510, [9999])):
        assert cs.handle((255, 190), command, params + [0.0] * (7 - len(params)))[0] == DENIED
        assert v.pop_events() == []  # a client polls these: no STATUSTEXT for each


def test_run_prearm_checks_says_every_failing_check() -> None:
    """MAV_CMD_RUN_PREARM_CHECKS (401), as ArduPilot: the failing checks as ``PreArm:`` texts,
    then ACCEPTED — what the GCS asks when the vehicle is NOT READY and it has no reason."""
    v = Vehicle(make_registry())  # no sensor sample yet: its checks fail
    cs = CommandServer(v, sch.Scheduler(), lambda m: None, lambda: True, lambda c, p: None)
    v.pop_events()
    want = [f.message for f in v.prearm_failures()]
    assert want and all(t.startswith("PreArm: ") for t in want)
    result, replies = cs.handle((255, 190), 401, [0.0] * 7)
    assert (result, replies) == (ACCEPTED, [])
    assert [e.text for e in v.pop_events()] == want
    v.armed = True  # (as an arming would leave it) not while armed, as ArduPilot
    result, _ = cs.handle((255, 190), 401, [0.0] * 7, confirmation=0)
    assert result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED


def test_sim_link_lost_and_back_come_as_a_pair_with_the_gap() -> None:
    """Over SIM_TIMEOUT_S (0.5 s) of silence: "lost" (once), then "back after N s"; a gap seen
    only when the next sample comes (the loop was held up) says both, "lost" first."""
    from autopilot.service.sim_link import SIM_TIMEOUT_S, SimLinkTexts

    assert SIM_TIMEOUT_S == 0.5
    texts = SimLinkTexts()
    assert texts.lost() == [(2, "Sim link lost: no HIL_SENSOR for 0.5 s")]
    assert texts.lost() == []  # once per gap
    assert texts.back(1.234) == [(6, "Sim link back after 1.23 s: vehicle clock resumed")]
    # the 0.78 s gap of the issue, never noticed by the loop: the pair, lost first
    assert texts.back(0.78) == [
        (2, "Sim link lost: no HIL_SENSOR for 0.78 s"),
        (6, "Sim link back after 0.78 s: vehicle clock resumed"),
    ]
    assert texts.lost() != []  # a new gap is reported again


# ---------------------------------------------------------------------------- the rig
class Client:
    """A GCS on a raw UDP socket with an ``all``-dialect parser (knows 435/436/437)."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.port: int = self.sock.getsockname()[1]
        self.peer: Any = None
        self.mav = mavall.MAVLink(self, 255, 190)
        self.mav.robust_parsing = True
        self.backlog: list[Any] = []

    def write(self, buf: bytes) -> None:  # the MAVLink instance's "file"
        assert self.peer is not None, "nothing heard from the service yet"
        self.sock.sendto(buf, self.peer)

    def recv(self, timeout: float) -> list[Any]:
        if self.backlog:
            out, self.backlog = self.backlog, []
            return out
        if not select.select((self.sock,), (), (), max(timeout, 0.0))[0]:
            return []
        out = []
        while True:
            try:
                data, self.peer = self.sock.recvfrom(65536)
            except BlockingIOError:
                return out
            for m in self.mav.parse_buffer(data) or ():
                if m.get_type() != "BAD_DATA" and m.get_srcSystem() == SYSID:
                    out.append(m)


class Rig:
    def __init__(self, state_dir: Path, logdir: Path) -> None:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(("127.0.0.1", 0))
            self.sim_port = s.getsockname()[1]
        self.gcs = Client()
        cmd = [
            sys.executable, "-m", "autopilot.service", "--sim", f"udpin:127.0.0.1:{self.sim_port}",
            "--out", f"udpout:127.0.0.1:{self.gcs.port}", "--state-dir", str(state_dir),
            "--sysid", str(SYSID), "-v",
        ]  # fmt: skip
        self.err = open(logdir / "service.err", "wb")  # noqa: SIM115
        env = {**os.environ, "PYTHONPATH": str(ROOT)}
        self.proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=self.err, stderr=self.err)
        self.fake: FakeSim | None = None
        try:
            self.fake = FakeSim(self.sim_port).start()
            self.wait(lambda m: m.get_type() == "HEARTBEAT", 30)
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        if self.proc.poll() is None:
            os.kill(self.proc.pid, signal.SIGKILL)
        self.proc.wait(timeout=10)
        if self.fake is not None:
            self.fake.stop()
        self.gcs.sock.close()
        self.err.close()

    def pump(
        self, seconds: float, rc: list[int] | None = None, stop: Callable[[Any], bool] | None = None
    ) -> list[Any]:
        """Receive for ``seconds`` (RC override resent at 20 Hz) or until ``stop(m)``: what came
        in up to then; later messages of the last batch stay for the next call."""
        out: list[Any] = []
        end, next_rc = time.monotonic() + seconds, 0.0
        while (now := time.monotonic()) < end:
            if rc is not None and now >= next_rc:
                self.rc(rc)
                next_rc = now + 0.05
            batch = self.gcs.recv(min(end - now, 0.02))
            for i, m in enumerate(batch):
                out.append(m)
                if stop is not None and stop(m):
                    self.gcs.backlog[:0] = batch[i + 1 :]
                    return out
        if stop is not None:
            raise AssertionError(f"timed out after {seconds} s")
        return out

    def collect(self, seconds: float, rc: list[int] | None = None) -> list[Any]:
        return self.pump(seconds, rc)

    def collect_vehicle(self, seconds: float, rc: list[int] | None = None) -> list[Any]:
        """What the vehicle sends in ``seconds`` of its own clock (see
        :class:`tests.sitl.conftest.VehicleWindow`), however slowly the machine runs it."""
        return self.pump(WAIT_S + 4 * seconds, rc, VehicleWindow(seconds).done)

    def wait(self, pred: Callable[[Any], bool], timeout: float) -> Any:
        return self.pump(timeout, None, pred)[-1]

    def rc(self, chans: list[int]) -> None:
        self.gcs.mav.rc_channels_override_send(SYSID, 1, *chans)

    def exchange(self, cmd: int, *params: float, rc: list[int] | None = None) -> list[Any]:
        """Send a command; everything received up to and including its ACK (bounded)."""
        self.gcs.mav.command_long_send(SYSID, 1, cmd, 0, *params, *([0.0] * (7 - len(params))))
        return self.pump(10.0, rc, lambda m: m.get_type() == "COMMAND_ACK" and m.command == cmd)

    def command(self, cmd: int, *params: float, rc: list[int] | None = None) -> int:
        return self.exchange(cmd, *params, rc=rc)[-1].result

    def param(self, name: str) -> float:
        self.gcs.mav.param_request_read_send(SYSID, 1, name.encode(), -1)
        pv = self.wait(lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == name, 10)
        return pv.param_value


def rc(throttle_us: int, ch5_us: int = CH5_ALT_HOLD) -> list[int]:
    return [1500, 1500, throttle_us, 1500, ch5_us, 0, 0, 0]


rig = rig_fixture(Rig)  # module-scoped, closed at teardown; ``state_dir`` from conftest


def _kinds(msgs: list[Any], kind: str) -> list[Any]:
    return [m for m in msgs if m.get_type() == kind]


def _modes(msgs: list[Any]) -> list[tuple[int, int, int]]:
    """(standard_mode, custom_mode, intended_custom_mode) of each CURRENT_MODE."""
    cm = _kinds(msgs, "CURRENT_MODE")
    return [(m.standard_mode, m.custom_mode, m.intended_custom_mode) for m in cm]


# ---------------------------------------------------------------------------- over sockets
def test_current_mode_streamed_and_sent_at_every_mode_change(rig: Rig) -> None:
    streamed = rig.wait(lambda m: m.get_type() == "CURRENT_MODE", WAIT_S)  # the 0.5 Hz stream
    assert _modes([streamed]) == [(0, 0, 0)]  # STABILIZE
    assert rig.command(511, 436, -1) == ACCEPTED  # stream off: what follows is on change only
    try:
        assert _modes(rig.exchange(176, 1, 2) + rig.collect_vehicle(1.0)) == [(4, 2, 2)]
        rig.gcs.mav.set_mode_send(SYSID, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 1)  # ACRO
        assert _modes(rig.collect_vehicle(1.0)) == [(0, 1, 1)]
        # by the RC mode switch (ch5 → FLTMODE2 = ALT_HOLD, then FLTMODE1 = STABILIZE)
        assert _modes(rig.collect_vehicle(1.0, rc=rc(1000, CH5_ALT_HOLD))) == [(4, 2, 2)]
        assert _modes(rig.collect_vehicle(1.0, rc=rc(1000, CH5_STABILIZE))) == [(0, 0, 0)]
        assert not _modes(rig.collect_vehicle(2.2))  # no change, stream off: silence
    finally:
        assert rig.command(511, 436, 0) == ACCEPTED
    got = rig.exchange(512, 436)
    assert got[-2].get_type() == "CURRENT_MODE" and got[-1].result == ACCEPTED  # reply, ACK


def test_available_modes_requested_all_one_or_denied(rig: Rig) -> None:
    for p2 in (0.0, NAN):
        got = rig.exchange(512, 435, p2)
        assert got[-1].result == ACCEPTED
        am = _kinds(got, "AVAILABLE_MODES")  # all before the ACK
        assert [m.mode_index for m in am] == list(range(1, len(IMPLEMENTED) + 1))
        assert [m.mode_name for m in am] == [i.mode.name for i in IMPLEMENTED]
        assert [m.custom_mode for m in am] == [int(i.mode) for i in IMPLEMENTED]
        assert all(m.number_modes == len(IMPLEMENTED) for m in am)
        assert [m.standard_mode for m in am] == [tm.standard_mode(i.mode) for i in IMPLEMENTED]
        assert [m.properties for m in am] == [int(i.mode == FlightMode.ACRO) for i in IMPLEMENTED]
    got = rig.exchange(512, 435, 2)
    am = _kinds(got, "AVAILABLE_MODES")
    assert got[-1].result == ACCEPTED and len(am) == 1
    assert (am[0].mode_name, am[0].mode_index, am[0].properties) == ("ACRO", 2, 1)
    for bad in (len(IMPLEMENTED) + 1, -1, 200):
        got = rig.exchange(512, 435, bad)
        assert got[-1].result == DENIED and not _kinds(got, "AVAILABLE_MODES")
    assert rig.command(512, 9999) == DENIED  # an unknown message: still DENIED
    assert rig.command(511, 435, 1_000_000) == DENIED  # requested only, never streamed


def test_available_modes_monitor_streamable_and_requestable(rig: Rig) -> None:
    got = rig.exchange(512, 437)
    assert got[-1].result == ACCEPTED and _kinds(got, "AVAILABLE_MODES_MONITOR")[-1].seq == 1
    assert rig.command(511, 437, 200_000) == ACCEPTED  # 5 Hz
    try:
        mon = _kinds(rig.collect_vehicle(1.2), "AVAILABLE_MODES_MONITOR")  # 6 on its clock
        assert 5 <= len(mon) <= 7 and {m.seq for m in mon} == {1}
    finally:
        assert rig.command(511, 437, 0) == ACCEPTED
    iv = _kinds(rig.exchange(510, 437), "MESSAGE_INTERVAL")
    assert iv and iv[-1].interval_us == 5_000_000  # the 0.2 Hz default


def test_position_target_local_ned_off_by_default_requestable_streamable(rig: Rig) -> None:
    assert not _kinds(rig.collect_vehicle(1.0), "POSITION_TARGET_LOCAL_NED")
    iv = _kinds(rig.exchange(510, 85), "MESSAGE_INTERVAL")
    assert iv and iv[-1].interval_us == -1
    got = rig.exchange(512, 85)
    assert got[-1].result == ACCEPTED
    pt = _kinds(got, "POSITION_TARGET_LOCAL_NED")[-1]
    assert pt.coordinate_frame == mavlink.MAV_FRAME_LOCAL_NED and pt.type_mask == IGNORED
    assert pt.time_boot_ms > 0 and abs(pt.z) < 1.0 and pt.vz == 0.0  # on the ground
    assert rig.command(511, 85, 100_000) == ACCEPTED  # 10 Hz
    try:
        pts = _kinds(rig.pump(WAIT_S, stop=Nth("POSITION_TARGET_LOCAL_NED", 6)),
                     "POSITION_TARGET_LOCAL_NED")  # fmt: skip
        gaps = {b.time_boot_ms - a.time_boot_ms for a, b in itertools.pairwise(pts[1:])}
        assert gaps == {100}, gaps  # on the vehicle's clock (the first may come sooner)
    finally:
        assert rig.command(511, 85, 0) == ACCEPTED  # the default: off
    assert not _kinds(rig.collect_vehicle(0.6), "POSITION_TARGET_LOCAL_NED")


def _yaw_deg(rig: Rig, seconds: float, sticks: list[int]) -> float:
    att = _kinds(rig.collect_vehicle(seconds, rc=sticks), "ATTITUDE")
    assert att, "no ATTITUDE"
    return math.degrees(att[-1].yaw)


def _wrap(a: float) -> float:
    return (a + 180.0) % 360.0 - 180.0


def test_condition_yaw_and_live_hover_throttle_in_flight(rig: Rig, state_dir: Path) -> None:
    rig.gcs.mav.param_set_send(SYSID, 1, b"MOT_THST_HOVER", 0.6, mavlink.MAV_PARAM_TYPE_REAL32)
    pv = rig.wait(lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == "MOT_THST_HOVER", 10)
    assert pv.param_value == pytest.approx(0.6, abs=1e-6)  # the learner re-seeded
    assert rig.command(115, 30, 0, 1, 1) == DENIED  # disarmed
    idle, hold = rc(1000), rc(1500)
    rig.collect_vehicle(0.5, rc=idle)  # ch5 → ALT_HOLD
    end = time.monotonic() + 30
    while rig.command(400, 1, rc=idle) != ACCEPTED:
        assert time.monotonic() < end, "could not arm"
        rig.collect(0.3, rc=idle)
    try:
        rig.collect_vehicle(1.2, rc=idle)  # ARMING_DELAY_S
        rig.collect_vehicle(2.0, rc=rc(1850))  # climb
        rig.collect_vehicle(2.0, rc=hold)  # hold height
        pt = _kinds(rig.exchange(512, 85, rc=hold), "POSITION_TARGET_LOCAL_NED")[-1]
        assert pt.z < -1.0 and math.isfinite(pt.vz), pt  # NED: height target above home
        y0 = _yaw_deg(rig, 0.2, hold)
        assert rig.command(115, 30, 0, 1, 1, rc=hold) == ACCEPTED  # 30° cw, relative
        y1 = _yaw_deg(rig, 3.0, hold)
        assert abs(_wrap(y1 - (y0 + 30.0))) < 8.0, (y0, y1)
        assert rig.command(115, 20, 0, -1, 1, rc=hold) == ACCEPTED  # 20° ccw, relative
        y2 = _yaw_deg(rig, 3.0, hold)
        assert abs(_wrap(y2 - (y1 - 20.0))) < 8.0, (y1, y2)
        target = _wrap(y2 + 25.0)
        assert rig.command(115, target % 360.0, NAN, 0, 0, rc=hold) == ACCEPTED  # absolute
        y3 = _yaw_deg(rig, 3.0, hold)
        assert abs(_wrap(y3 - target)) < 8.0, (target, y3)
        assert rig.command(115, NAN, 0, 0, 0, rc=hold) == DENIED
        assert rig.command(115, 10, 0, 0, 7, rc=hold) == DENIED  # neither absolute nor relative
        assert rig.command(176, 1, 1, rc=hold) == ACCEPTED  # ACRO: no heading hold
        assert rig.command(115, 10, 0, 1, 1, rc=hold) == DENIED
        assert rig.command(176, 1, 2, rc=hold) == ACCEPTED
        hover = rig.param("MOT_THST_HOVER")
        assert abs(hover - 0.6) > 1e-3, hover  # learned in flight, reported live
    finally:
        rig.command(400, 0, 21196)
    rig.collect(1.0, rc=idle)
    by_name = rig.param("MOT_THST_HOVER")
    idx = make_registry().index("MOT_THST_HOVER")
    rig.gcs.mav.param_request_read_send(SYSID, 1, b"", idx)
    by_index = rig.wait(lambda m: m.get_type() == "PARAM_VALUE" and m.param_index == idx, 10)
    rig.gcs.mav.param_request_list_send(SYSID, 1)
    listed = rig.wait(lambda m: m.get_type() == "PARAM_VALUE" and m.param_index == idx, 20)
    assert by_name == by_index.param_value == listed.param_value
    assert abs(by_name - 0.6) > 1e-3
    kept = make_registry()  # on disk since the set's echo (.parm + journal)
    assert load_state(state_dir / f"params-{SYSID}.parm", kept)[0] == []
    assert kept["MOT_THST_HOVER"] == 0.6  # the files keep the registry's value


# ---------------------------------------------------------------------------- command authority
# A second sender, system 77, beside the GCS in control (255): the vehicle names who set a
# parameter, changed the mode, armed and force-disarmed it in flight (README "Command authority").
class Foreign:
    """System 77 on a socket of its own, writing to the vehicle's ground port."""

    def __init__(self, vehicle_addr: Any) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.addr = vehicle_addr
        self.mav = mavall.MAVLink(self, 77, 190)

    def write(self, buf: bytes) -> None:
        self.sock.sendto(buf, self.addr)

    def close(self) -> None:
        self.sock.close()


def _text(rig: Rig, prefix: str, timeout_s: float = 10.0, rc_chans=None) -> Any:  # type: ignore[no-untyped-def]
    """The first STATUSTEXT starting with ``prefix``; every text before it in ``seen``."""
    msgs = rig.pump(timeout_s, rc_chans, lambda m: m.get_type() == "STATUSTEXT"
                    and m.text.startswith(prefix))  # fmt: skip
    return msgs[-1], [m.text for m in msgs if m.get_type() == "STATUSTEXT"]


def _texts(msgs: list[Any]) -> list[tuple[str, int]]:
    return [(m.text, m.severity) for m in msgs if m.get_type() == "STATUSTEXT"]


def test_a_foreign_sender_is_named_for_params_modes_and_a_disarm_in_flight(rig: Rig) -> None:
    foreign = Foreign(rig.gcs.peer)
    idle, hold = rc(1000), rc(1500)
    try:
        # a parameter set by the GCS in control says nothing; by system 77 it is named
        rig.gcs.mav.param_set_send(SYSID, 1, b"RAT_RLL_I", 0.5, mavlink.MAV_PARAM_TYPE_REAL32)
        foreign.mav.param_set_send(SYSID, 1, b"RAT_RLL_P", 3.5, mavlink.MAV_PARAM_TYPE_REAL32)
        m, seen = _text(rig, "Param RAT_RLL_P set by")
        assert m.text == "Param RAT_RLL_P set by 77/190" and m.severity == 4
        assert not any("RAT_RLL_I" in t for t in seen), seen
        # its sticks are ignored (ArduPilot's rule: pilot input from SYSID_MYGCS only), said once
        foreign.mav.rc_channels_override_send(SYSID, 1, 1500, 1500, 1900, 1500, 1000, 0, 0, 0)
        m, _ = _text(rig, "RC from")
        assert (m.text, m.severity) == ("RC from 77/190 ignored: SYSID_MYGCS is 255", 4)
        # mode changes by command, named with their sender
        rig.collect_vehicle(0.3, rc=idle)  # ch5 → ALT_HOLD (the RC, not a command: no name)
        got = rig.exchange(176, 1, 0, rc=idle)  # STABILIZE, from us: named before the ACK
        assert got[-1].result == ACCEPTED
        assert ("Mode STABILIZE by 255/190", 6) in _texts(got)
        assert ("Mode STABILIZE", 6) not in _texts(got)  # one text, the core's, with the name
        foreign.mav.command_long_send(SYSID, 1, 176, 0, 1, 2, 0, 0, 0, 0, 0)  # ALT_HOLD, by 77
        m, _ = _text(rig, "Mode ", rc_chans=idle)
        assert (m.text, m.severity) == ("Mode ALT_HOLD by 77/190", 4)
        end = time.monotonic() + 30
        while (got := rig.exchange(400, 1, rc=idle))[-1].result != ACCEPTED:
            assert time.monotonic() < end, "could not arm"
            rig.collect(0.3, rc=idle)
        assert ("Arming motors by 255/190", 6) in _texts(got)
        rig.collect_vehicle(1.2, rc=idle)  # the arming delay
        rig.collect_vehicle(1.5, rc=rc(1850))  # climb
        rig.collect_vehicle(0.5, rc=hold)
        foreign.mav.command_long_send(SYSID, 1, 400, 0, 0, 21196, 0, 0, 0, 0, 0)
        m, _ = _text(rig, "Disarmed", rc_chans=hold)
        assert (m.text, m.severity) == ("Disarmed in flight by 77/190 (force)", 2)
    finally:
        foreign.close()
        rig.command(400, 0, 21196)
