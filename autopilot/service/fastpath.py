"""The lockstep hot path without pymavlink's generic parser: decode a datagram that is exactly
one unsigned MAVLink 2 ``HIL_SENSOR`` straight into a :class:`~protocol.hil.SensorFrame`, and
frame ``HIL_ACTUATOR_CONTROLS`` byte for byte as pymavlink's ``pack`` would.

Anything else (other messages, signed frames, several messages in one datagram, a bad CRC) makes
:func:`decode_hil_sensor` return None and the caller falls back to the full parser, which counts
what is bad. Both ends use the message classes' own ``unpacker`` and ``crc_extra``, so a dialect
change cannot silently desynchronise them (checked against pymavlink in the tests).
"""

from __future__ import annotations

import struct

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from protocol.hil import SensorFrame

try:
    from fastcrc.crc16 import mcrf4xx as _mcrf4xx

    def crc16(data: bytes) -> int:
        return _mcrf4xx(data)

except ImportError:  # pragma: no cover - fastcrc is a declared dependency
    from pymavlink.dialects.v20.ardupilotmega import x25crc

    def crc16(data: bytes) -> int:
        return x25crc(data).crc


_HDR = struct.Struct("<BBBBBBBHB")
_CRC = struct.Struct("<H")
_SENSOR = mavlink.MAVLink_hil_sensor_message
_SENSOR_SIZE = _SENSOR.unpacker.size
_SENSOR_EXTRA = bytes([_SENSOR.crc_extra])
_SENSOR_UNPACK = _SENSOR.unpacker.unpack
_SENSOR_PADS = [bytes(_SENSOR_SIZE - k) for k in range(_SENSOR_SIZE + 1)]
_ACT = mavlink.MAVLink_hil_actuator_controls_message
_ACT_PACK = _ACT.unpacker.pack
_ACT_EXTRA = bytes([_ACT.crc_extra])
_ACT_ID = _ACT.id


def decode_hil_sensor(
    data: bytes, battery_voltage_v: float, battery_current_a: float
) -> SensorFrame | None:
    """The frame in ``data`` if it is exactly one valid unsigned HIL_SENSOR, else None."""
    n = len(data) - 12
    if (
        n < 1
        or n > _SENSOR_SIZE
        or data[0] != 0xFD
        or data[1] != n
        or data[2] != 0
        or data[7] != 107
        or data[8] != 0
        or data[9] != 0
    ):
        return None
    if crc16(data[1 : 10 + n] + _SENSOR_EXTRA) != _CRC.unpack_from(data, 10 + n)[0]:
        return None
    v = _SENSOR_UNPACK(data[10 : 10 + n] + _SENSOR_PADS[n])
    # wire order: time, acc xyz, gyro xyz, mag xyz, abs_p, diff_p, p_alt, temp, fields, id
    return SensorFrame(
        v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7], v[8], v[9], v[10], v[12], v[13],
        battery_voltage_v, battery_current_a, v[14],
    )  # fmt: skip


def frame_actuator_controls(
    mav: object, time_usec: int, controls: list[float], mode: int, flags: int
) -> bytes:
    """HIL_ACTUATOR_CONTROLS as pymavlink packs it (unsigned MAVLink 2), advancing ``mav.seq``."""
    payload = _ACT_PACK(time_usec, flags, *controls, mode).rstrip(b"\0") or b"\0"
    seq = mav.seq  # type: ignore[attr-defined]
    mav.seq = (seq + 1) & 255  # type: ignore[attr-defined]
    body = (
        _HDR.pack(
            0xFD, len(payload), 0, 0, seq,
            mav.srcSystem, mav.srcComponent,  # type: ignore[attr-defined]
            _ACT_ID & 0xFFFF, _ACT_ID >> 16,
        )
        + payload
    )  # fmt: skip
    return body + _CRC.pack(crc16(body[1:] + _ACT_EXTRA))
