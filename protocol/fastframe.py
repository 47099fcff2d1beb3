"""MAVLink 2 fast framing for the lockstep hot path, shared by the sim and the autopilot.

The per-step messages are framed with ``struct`` + fastcrc rather than pymavlink's
``encode().pack()`` (~2 µs vs ~11 µs), and a datagram holding exactly one unsigned
``HIL_SENSOR`` or ``HIL_ACTUATOR_CONTROLS`` is decoded directly (~2 µs vs ~15 µs).

* :func:`crc16` — the MAVLink CRC (X.25 / MCRF4XX): fastcrc, or pymavlink's pure one.
* :class:`Framer` — frames one message class from its fields in wire order, byte for byte what
  pymavlink's ``pack`` gives (unsigned MAVLink 2); :func:`frame_actuator_controls` is a one-off
  ``HIL_ACTUATOR_CONTROLS`` (hot loops keep a :class:`Framer`).
* :func:`decode_hil_sensor` and :class:`ActuatorDecoder` — decode a datagram that is exactly one
  unsigned ``HIL_SENSOR`` / ``HIL_ACTUATOR_CONTROLS``. Anything else (other messages, signed
  frames, several messages in one datagram, a bad CRC) gives None and the caller falls back to
  pymavlink's parser, which counts what is bad.

Everything uses the message classes' own ``unpacker`` and ``crc_extra``, so a dialect change
cannot silently desynchronise the two ends (checked against pymavlink in the tests). Signing is
not supported on the sim link.
"""

from __future__ import annotations

import struct
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from protocol.hil import SensorFrame

try:
    from fastcrc.crc16 import mcrf4xx as crc16
except ImportError:  # pragma: no cover - fastcrc is a declared dependency

    def crc16(data: bytes) -> int:
        from pymavlink.generator.mavcrc import x25crc_slow

        return x25crc_slow(data).crc


HIL_SENSOR = mavlink.MAVLink_hil_sensor_message
HIL_ACTUATOR_CONTROLS = mavlink.MAVLink_hil_actuator_controls_message

MAGIC_V2 = 0xFD
_HDR = struct.Struct("<BBBBBBBHB")  # MAVLink 2: magic len incompat compat seq sys comp id16 id8
_CRC = struct.Struct("<H")


class Framer:
    """Frames one message type from its fields in *wire order* (``cls.ordered_fieldnames``,
    arrays flattened), byte for byte what pymavlink's ``pack`` gives (unsigned MAVLink 2).

    ``mav`` is the link's pymavlink ``MAVLink`` object: its ``seq``, ``srcSystem`` and
    ``srcComponent`` are used and ``seq`` is advanced, so frames interleave with pymavlink's own.
    """

    def __init__(self, mav: Any, msg_class: Any) -> None:
        self.mav = mav
        self._pack = msg_class.unpacker.pack
        self._extra = bytes([msg_class.crc_extra])
        self._id = msg_class.id

    def frame(self, *fields: Any) -> bytes:
        payload = self._pack(*fields).rstrip(b"\0") or b"\0"  # MAVLink 2 trims trailing zeros
        mav = self.mav
        seq = mav.seq
        mav.seq = (seq + 1) & 255
        i = self._id
        body = (
            _HDR.pack(
                MAGIC_V2, len(payload), 0, 0, seq, mav.srcSystem, mav.srcComponent, i & 0xFFFF,
                i >> 16,
            )
            + payload
        )  # fmt: skip
        return body + _CRC.pack(crc16(body[1:] + self._extra))


def frame_actuator_controls(
    mav: Any, time_usec: int, controls: list[float], mode: int, flags: int
) -> bytes:
    """One HIL_ACTUATOR_CONTROLS as pymavlink packs it (unsigned MAVLink 2), advancing
    ``mav.seq``. A hot loop keeps ``Framer(mav, HIL_ACTUATOR_CONTROLS)`` instead."""
    return Framer(mav, HIL_ACTUATOR_CONTROLS).frame(time_usec, flags, *controls, mode)


def _lone_frame_tables(msg_class: Any) -> tuple[int, int, bytes, Any, list[bytes]]:
    """``(id, max payload, crc_extra byte, unpack, zero pads by payload length)`` for decoding a
    datagram that is one frame of ``msg_class`` (the payload's trailing zeros were trimmed)."""
    size = msg_class.unpacker.size
    pads = [bytes(size - k) for k in range(size + 1)]
    return msg_class.id, size, bytes([msg_class.crc_extra]), msg_class.unpacker.unpack, pads


