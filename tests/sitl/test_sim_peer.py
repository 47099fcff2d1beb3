"""The autopilot serves one sim, known by its address and its clock (autopilot.service.sim_peer):
samples from anyone else are never served; a restarted sim (a new world) disarms the vehicle
and resets its estimate instead of flying it. In-process first, then over real processes."""

from __future__ import annotations

import os
import select
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from autopilot.estimator import STATE_FIELDS
from autopilot.service.service import Service
from autopilot.service.sim_peer import (
    FOREIGN,
    MAX_STEP_US,
    NEW_SIM_AFTER_S,
    NEW_WORLD,
    SERVE,
    WORLD_JUMP_M,
    SimPeer,
)
from autopilot.types import PilotInput
from autopilot.vehicle import Vehicle
from protocol.hil import CMD_SIM_RC, SensorFrame, sensor_frame_to_hil_sensor
from protocol.link import open_link
from tests.sitl.conftest import ROOT, Proc, Procs, free_udp_port, sim_command


def test_a_foreign_sample_cannot_take_over_the_lockstep(tmp_path):
    svc = Service(
        f"udpin:127.0.0.1:{free_udp_port()}", [f"udpout:127.0.0.1:{free_udp_port()}"], 1, tmp_path
    )
    packer = open_link(f"udpout:127.0.0.1:{free_udp_port()}")
    try:

        def datagram(t_us: int, alt_m: float = 0.0) -> bytes:
            frame = SensorFrame(time_us=t_us, pressure_alt_m=alt_m)
            return bytes(sensor_frame_to_hil_sensor(packer.mav, frame).pack(packer.mav))

        sim, intruder = ("127.0.0.1", 40001), ("127.0.0.1", 40002)
        assert svc.fast_sensor(datagram(2500), sim)
        assert svc.last_t_us == 2500 and svc.sim_addr == sim
        assert svc.fast_sensor(datagram(9_000_000), intruder)  # decoded, but not stepped on
        assert svc.last_t_us == 2500 and svc.sim_addr == sim
        assert svc.foreign_sim_datagrams == 1
        assert svc.fast_sensor(datagram(5000), sim)
        assert svc.last_t_us == 5000 and svc.steps == 2
        svc.last_sensor_wall -= 10.0  # the sim has been silent for 10 s
        assert svc.fast_sensor(datagram(7500), intruder)  # the old world's next sample: a spoof
        assert svc.sim_addr == sim and svc.last_t_us == 5000 and svc.steps == 2
        assert svc.peer.foreign == 2 and svc.peer.new_worlds == 0
        assert svc.fast_sensor(datagram(7500), sim)  # the sim itself, back: the same flight
        assert svc.last_t_us == 7500 and svc.steps == 3
        svc.last_sensor_wall -= 10.0
        assert svc.fast_sensor(datagram(2500), intruder)  # a new world (its clock is back)
        assert svc.sim_addr == intruder and svc.last_t_us == 2500 and svc.steps == 4
        assert svc.peer.new_worlds == 1
    finally:
        packer.close()
        svc.close()


def test_the_peer_is_its_address_and_its_clock() -> None:
    """The verdict for each kind of sample: the peer's next one, a resend or a free-running
    jump ahead are served; another address, or the peer's own clock run back, are not; after
    NEW_SIM_AFTER_S of silence a sample that shows a new world (clock back or jumped, or the
    altitude jumped) is a restarted sim, one that continues the old world never is."""
    now = [100.0]
    p = SimPeer(clock=lambda: now[0])
    sim, other = ("127.0.0.1", 1), ("127.0.0.1", 2)
    served = now[0]
    assert p.judge(sim, 2500, 10.0, served) == SERVE  # the first sim, as it comes
    assert p.judge(sim, 2500, 10.0, served) == SERVE  # a resend
    assert p.judge(sim, 5000, 10.1, served) == SERVE  # the next step
    assert p.judge(sim, 9_000_000, 50.0, served) == SERVE  # a free-running sim went on
    assert p.judge(other, 9_002_500, 50.0, served) == FOREIGN  # another address
    assert p.judge(other, 0, 0.0, served) == FOREIGN  # a new world, but the peer is not silent
    assert p.judge(sim, 2500, 10.0, served) == FOREIGN  # the peer's clock ran back
    assert not p.accepts(sim)  # nor its GPS or receiver then
    assert p.judge(sim, 9_002_500, 50.0, served) == SERVE and p.accepts(sim)
    assert not p.accepts(other)
    assert (p.foreign, p.discontinuous) == (4, 1)
    now[0] += NEW_SIM_AFTER_S - 0.1
    assert p.judge(other, 0, 0.0, served) == FOREIGN  # not silent long enough
    now[0] += 0.2
    assert p.judge(other, 9_005_000, 50.2, served) == FOREIGN  # the old world continued: a spoof
    assert p.judge(other, 9_002_500 + MAX_STEP_US + 1, 50.0, served) == NEW_WORLD  # clock jumped
    assert p.addr == other and p.new_worlds == 1
    served = now[0]
    now[0] += 2 * NEW_SIM_AFTER_S
    assert p.judge(sim, 9_002_500 + MAX_STEP_US + 2, 50.0 + 3 * WORLD_JUMP_M, served) == NEW_WORLD
    assert p.addr == sim and p.new_worlds == 2  # the altitude jumped: a new world too


