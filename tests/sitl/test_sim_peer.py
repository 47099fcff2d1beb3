"""The autopilot serves one sim, known by its address and its clock (autopilot.service.sim_peer):
samples from anyone else are never served; a restarted sim (a new world) disarms the vehicle
and resets its estimate instead of flying it. In-process first, then over real processes."""

from __future__ import annotations

import socket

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
from protocol.hil import SensorFrame, sensor_frame_to_hil_sensor
from protocol.link import open_link
from tests.sitl.conftest import free_udp_port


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
