"""The control loop first (docs/architecture.md §2, "Loop order and budgets"), in process:

* the pure budget (:mod:`autopilot.service.ground_budget`): bounded queues dropping the oldest,
  round-robin over senders, rate limits, answer caps, counters and the one notice;
* a real :class:`~autopilot.service.service.Service` on loopback sockets in this process (no
  thread: the test calls its loop's parts): the newest sample is the one stepped on, the sample
  comes before a flood, PARAM_REQUEST_LIST repeats do not restart a download, the answers to
  one sender are capped, pilot input only from the GCS, and a seeded fuzz of valid messages
  with random fields leaves nothing NaN and nothing changed in the core.

Time is passed in (the budget) or counted (never asserted on); every socket is closed.
"""

from __future__ import annotations

import math
import select
import socket
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

import protocol.link  # noqa: F401
from autopilot.service.ground_budget import (
    PARAM_VALUES_BURST,
    QUERIES_BURST,
    Bucket,
    GroundBudget,
)
from autopilot.service.ground_loop import PRESTEP_MAX
from autopilot.service.param_server import ParamServer
from autopilot.service.service import Service
from autopilot.service.sim_intake import is_sample
from protocol.fastframe import HIL_SENSOR, Framer
from sim.flood import fuzz_frames, request_frames

SYSID = 1


# ---------------------------------------------------------------------------- the pure budget
def test_bucket_rate_and_burst() -> None:
    b = Bucket(rate=10.0, burst=3.0)
    assert [b.take(0.0) for _ in range(4)] == [True, True, True, False]
    assert not b.take(0.05)  # half a token
    assert b.take(0.1) and not b.take(0.1)
    assert [b.take(10.0) for _ in range(4)] == [True, True, True, False]  # never above burst


def test_full_queue_drops_its_oldest_counted_and_said_once() -> None:
    g = GroundBudget(queue_len=8)
    for i in range(20):
        g.put("flooder", i, 0.0, "127.0.0.1:9")
    assert g.counters.dropped_oldest == 12 and g.counters.queued == 20
    assert g.pop_notices() == ["Ground flood from 127.0.0.1:9: dropping its oldest messages"]
    assert g.pop_notices() == []
    got = [g.take(0.0) for _ in range(8)]
    assert [item for _, item in got] == list(range(12, 20))  # the newest kept, in order
    assert g.take(0.0) is None


def test_round_robin_one_flooder_does_not_starve_another_sender() -> None:
    g = GroundBudget()
    for i in range(1000):
        g.put("flooder", i, 0.0)
    g.put("gcs", "arm", 0.0)
    first = [g.take(0.0) for _ in range(2)]
    assert ("gcs", "arm") in first


def test_a_sender_is_served_at_its_rate_the_rest_ages_out() -> None:
    g = GroundBudget(queue_len=100, rate_hz=100.0, burst=10.0, flood_rate_hz=100.0, flood_burst=10)
    for i in range(1000):
        g.put("flooder", i, 0.0)
    served = 0
    while g.take(0.0) is not None:
        served += 1
    assert served == 10  # the burst
    for k in range(1, 11):  # half a second in passes of 50 ms: 50 more, not the 90 waiting
        while g.take(k * 0.05) is not None:
            served += 1
    assert served == 10 + 50
    for k in range(11, 40):  # the rest, at the same rate
        while g.take(k * 0.05) is not None:
            served += 1
    assert served == 100 and g.counters.dropped_oldest == 900


def test_a_sender_that_overflowed_its_queue_is_slowed_until_it_is_empty() -> None:
    g = GroundBudget(queue_len=50, rate_hz=1000.0, burst=1000.0, flood_rate_hz=10.0)
    for i in range(60):  # overflowed: a flooder
        g.put("flooder", i, 0.0)
    g.put("gcs", "x", 0.0)
    served = [key for key, _ in iter(lambda: g.take(0.0), None)]
    assert served.count("gcs") == 1 and served.count("flooder") == 20  # its burst while slowed
    for k in range(1, 400):  # 10 a second now, until its queue is empty
        while g.take(k * 0.1) is not None:
            pass
    assert not g.waiting()
    for i in range(30):  # then the normal rate again
        g.put("flooder", i, 40.0)
    assert sum(1 for _ in iter(lambda: g.take(40.0), None)) == 30