def test_on_a_stream_link_the_clock_alone_tells_a_restarted_sim() -> None:
    """tcp or serial: one peer, no address (None); its clock running back is still a new world."""
    now = [0.0]
    p = SimPeer(clock=lambda: now[0])
    assert p.judge(None, 2500, 0.0, 0.0) == SERVE and p.judge(None, 5000, 0.0, 0.0) == SERVE
    assert p.judge(None, 2500, 0.0, 0.0) == FOREIGN and p.discontinuous == 1
    now[0] = NEW_SIM_AFTER_S
    assert p.judge(None, 2500, 0.0, 0.0) == NEW_WORLD


def test_reset_world_disarms_and_forgets_the_estimate() -> None:
    from protocol.hil import GpsFix

    v = Vehicle()
    t = 0
    for _ in range(400):  # 1 s at rest: calibrated
        t += 2500
        v.step(SensorFrame(time_us=t, accel_z_mps2=-9.81, pressure_alt_m=2.0), PilotInput(), t)
    v.feed_gps(GpsFix(time_us=t, fix_type=3, lat_deg=47.0, lon_deg=8.0, alt_m=400.0,
                      hdop=0.8, vdop=1.2, satellites=12))  # fmt: skip
    assert v.est.calibrated and v.pos.has_origin
    assert v.arm(force=True).ok and v.armed
    v.nav.set_home_here()
    v.reset_world("sim restarted (new world)")
    assert not v.armed and not v.nav.home_set
    assert not v.est.calibrated and not v.pos.has_origin and v.land.landed
    assert any("Disarming motors: sim restarted" in e.text for e in v.pop_events())
    v.step(SensorFrame(time_us=2500, accel_z_mps2=-9.81), PilotInput(), 2500)  # the new clock
    assert v.t_us == 2500 and not v.armed


def test_frames_after_the_sample_in_one_datagram(tmp_path):
    """The sim appends the truth to each sample: skipped unparsed. Any other frame after the
    sample (a battery report here) is still parsed and used."""
    svc = Service(
        f"udpin:127.0.0.1:{free_udp_port()}", [f"udpout:127.0.0.1:{free_udp_port()}"], 1, tmp_path
    )
    packer = open_link(f"udpout:127.0.0.1:{free_udp_port()}")
    try:
        mav = packer.mav
        sim = ("127.0.0.1", 40001)
        sample = bytes(sensor_frame_to_hil_sensor(mav, SensorFrame(time_us=2500)).pack(mav))
        truth = bytes(
            mav.hil_state_quaternion_encode(
                2500, [1, 0, 0, 0], 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0
            ).pack(mav)
        )  # fmt: skip
        battery = bytes(
            mav.battery_status_encode(
                0, 0, 1, 32767, [15500] + [65535] * 9, 1234, 0, -1, 80
            ).pack(mav)
        )  # fmt: skip
        assert svc.fast_sensor(sample + truth, sim)
        assert svc.last_t_us == 2500 and svc.battery_v != svc.battery_v  # NaN: no report yet
        assert svc.fast_sensor(
            bytes(sensor_frame_to_hil_sensor(mav, SensorFrame(time_us=5000)).pack(mav)) + battery,
            sim,
        )
        assert svc.last_t_us == 5000
        assert svc.battery_v == 15.5 and svc.battery_a == 12.34
    finally:
        packer.close()
        svc.close()


