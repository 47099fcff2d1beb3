"""The autopilot serves one sim: while it is attached, samples from another address are ignored."""

from __future__ import annotations

import socket

from autopilot.estimator import STATE_FIELDS
from autopilot.service.service import Service
from protocol.hil import SensorFrame, sensor_frame_to_hil_sensor
from protocol.link import open_link
from tests.sitl.conftest import free_udp_port


def test_a_foreign_sample_cannot_take_over_the_lockstep(tmp_path):
    svc = Service(
        f"udpin:127.0.0.1:{free_udp_port()}", [f"udpout:127.0.0.1:{free_udp_port()}"], 1, tmp_path
    )
    packer = open_link(f"udpout:127.0.0.1:{free_udp_port()}")
    try:

        def datagram(t_us: int) -> bytes:
            msg = sensor_frame_to_hil_sensor(packer.mav, SensorFrame(time_us=t_us))
            return bytes(msg.pack(packer.mav))

        sim, intruder = ("127.0.0.1", 40001), ("127.0.0.1", 40002)
        assert svc.fast_sensor(datagram(2500), sim)
        assert svc.last_t_us == 2500 and svc.sim_addr == sim
        assert svc.fast_sensor(datagram(9_000_000), intruder)  # decoded, but not stepped on
        assert svc.last_t_us == 2500 and svc.sim_addr == sim
        assert svc.foreign_sim_datagrams == 1
        assert svc.fast_sensor(datagram(5000), sim)
        assert svc.last_t_us == 5000
        svc.last_sensor_wall -= 10.0  # the sim has been silent: a new sim may attach
        assert svc.fast_sensor(datagram(7500), intruder)
        assert svc.sim_addr == intruder and svc.last_t_us == 7500
    finally:
        packer.close()
        svc.close()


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