def test_answer_caps_per_sender_and_counted() -> None:
    g = GroundBudget()
    answered = sum(g.allow_query("a", 0.0) for _ in range(500))
    assert answered == QUERIES_BURST and g.counters.queries_capped == 500 - QUERIES_BURST
    assert g.allow_query("a", 1.0)  # refilled at QUERIES_PER_S
    assert g.allow_query("b", 0.0)  # another sender has its own
    reads = sum(g.allow_param_value("a", 0.0) for _ in range(1000))
    assert reads == PARAM_VALUES_BURST


def test_senders_are_bounded() -> None:
    g = GroundBudget(max_senders=4)
    for k in range(10):
        g.put(k, "x", float(k))
    assert len(g.senders) == 4 and g.counters.senders_forgotten == 6


def test_param_pump_waits_for_a_capped_requester_and_serves_the_others() -> None:
    from autopilot.params import make_registry

    ps = ParamServer(make_registry())
    ps.request_list("capped")
    ps.request_list("free")
    out = ps.pump(8, allow=lambda key: key == "free")
    assert [k for k, _ in out] == ["free"] * 8
    assert ps.pump(8, allow=lambda key: False) == []  # returns: does not spin
    assert "capped" in ps.queues


# ---------------------------------------------------------------------------- a real Service
class Bench:
    """A Service on loopback (sim link udpin, one udpin ground port) and the test's sockets:
    ``sim`` (the simulator's side) and ``peer(sysid)`` ground senders."""

    def __init__(self, tmp: Path) -> None:
        self.svc = Service("udpin:127.0.0.1:0", ["udpin:127.0.0.1:0"], SYSID, tmp)
        self.sim_addr = self.svc.sim.udp.getsockname()
        self.ground_addr = self.svc.ground[0].udp.getsockname()
        self.sim = self._socket()
        self.socks = [self.sim]
        self.sim_mav = mavlink.MAVLink(None, srcSystem=SYSID, srcComponent=51)
        self._sensor = Framer(self.sim_mav, HIL_SENSOR)

    def _socket(self) -> socket.socket:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        s.setblocking(False)
        return s

    def peer(self, sysid: int) -> tuple[socket.socket, mavlink.MAVLink]:
        s = self._socket()
        self.socks.append(s)
        return s, mavlink.MAVLink(None, srcSystem=sysid, srcComponent=190)

    def close(self) -> None:
        self.svc.close()
        for s in self.socks:
            s.close()

    def sample(self, t_us: int) -> bytes:
        # level and still: gravity on z, sea-level pressure
        return self._sensor.frame(t_us, 0.0, 0.0, -9.81, 0.0, 0.0, 0.0, 0.2, 0.0, 0.4, 1013.25,
                                  0.0, 0.0, 20.0, 0x1FFF, 0)  # fmt: skip

    def send_samples(self, *t_us: int) -> None:
        for t in t_us:
            self.sim.sendto(self.sample(t), self.sim_addr)
        wait_readable(self.svc.sim.udp)

    def answers(self) -> list[int]:
        """time_usec of the HIL_ACTUATOR_CONTROLS that came back to the sim socket."""
        out = []
        while select.select([self.sim], [], [], 0.2)[0]:
            try:
                data = self.sim.recv(4096)
            except BlockingIOError:
                break
            for m in self.sim_mav.parse_buffer(data) or ():
                if m.get_type() == "HIL_ACTUATOR_CONTROLS":
                    out.append(m.time_usec)
        return out


def wait_readable(sock: socket.socket, timeout_s: float = 2.0) -> None:
    assert select.select([sock], [], [], timeout_s)[0], "nothing arrived on loopback"


def replies(sock: socket.socket, settle_s: float = 0.2) -> list:
    """Every message on ``sock`` until it is quiet for ``settle_s`` (bounded)."""
    mav = mavlink.MAVLink(None)
    out = []
    end = time.monotonic() + 10.0
    while time.monotonic() < end and select.select([sock], [], [], settle_s)[0]:
        try:
            data = sock.recv(4096)
        except BlockingIOError:
            continue
        out += mav.parse_buffer(data) or []
    return out