def test_a_resent_sample_is_answered_again_not_stepped_twice(tmp_path):
    """A sim that missed an answer resends the sample: the vehicle answers it again, byte for
    byte, without stepping its core a second time (a double step would change the flight)."""
    svc = Service(
        f"udpin:127.0.0.1:{free_udp_port()}", [f"udpout:127.0.0.1:{free_udp_port()}"], 1, tmp_path
    )
    sim = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sim.bind(("127.0.0.1", 0))
    sim.settimeout(5.0)
    packer = open_link(f"udpout:127.0.0.1:{free_udp_port()}")
    try:
        mav = packer.mav

        def sample(t_us: int) -> bytes:
            frame = SensorFrame(time_us=t_us, gyro_x_rps=0.1)
            return bytes(sensor_frame_to_hil_sensor(mav, frame).pack(mav))

        addr = sim.getsockname()
        assert svc.fast_sensor(sample(2500), addr)
        first = sim.recv(512)
        est = _estimator_state(svc)
        assert svc.fast_sensor(sample(2500), addr)  # the same sample again
        again = sim.recv(512)
        assert svc.steps == 1 and svc.resent_samples == 1
        assert again == first
        assert _estimator_state(svc) == est
        assert svc.fast_sensor(sample(5000), addr)
        assert sim.recv(512) != first and svc.steps == 2
        assert _estimator_state(svc) != est
    finally:
        packer.close()
        sim.close()
        svc.close()


def _estimator_state(svc: Service) -> dict[str, object]:
    est = svc.vehicle.est
    return {f: repr(getattr(est, f)) for f in STATE_FIELDS if not f.startswith("_values")}


# ---------------------------------------------------------------------------- real processes
WALL_S = 30.0  # bound of a wait on the wall clock (a loaded machine slows the lockstep)
SPEEDUP = "4"  # faster than real time, and few enough messages for a loaded machine
NEW_SIM_AFTER_TEST_S = 1.0  # --new-sim-after here (the default, 5 s, is judged in-process above)
ALT_HOLD = 2
THROTTLE_CLIMB_US, THROTTLE_HOLD_US = 1750, 1500


class PeerRig:
    """``python -m autopilot.service`` (``--new-sim-after 1``) and ``python -m sim``
    (--no-gps-errors: GPS_RAW_INT is the truth, 150 ms late) on loopback, a pymavlink GCS; the
    sim can be stopped, resumed, killed and replaced. Every process is killed by PID at the end."""

    def __init__(self, tmp: Path) -> None:
        self.tmp = tmp
        self.procs = Procs(tmp)
        self.gcs = open_link("udpin:127.0.0.1:0", 255, 190)
        self.gcs.mav.robust_parsing = True
        self.sim_port = free_udp_port()
        self.texts: list[str] = []
        self.last: dict[str, object] = {}
        self.last_ms = 0  # the vehicle clock: the last time_boot_ms heard (one link: in order)
        self.spoofed = 0  # samples sent from another port
        self.autopilot = self.procs.start([
            sys.executable, "-m", "autopilot.service", "--sim", f"udpin:127.0.0.1:{self.sim_port}",
            "--out", f"udpout:127.0.0.1:{self.gcs.port.getsockname()[1]}",
            "--state-dir", str(tmp), "-v", "--new-sim-after", str(NEW_SIM_AFTER_TEST_S),
        ], name="autopilot")  # fmt: skip
        self.sim = self.start_sim("sim-a")

    def start_sim(self, name: str) -> Proc:
        return self.procs.start(
            [*sim_command(self.sim_port, "--speedup", SPEEDUP, "--no-gps-errors"), "--record",
             str(self.tmp / f"{name}.csv")], name=name,
        )  # fmt: skip

    def close(self) -> None:
        self.procs.kill_all()
        self.gcs.close()

    # --- receive
    def pump(self, timeout_s: float = 0.05) -> object | None:
        m = self.gcs.recv_match(blocking=True, timeout=timeout_s)
        if m is None or m.get_srcSystem() != 1:
            return None
        kind = m.get_type()
        self.last[kind] = m
        if kind == "STATUSTEXT":  # MAVLink 2 chunks (id, chunk_seq) joined
            if m.id and m.chunk_seq > 0 and self.texts:
                self.texts[-1] += m.text
            else:
                self.texts.append(m.text)
        t = getattr(m, "time_boot_ms", None)
        if t is not None:
            self.last_ms = t
        return m

    def wait(self, cond, what: str, timeout_s: float = WALL_S) -> None:  # type: ignore[no-untyped-def]
        deadline = time.monotonic() + timeout_s
        while not cond():
            assert time.monotonic() < deadline, f"timed out waiting for {what}: {self.texts[-8:]}"
            self.pump()

    def wait_text(self, part: str, since: int = 0) -> str:
        self.wait(lambda: any(part in t for t in self.texts[since:]), repr(part))
        return next(t for t in self.texts[since:] if part in t)

    def vehicle_window(self, seconds: float) -> list:
        """Every message over ``seconds`` of the vehicle's clock (from now; from its new start
        if it starts again: a new world)."""
        start, got = self.last_ms, []
        deadline = time.monotonic() + WALL_S
        while self.last_ms - start < seconds * 1e3:
            assert time.monotonic() < deadline, f"the vehicle clock stalled: {self.texts[-8:]}"
            m = self.pump()
            if m is not None:
                got.append(m)
            start = min(start, self.last_ms)
        return got

    def armed(self) -> bool:
        hb = self.last.get("HEARTBEAT")
        return hb is not None and bool(hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)

    def height_m(self) -> float:
        return self.last["GLOBAL_POSITION_INT"].relative_alt * 1e-3  # type: ignore[attr-defined]

    # --- send
    def command(self, cmd: int, *p: float, tries: int = 1) -> int:
        result = -1
        for _ in range(tries):
            self.gcs.mav.command_long_send(1, 1, cmd, 0, *p, *([0.0] * (7 - len(p))))
            deadline = time.monotonic() + 5.0
            while time.monotonic() < deadline:
                m = self.pump()
                if m is not None and m.get_type() == "COMMAND_ACK" and m.command == cmd:
                    result = m.result
                    break
            if result == mavlink.MAV_RESULT_ACCEPTED:
                break
            self.vehicle_window(0.2)  # retry after 0.2 s of the vehicle's clock (calibrating)
        return result

    def throttle(self, pwm_us: int) -> None:  # the sim's transmitter (kept by the sim)
        assert self.command(CMD_SIM_RC, 0, 0, pwm_us, 0, 0, 0) == mavlink.MAV_RESULT_ACCEPTED

    def fly(self) -> None:
        """ALT_HOLD, armed, climbed to about 2.5 m and holding there."""
        self.wait(lambda: "HEARTBEAT" in self.last and self.last_ms > 0, "the vehicle")
        interval = mavlink.MAV_CMD_SET_MESSAGE_INTERVAL
        assert self.command(interval, mavlink.MAVLINK_MSG_ID_ATTITUDE, 20_000) == 0  # 50 Hz
        assert self.command(mavlink.MAV_CMD_DO_SET_MODE, 1, ALT_HOLD) == 0
        assert self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, tries=40) == 0
        self.throttle(THROTTLE_CLIMB_US)
        self.wait(lambda: "GLOBAL_POSITION_INT" in self.last and self.height_m() > 2.3, "2.3 m")
        self.throttle(THROTTLE_HOLD_US)
        self.vehicle_window(1.0)
        assert self.armed() and 2.0 < self.height_m() < 3.5, self.height_m()