# The two decoders below are the same check written out for each message (no call in between:
# they run once per lockstep step on each side).
_SENSOR_ID, _SENSOR_SIZE, _SENSOR_EXTRA, _SENSOR_UNPACK, _SENSOR_PADS = _lone_frame_tables(
    HIL_SENSOR
)


def decode_hil_sensor(
    data: bytes, battery_voltage_v: float, battery_current_a: float
) -> SensorFrame | None:
    """The frame in ``data`` if ``data`` starts with a valid unsigned HIL_SENSOR (more frames may
    follow it: they start at ``12 + data[1]``), else None."""
    if len(data) < 13:
        return None
    n = data[1]
    if (
        n < 1
        or n > _SENSOR_SIZE
        or len(data) < 12 + n
        or data[0] != MAGIC_V2
        or data[2] != 0
        or data[7] != _SENSOR_ID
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


def is_frame_of(data: bytes, msg_id: int) -> bool:
    """Whether ``data`` is exactly one unsigned MAVLink 2 frame with id ``msg_id`` (< 256) by its
    header — no CRC check: for skipping a frame nobody here reads."""
    return (
        len(data) >= 13
        and data[0] == MAGIC_V2
        and len(data) == 12 + data[1]
        and data[2] == 0
        and data[7] == msg_id
        and data[8] == 0
        and data[9] == 0
    )


class LoneFrame:
    """Checks and unpacks a datagram that is exactly one unsigned MAVLink 2 frame of
    ``msg_class`` (the dialect's class)."""

    def __init__(self, msg_class: Any) -> None:
        self._id, self._size, self._extra, self._unpack, self._pads = _lone_frame_tables(msg_class)

    @property
    def msg_id(self) -> int:
        return self._id

    def fields(self, data: bytes) -> tuple | None:
        """Every field in wire order (arrays flattened), or None when ``data`` is not exactly
        one valid unsigned frame of this message."""
        n = len(data) - 12
        if (
            n < 1
            or n > self._size
            or data[0] != MAGIC_V2
            or data[1] != n
            or data[2] != 0
            or data[7] != self._id
            or data[8] != 0
            or data[9] != 0
        ):
            return None
        if crc16(data[1 : 10 + n] + self._extra) != _CRC.unpack_from(data, 10 + n)[0]:
            return None
        return self._unpack(data[10 : 10 + n] + self._pads[n])



class ActuatorDecoder(LoneFrame):
    """Decodes a datagram that is exactly one unsigned MAVLink 2 ``HIL_ACTUATOR_CONTROLS``.

    :meth:`decode` returns ``(time_usec, flags, c0, c1, c2, c3, mode)`` or ``None`` when the
    bytes are anything else (or fail the CRC); the caller then uses pymavlink's parser.
    """

    def __init__(self, msg_class: Any = HIL_ACTUATOR_CONTROLS) -> None:
        super().__init__(msg_class)

    def decode(self, data: bytes) -> tuple | None:
        v = self.fields(data)
        return None if v is None else (v[0], v[1], v[2], v[3], v[4], v[5], v[18])


class LoneFrameDecoder(LoneFrame):
    """Decodes a datagram that is exactly one unsigned MAVLink 2 frame of ``msg_class`` (with no
    char fields) into the pymavlink message object, without pymavlink's byte-wise parser
    (~4 µs vs ~50 µs): for the sim link's 50–10 Hz messages (HIL_RC_INPUTS_RAW, HIL_GPS,
    BATTERY_STATUS). None for anything else (the caller falls back to pymavlink)."""

    def __init__(self, msg_class: Any) -> None:
        super().__init__(msg_class)
        self._cls = msg_class
        groups = []
        start = 0
        for n in msg_class.array_lengths:  # per field in wire order; 0 = a scalar
            groups.append((start, n))
            start += n if n else 1
        self._groups = groups
        self._orders = list(msg_class.orders)  # declaration order → wire order

    def decode_message(self, data: bytes) -> Any | None:
        v = self.fields(data)
        if v is None:
            return None
        wire = [v[s] if k == 0 else list(v[s : s + k]) for s, k in self._groups]
        return self._cls(*[wire[o] for o in self._orders])