def in_range_overrides(frames: list[bytes]) -> list:
    """The RC_CHANNELS_OVERRIDEs among ``frames`` addressed to the vehicle with a stick
    channel a vehicle would take (800–2200 µs)."""
    mav = mavlink.MAVLink(None)
    out = []
    for data in frames:
        mav.buf, mav.buf_index, mav.expected_length = bytearray(), 0, 8
        try:
            msgs = mav.parse_buffer(data) or []
        except Exception:  # a garbled frame: pymavlink raises
            continue
        for m in msgs:
            if m.get_type() == "RC_CHANNELS_OVERRIDE" and m.target_system in (0, SYSID):
                sticks = (m.chan1_raw, m.chan2_raw, m.chan3_raw, m.chan4_raw)
                if m.target_component in (0, 1) and any(800 <= c <= 2200 for c in sticks):
                    out.append(m)
    return out


@pytest.fixture
def bench(tmp_path: Path) -> Iterator[Bench]:
    b = Bench(tmp_path)
    try:
        yield b
    finally:
        b.close()


def serve_until_quiet(svc: Service, passes: int = 400) -> None:
    """Ground passes until nothing is waiting (bounded in count; budgets refill in between)."""
    for _ in range(passes):
        svc.serve_ground()
        for (link, addr), msg in svc.params.pump(8, svc.ground_loop.param_pump_allow()):
            link.send(msg, addr)
        if not svc.ground_loop.pending() and not svc.params.pending():
            return
        time.sleep(0.005)


def test_the_newest_sample_is_stepped_on_older_ones_are_not_replayed(bench: Bench) -> None:
    svc = bench.svc
    bench.send_samples(1_000_000)
    svc.poll_sim()
    assert svc.steps == 1 and bench.answers() == [1_000_000]
    bench.send_samples(1_002_500, 1_005_000, 1_007_500)  # a backlog, as a held-up loop sees
    svc.poll_sim()
    assert svc.steps == 2 and svc.last_t_us == 1_007_500
    assert svc.skipped_samples == 2
    assert bench.answers() == [1_007_500]  # the newest answers the lockstep; no stale answers
    bench.send_samples(1_007_500, 1_007_500)  # the sim's stall resends of the same sample
    svc.poll_sim()
    assert svc.steps == 2 and bench.answers() == [1_007_500]  # one answer, no second step


def test_a_stray_sample_after_the_sims_does_not_hide_it(bench: Bench) -> None:
    svc = bench.svc
    bench.send_samples(1_000_000)
    svc.poll_sim()
    stray, _ = bench.peer(1)
    bench.sim.sendto(bench.sample(1_002_500), bench.sim_addr)
    stray.sendto(bench.sample(9_000_000), bench.sim_addr)
    for _ in range(100):  # both read (in one batch unless a loaded kernel delivers late)
        wait_readable(svc.sim.udp)
        svc.poll_sim()
        if svc.foreign_sim_datagrams:
            break
    assert svc.last_t_us == 1_002_500 and svc.foreign_sim_datagrams == 1


def test_the_sample_comes_before_a_flood_and_prestep_is_bounded(bench: Bench) -> None:
    svc = bench.svc
    flooder, _ = bench.peer(77)
    for data in request_frames(600, SYSID):
        flooder.sendto(data, bench.ground_addr)
    bench.send_samples(1_000_000)
    served_at_step: list[int] = []
    step = svc.on_sensor_frame

    def recording(frame: object) -> None:
        step(frame)
        served_at_step.append(svc.ground_loop.counters.served)

    svc.on_sensor_frame = recording  # type: ignore[method-assign]
    svc.run(duration_s=0.0)  # one pass of the loop: sample first, then a ground slice
    assert served_at_step and served_at_step[0] <= PRESTEP_MAX
    assert bench.answers() == [1_000_000]
    assert svc.ground_loop.counters.served > served_at_step[0]  # ground work came after