@pytest.fixture(scope="module")
def peer_rig(tmp_path_factory: pytest.TempPathFactory):  # type: ignore[no-untyped-def]
    rig = PeerRig(tmp_path_factory.mktemp("peer"))
    try:
        yield rig
    finally:
        rig.close()


def test_a_spoofer_while_the_sim_is_stopped_is_never_served(peer_rig: PeerRig) -> None:
    """The issue's attack: the sim SIGSTOPped in a hover, sensor samples from another port that
    continue its clock (and claim the vehicle sank, which ALT_HOLD would answer with a climb),
    for longer than --new-sim-after. None is answered or stepped on: the vehicle clock stays
    stopped. The sim resumes: the same peer, the same flight, no climb. (A spoof claiming a new
    world before the timeout is refused too: in-process above, where it cannot race the load.)"""
    rig = peer_rig
    rig.fly()
    gps0_m = rig.last["GPS_RAW_INT"].alt * 1e-3  # type: ignore[attr-defined]
    height0_m = rig.height_m()
    os.kill(rig.sim.pid, signal.SIGSTOP)
    spoofer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        spoofer.bind(("127.0.0.1", 0))
        n_texts = len(rig.texts)
        rig.wait_text("Sim link lost", n_texts)
        stopped_ms = rig.last_ms
        # The clock continued: 50..75 ms past the last ATTITUDE (50 Hz), so never before the
        # last sample served and within MAX_STEP_US of it (not a new world, whenever it is
        # judged); the baro 0.3 m lower than it was (ALT_HOLD would climb).
        t0_us = stopped_ms * 1000 + 50_000
        frames = [SensorFrame(time_us=t0_us + (k % 10) * 2500, pressure_alt_m=height0_m - 0.3)
                  for k in range(400)]  # fmt: skip
        mav = rig.gcs.mav
        spoof_end = time.monotonic() + NEW_SIM_AFTER_TEST_S  # past the timeout
        for k, f in enumerate(frames):
            spoofer.sendto(bytes(sensor_frame_to_hil_sensor(mav, f).pack(mav)),
                           ("127.0.0.1", rig.sim_port))  # fmt: skip
            rig.spoofed += 1
            rig.pump((spoof_end - time.monotonic()) / (len(frames) - k))
        assert not select.select([spoofer], [], [], 0.3)[0], "a spoofed sample was answered"
        assert rig.last_ms == stopped_ms, "the vehicle stepped on a spoofed sample"
    finally:
        spoofer.close()
        os.kill(rig.sim.pid, signal.SIGCONT)
    rig.wait_text("Sim link back", n_texts)
    after = rig.vehicle_window(2.0)
    heights = [m.relative_alt * 1e-3 for m in after if m.get_type() == "GLOBAL_POSITION_INT"]
    gps = [m.alt * 1e-3 for m in after if m.get_type() == "GPS_RAW_INT"]
    assert heights and gps and rig.armed()
    assert max(abs(h - height0_m) for h in heights) < 0.5, (height0_m, heights)
    assert max(abs(g - gps0_m) for g in gps) < 0.5, (gps0_m, gps)  # the truth: no climb
    assert not any("new world" in t for t in rig.texts)


