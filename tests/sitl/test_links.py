"""The vehicle's endpoints: a telemetry frame packed once is re-sequenced per link, valid."""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from autopilot.service.links import Endpoint


def test_reframe_gives_each_link_its_own_sequence_and_a_valid_crc() -> None:
    a = Endpoint("udpout:127.0.0.1:9", 7)  # never sent to: framing only
    b = Endpoint("udpout:127.0.0.1:9", 7)
    try:
        b.mav.seq = 200
        msg = mavlink.MAVLink_attitude_message(1234, 0.1, -0.2, 0.3, 0.0, 0.0, 0.0)
        for k in range(300):  # across a wrap
            frame = a.pack(msg)
            assert frame is not None
            other = b.reframe(frame, msg.crc_extra)
            parsed = mavlink.MAVLink(None).decode(bytearray(other))  # checks the CRC
            assert parsed.get_seq() == (200 + k) % 256 and parsed.get_srcSystem() == 7
            assert parsed.time_boot_ms == 1234 and abs(parsed.pitch + 0.2) < 1e-6
            assert other[:4] == frame[:4] and other[5:-2] == frame[5:-2]
    finally:
        a.conn.close()
        b.conn.close()