def test_a_repeated_param_request_list_does_not_restart_or_multiply(bench: Bench) -> None:
    svc = bench.svc
    sock, mav = bench.peer(255)
    for _ in range(50):
        sock.sendto(mavlink.MAVLink_param_request_list_message(SYSID, 1).pack(mav),
                    bench.ground_addr)  # fmt: skip
    serve_until_quiet(svc)
    values = [m for m in replies(sock) if m.get_type() == "PARAM_VALUE"]
    n = len(svc.vehicle.params)
    assert len(values) == n and {m.param_index for m in values} == set(range(n))
    assert svc.ground_loop.counters.param_list_repeats == 49


def test_answers_to_one_sender_are_capped(bench: Bench) -> None:
    svc = bench.svc
    sock, mav = bench.peer(77)
    req = mavlink.MAVLink_command_long_message(SYSID, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                                               148, 0, 0, 0, 0, 0, 0)  # fmt: skip
    budget = svc.ground_loop.budget
    budget.query_rate, budget.query_burst = 20.0, 30.0  # small, so a slow machine caps too
    t0 = time.monotonic()
    for _ in range(200):  # fewer than the kernel's queue holds
        sock.sendto(req.pack(mav), bench.ground_addr)
    serve_until_quiet(svc)
    acks = [m for m in replies(sock) if m.get_type() == "COMMAND_ACK"]
    refilled = 20.0 * (time.monotonic() - t0)  # the cap's rate over this test
    assert 30 <= len(acks) <= 30 + refilled + 1
    assert svc.ground_loop.counters.queries_capped == 200 - len(acks)
    other, mav2 = bench.peer(255)  # another sender is answered meanwhile
    other.sendto(req.pack(mav2), bench.ground_addr)
    serve_until_quiet(svc, passes=5)
    assert any(m.get_type() == "COMMAND_ACK" for m in replies(other))


def test_pilot_input_only_from_the_gcs(bench: Bench) -> None:
    svc = bench.svc
    stranger, mav77 = bench.peer(77)
    gcs, mav255 = bench.peer(255)
    override = mavlink.MAVLink_rc_channels_override_message(SYSID, 1, 1900, 1500, 1800, 1500,
                                                            0, 0, 0, 0)  # fmt: skip
    stranger.sendto(override.pack(mav77), bench.ground_addr)
    serve_until_quiet(svc)
    assert not svc.pilot.input.present and svc.authority.sticks_ignored == 1
    gcs.sendto(override.pack(mav255), bench.ground_addr)
    serve_until_quiet(svc)
    assert svc.pilot.input.present and svc.pilot.input.roll == pytest.approx(0.8)


def test_a_flood_is_counted_and_another_sender_is_still_served(bench: Bench) -> None:
    svc = bench.svc
    flooder, _ = bench.peer(77)
    frames = fuzz_frames(3000, seed=7, target_sysid=SYSID)
    for k in range(0, 3000, 100):  # into the queues as fast as the kernel would deliver them
        for data in frames[k : k + 100]:
            flooder.sendto(data, bench.ground_addr)
        svc.ground_loop.intake(time.monotonic())
    gcs, mav = bench.peer(255)
    gcs.sendto(mavlink.MAVLink_command_long_message(
        SYSID, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0).pack(mav),
        bench.ground_addr)  # fmt: skip
    svc.serve_ground()  # one slice
    svc.serve_ground()
    assert any(m.get_type() == "COMMAND_ACK" for m in replies(gcs))
    c = svc.ground_loop.counters
    assert c.queued == 3001 and c.dropped_oldest >= 3000 - 256 - c.served
    assert c.served < 100  # the flooder slowed to FLOODER_RATE_HZ once its queue overflowed