def test_a_second_autopilot_on_the_sim_port_is_refused(peer_rig: PeerRig) -> None:
    """The issue: a second `quadpilot autopilot` on the sim port took the sim link from the
    first (pymavlink's SO_REUSEADDR let it bind). Now: one line naming the first, exit 2. (As
    `python -m autopilot.service`, what `sitl` starts: the same code, fewer imports.)"""
    rig = peer_rig
    r = subprocess.run(
        [sys.executable, "-m", "autopilot.service", "--sim",  # `quadpilot autopilot`, lighter
         f"udpin:127.0.0.1:{rig.sim_port}", "--state-dir", str(rig.tmp / "second")],
        capture_output=True, text=True, timeout=120, check=False, cwd=ROOT,
    )  # fmt: skip
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert f"UDP port {rig.sim_port} is already in use by pid {rig.autopilot.pid} " in r.stderr
    assert "autopilot.service" in r.stderr and "Traceback" not in r.stderr


def test_a_restarted_sim_disarms_the_vehicle_instead_of_flying_it(peer_rig: PeerRig) -> None:
    """The sim killed in a hover, a new one started (a new world: its clock starts again, its
    vehicle on the ground): after --new-sim-after of silence it is served, the vehicle is
    disarmed and says why, and the new vehicle never leaves the ground (its truth). (Started
    after the kill: with both running, a stall of the old one's lockstep longer than this
    test's short --new-sim-after would let the new one in, as it should; in-process above.)"""
    rig = peer_rig
    if not (rig.armed() and rig.height_m() > 2.0):
        rig.fly()
    killed_at = time.monotonic()  # the old sim served until about now
    os.kill(rig.sim.pid, signal.SIGKILL)
    rig.sim.wait(10)
    n_texts = len(rig.texts)
    rig.sim = rig.start_sim("sim-b")
    text = rig.wait_text("estimate reset", n_texts)  # the whole text (it comes in two chunks)
    assert text == "Sim restarted (new world): disarmed, estimate reset"
    # not before the old one has been silent that long (a bound load cannot break: it only
    # makes the text later)
    assert time.monotonic() - killed_at >= NEW_SIM_AFTER_TEST_S - 0.05
    after = rig.vehicle_window(2.0)  # the new world's clock
    hbs = [m for m in after if m.get_type() == "HEARTBEAT"]
    assert hbs and not any(m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED for m in hbs)
    os.kill(rig.sim.pid, signal.SIGTERM)  # the record is written out on exit
    rig.sim.wait(10)
    rows = (rig.tmp / "sim-b.csv").read_text().splitlines()[1:]
    t_s = [int(r.split(",")[0]) * 1e-6 for r in rows]
    up_m = [-float(r.split(",")[3]) for r in rows]
    rpm = [max(float(x) for x in r.split(",")[11:15]) for r in rows]
    assert t_s[-1] >= 2.0 and max(up_m) < 0.05 and max(rpm) == 0.0, (t_s[-1], max(up_m), max(rpm))
    os.kill(rig.autopilot.pid, signal.SIGTERM)  # its last words: the sim link's counts
    rig.autopilot.wait(10)
    counts = rig.autopilot.stderr().rsplit("sim link: ", 1)[1].split()
    stats = dict(w.split("=") for w in counts[:3])
    assert int(stats["new_worlds"]) == 1, stats
    assert int(stats["foreign_sim_datagrams"]) >= rig.spoofed, (stats, rig.spoofed)  # counted
