"""The fast MAVLink 2 framing (:mod:`protocol.fastframe`) byte for byte against pymavlink: the
sim's per-step messages and the autopilot's answer, and the decoders of a lone HIL_SENSOR and
a lone HIL_ACTUATOR_CONTROLS datagram (anything else falls back to pymavlink's parser)."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from protocol.fastframe import (
    ActuatorDecoder,
    Framer,
    LoneFrameDecoder,
    decode_hil_sensor,
    frame_actuator_controls,
    is_frame_of,
)
from protocol.hil import (
    SensorFrame,
    hil_sensor_to_sensor_frame,
    motor_commands_from_pwm,
    sensor_frame_to_hil_sensor,
)
from protocol.link import mavutil, open_link

ML = mavutil.mavlink


# ---- the sim's framing (a link's MAVLink object) -----------------------------------------------
@pytest.fixture
def mav():
    link = open_link("udpout:127.0.0.1:9", 3, 51)  # never sent to: pack/decode only
    yield link.mav
    link.close()


def test_framer_is_byte_identical_to_pymavlink(mav):
    f = SensorFrame(time_us=2_500, accel_z_mps2=-9.7, gyro_x_rps=0.01, pressure_alt_m=1.5)
    fields = (
        f.time_us, f.accel_x_mps2, f.accel_y_mps2, f.accel_z_mps2, f.gyro_x_rps, f.gyro_y_rps,
        f.gyro_z_rps, f.mag_x_gauss, f.mag_y_gauss, f.mag_z_gauss, f.abs_pressure_hpa, 0.0,
        f.pressure_alt_m, f.temperature_c, f.fields_updated, 0,
    )  # fmt: skip
    fr = Framer(mav, ML.MAVLink_hil_sensor_message)
    for _ in range(300):  # across a sequence-number wrap
        seq = mav.seq
        ours = fr.frame(*fields)
        mav.seq = seq
        assert ours == sensor_frame_to_hil_sensor(mav, f).pack(mav)
    zero = Framer(mav, ML.MAVLink_hil_state_quaternion_message)
    seq = mav.seq
    ours = zero.frame(0, 1.0, 0.0, 0.0, 0.0, *([0] * 14))
    mav.seq = seq
    ref = mav.hil_state_quaternion_encode(
        0, [1.0, 0, 0, 0], 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0
    )
    assert ours == ref.pack(mav)


def test_actuator_decoder_matches_pymavlink_and_rejects_others(mav):
    dec = ActuatorDecoder(ML.MAVLink_hil_actuator_controls_message)
    for controls, mode in (([0.25, 0.5, 0.75, 1.0] + [0.0] * 12, 128), ([0.0] * 16, 0)):
        wire = mav.hil_actuator_controls_encode(123_456, controls, mode, 1).pack(mav)
        got = dec.decode(wire)
        assert got == (123_456, 1, *controls[:4], mode)
        bad = bytearray(wire)
        bad[-1] ^= 0xFF  # CRC
        assert dec.decode(bytes(bad)) is None
    assert dec.decode(mav.heartbeat_encode(2, 3, 0, 0, 0).pack(mav)) is None
    two = mav.hil_actuator_controls_encode(1, [0.5] * 16, 0, 1).pack(mav) * 2
    assert dec.decode(two) is None  # not exactly one frame: pymavlink's parser takes it


@pytest.mark.parametrize(
    ("cls", "args"),
    [
        (ML.MAVLink_hil_gps_message,
         (123, 3, 473977420, 85455940, 488000, 80, 120, 5, 1, -2, 3, 100, 14)),
        (ML.MAVLink_hil_rc_inputs_raw_message,
         (5, 1500, 1500, 1000, 1500, 1100, 0, 0, 0, 65535, 65535, 65535, 65535, 255)),
        (ML.MAVLink_battery_status_message,
         (0, 0, 1, 32767, [16000] + [65535] * 9, 300, 40, -1, 90)),
        (ML.MAVLink_hil_rc_inputs_raw_message, (0,) * 14),  # all zeros: a 1-byte payload
    ],
)  # fmt: skip
def test_lone_frame_decoder_gives_pymavlinks_message(mav, cls, args):
    wire = cls(*args).pack(mav)
    ref = ML.MAVLink(None).decode(bytearray(wire))
    got = LoneFrameDecoder(cls).decode_message(wire)
    assert got is not None and got.get_type() == ref.get_type()
    assert got.to_dict() == ref.to_dict()
    dec = LoneFrameDecoder(cls)
    bad = bytearray(wire)
    bad[-2] ^= 0x55
    assert dec.decode_message(bytes(bad)) is None  # CRC
    assert dec.decode_message(wire + wire) is None  # two frames: pymavlink's parser
    assert dec.decode_message(mav.heartbeat_encode(2, 3, 0, 0, 0).pack(mav)) is None


# ---- the autopilot's side -------------------------------------------------------------------
def test_fastpath_matches_pymavlink() -> None:
    mav = mavlink.MAVLink(None, 1, 200)
    f = SensorFrame(123456789, 0.1, -0.2, -9.8, 0.01, 0.02, -0.03, 0.2, 0.0, 0.4, 1000.5, 12.5)
    data = bytes(sensor_frame_to_hil_sensor(mav, f).pack(mav))
    got = decode_hil_sensor(data, 16.0, 2.5)
    ref = hil_sensor_to_sensor_frame(mav.decode(bytearray(data)), 16.0, 2.5)
    assert got == ref
    bad = bytearray(data)
    bad[-1] ^= 1
    assert decode_hil_sensor(bytes(bad), 16.0, 2.5) is None
    # the sim appends the previous sample's truth: the first frame is decoded, the rest left
    truth = bytes(
        mav.hil_state_quaternion_encode(
            1, [1, 0, 0, 0], 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0
        ).pack(mav)
    )  # fmt: skip
    assert decode_hil_sensor(data + truth, 16.0, 2.5) == ref
    assert decode_hil_sensor(data[:-1], 16.0, 2.5) is None  # truncated
    assert decode_hil_sensor(truth + data, 16.0, 2.5) is None  # not first: the full parser
    assert is_frame_of(truth, mavlink.MAVLINK_MSG_ID_HIL_STATE_QUATERNION)
    assert not is_frame_of(truth + b"x", mavlink.MAVLINK_MSG_ID_HIL_STATE_QUATERNION)
    assert not is_frame_of(data, mavlink.MAVLINK_MSG_ID_HIL_STATE_QUATERNION)
    a, b = mavlink.MAVLink(None, 1, 1), mavlink.MAVLink(None, 1, 1)
    c = motor_commands_from_pwm((1100.0, 1500.0, 1900.0, 1234.5))
    ours = frame_actuator_controls(a, 42, c, 128, 1)
    theirs = bytes(mavlink.MAVLink_hil_actuator_controls_message(42, c, 128, 1).pack(b))
    assert ours == theirs and a.seq == 1
    b.seq = 1  # pymavlink's pack does not advance seq (send does)
    assert frame_actuator_controls(a, 0, [0.0] * 16, 0, 0) == bytes(
        mavlink.MAVLink_hil_actuator_controls_message(0, [0.0] * 16, 0, 0).pack(b)
    )