def test_fuzzed_valid_messages_change_nothing_in_the_core(bench: Bench) -> None:
    """10 000 fuzzed frames, 4 500 of them valid messages of random types with random fields
    (half addressed to the vehicle, from random systems), three of them RC overrides a vehicle
    would fly: refused or harmless, nothing NaN reaches the core, no stranger flies it."""
    svc = bench.svc
    v = svc.vehicle
    params_before = {n: v.params[n] for n in v.params.names()}
    mode_before = v.mode
    frames = fuzz_frames(10_000, seed=10, target_sysid=SYSID)
    assert len(in_range_overrides(frames)) == 3  # this seed holds three a vehicle would fly
    budget = svc.ground_loop.budget
    budget.rate_hz = budget.burst = 1e9  # every frame served: this is about content, not rate
    sock, _ = bench.peer(77)
    for k in range(0, len(frames), 200):  # what the queues hold at once, then served
        for data in frames[k : k + 200]:
            sock.sendto(data, bench.ground_addr)
        for _ in range(200):
            svc.serve_ground()
            if not svc.ground_loop.pending():
                break
    assert budget.counters.served >= 9_500  # (the kernel may drop a few)
    after = {n: v.params[n] for n in v.params.names()}
    assert after == params_before
    assert all(math.isfinite(x) for x in after.values())
    assert v.mode == mode_before and not v.armed
    p = svc.pilot.input
    assert all(math.isfinite(x) for x in (p.roll, p.pitch, p.throttle, p.yaw))
    assert not p.present  # no receiver here, and no stranger's override taken
    assert svc.authority.sticks_ignored >= 1  # (those addressed elsewhere: wrong_target)
    assert svc.handler.unhandled == 0  # no handler raised
    assert is_sample(bench.sample(1))  # the sample probe agrees with the framer


# ---------------------------------------------------------------------------- garbage refused
def test_sim_commands_with_nan_are_refused_not_relayed_as_zeros() -> None:
    from autopilot.params import make_registry
    from autopilot.service import scheduler as sch
    from autopilot.service.command_server import ACCEPTED, DENIED, CommandServer
    from autopilot.vehicle import Vehicle
    from protocol.hil import CMD_SIM_PUSH, CMD_SIM_WIND

    relayed: list[int] = []
    v = Vehicle(make_registry())
    cs = CommandServer(v, sch.Scheduler(), lambda m: None, lambda: True,
                       lambda c, p: relayed.append(c))  # fmt: skip
    nan = math.nan
    assert cs.handle((77, 1), CMD_SIM_PUSH, [nan, 0, 0, 0.1, 0, 0, 0])[0] == DENIED
    assert cs.handle((77, 1), CMD_SIM_WIND, [math.inf, 0, 0, 0, 0, 0, 0])[0] == DENIED
    assert relayed == []
    assert any("not finite" in e.text for e in v.pop_events())
    assert cs.handle((77, 1), CMD_SIM_WIND, [3.0, 90.0, 0.5, 0, 0, 0, 0])[0] == ACCEPTED


def test_the_sim_refuses_pushes_and_winds_out_of_range() -> None:
    from protocol.hil import CMD_SIM_PUSH, CMD_SIM_WIND
    from protocol.link import open_link
    from sim.server import SimServer
    from sim.transport import UdpTransport
    from sim.world import SimConfig, Simulation

    peer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    peer.bind(("127.0.0.1", 0))
    link = open_link(f"udpout:127.0.0.1:{peer.getsockname()[1]}", SYSID, 51)
    try:
        server = SimServer(Simulation(SimConfig()), UdpTransport(link), link.mav)
        mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        cases = [
            (CMD_SIM_PUSH, (1e30, 0, 0, 0.1, 0, 0, 0), 2),  # garbage, not a disturbance
            (CMD_SIM_PUSH, (0, 0, 0, 0.1, 0, 0, 50.0), 2),
            (CMD_SIM_PUSH, (0, 0, 0, 1e9, 0, 0, 0), 2),
            (CMD_SIM_WIND, (1e6, 0, 0, 0, 0, 0, 0), 2),
            (CMD_SIM_PUSH, (5.0, 0, 0, 0.1, 0, 0, 0.5), 0),
            (CMD_SIM_WIND, (3.0, 90.0, 0.5, 0, 0, 0, 0), 0),
        ]
        for cmd, p, _ in cases:
            msg = mavlink.MAVLink_command_long_message(SYSID, 51, cmd, 0, *p)
            server._handle(msg.pack(mav), 0)
        results = [m.result for m in replies(peer) if m.get_type() == "COMMAND_ACK"]
        assert results == [want for _, _, want in cases]
    finally:
        link.close()
        peer.close()
