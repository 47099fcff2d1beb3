"""Hostile ground traffic, seeded: what ``quadpilot bench`` and the flood tests throw at the
vehicle's ground port (issue 12, "the control loop first"; docs/architecture.md §2).

* :func:`fuzz_frames` — a mix of random bytes, truncated and garbled MAVLink 2 frames, and
  frames of random messages of the dialect with random payloads and a valid CRC (half of those
  that carry a target addressed to the vehicle), so NaN, infinite and out-of-range fields reach
  every handler.
* :func:`request_frames` — a valid-request flood: HEARTBEAT, PARAM_REQUEST_LIST and
  REQUEST_MESSAGE (AUTOPILOT_VERSION) in turn, addressed to the vehicle.
* ``python -m sim.flood`` — sends them from a process of its own (a real attacker competes for
  the CPU): to ``--to HOST:PORT`` (a ``udpin`` ground port), or, with ``--listen PORT``, to
  whoever sends there first (a vehicle's ``udpout`` ground link, as ``quadpilot sitl
  --no-gcs`` has). ``--rate 0`` is as fast as the kernel takes them. It counts what comes back
  by message id and prints one ``flood: …`` line (sent, wall_s, rate, answers; ``downloads``:
  the PARAM_VALUEs that ended a parameter download).
"""

from __future__ import annotations

import argparse
import random
import re
import select
import socket
import struct
import sys
import time
from collections import Counter
from collections.abc import Sequence

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from protocol.fastframe import crc16

MAGIC_V2 = 0xFD
TICK_S = 0.001  # a paced flood sends what is due in bursts this often (no busy wait)
FLOOD_SYSID = 77  # the flooder's own system id (a stranger on the link)
_HDR = struct.Struct("<BBBBBBBHB")
_U16X2 = struct.Struct("<HH")
_TOKEN = re.compile(r"(\d*)([a-zA-Z?])")
PARAM_VALUE_ID = mavlink.MAVLINK_MSG_ID_PARAM_VALUE
COMMAND_ACK_ID = mavlink.MAVLINK_MSG_ID_COMMAND_ACK
AUTOPILOT_VERSION_ID = mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION


def _field_offsets(cls: type) -> dict[str, int]:
    """Byte offset of each field of ``cls`` in its wire-order payload."""
    offsets: dict[str, int] = {}
    fmt = cls.unpacker.format  # type: ignore[attr-defined]
    fmt = fmt.decode() if isinstance(fmt, bytes) else fmt
    pos = 0
    tokens = _TOKEN.findall(fmt.lstrip("<"))
    for name, (count, kind) in zip(cls.ordered_fieldnames, tokens, strict=True):  # type: ignore[attr-defined]
        offsets[name] = pos
        pos += struct.calcsize("<" + count + kind)
    return offsets


_CLASSES = sorted(mavlink.mavlink_map.values(), key=lambda c: c.id)
_OFFSETS = {c.id: _field_offsets(c) for c in _CLASSES}


def frame(
    msg_id: int, payload: bytes, seq: int = 0, sysid: int = FLOOD_SYSID, compid: int = 190
) -> bytes:
    """An unsigned MAVLink 2 frame of ``payload`` with the dialect's CRC for ``msg_id``."""
    crc_extra = mavlink.mavlink_map[msg_id].crc_extra
    body = _HDR.pack(MAGIC_V2, len(payload), 0, 0, seq & 255, sysid, compid, msg_id & 0xFFFF,
                     msg_id >> 16) + payload  # fmt: skip
    crc = crc16(body[1:] + bytes((crc_extra,)))
    return body + bytes((crc & 0xFF, crc >> 8))


def random_message(rng: random.Random, target_sysid: int, seq: int = 0) -> bytes:
    """A valid-CRC frame of a random message of the dialect with a random payload (random
    length up to the full one: MAVLink 2 zero-fills what is cut); targeted at
    ``target_sysid`` half of the time when the message has a target."""
    cls = rng.choice(_CLASSES)
    size = cls.unpacker.size  # type: ignore[attr-defined]
    payload = bytearray(rng.randbytes(size))
    offs = _OFFSETS[cls.id]
    if rng.random() < 0.5:
        for name, value in (("target_system", target_sysid), ("target", target_sysid),
                            ("target_component", rng.choice((0, 1)))):  # fmt: skip
            if name in offs:
                payload[offs[name]] = value
    cut = rng.randint(1, size) if rng.random() < 0.3 else size
    return frame(cls.id, bytes(payload[:cut]), seq, rng.randint(1, 255), rng.randint(0, 255))


def fuzz_frames(n: int, seed: int, target_sysid: int = 1) -> list[bytes]:
    """``n`` hostile datagrams: 25 % random bytes, 15 % truncated frames, 15 % garbled frames
    (a byte changed: bad CRC), 45 % valid-CRC random messages (:func:`random_message`)."""
    rng = random.Random(seed)
    out: list[bytes] = []
    for i in range(n):
        r = rng.random()
        if r < 0.25:
            out.append(rng.randbytes(rng.randint(1, 300)))
            continue
        good = random_message(rng, target_sysid, i)
        if r < 0.40:
            out.append(good[: rng.randint(1, len(good) - 1)])
        elif r < 0.55:
            b = bytearray(good)
            k = rng.randrange(1, len(b))
            b[k] ^= rng.randint(1, 255)
            out.append(bytes(b))
        else:
            out.append(good)
    return out


def request_frames(n: int, target_sysid: int = 1, sysid: int = FLOOD_SYSID) -> list[bytes]:
    """``n`` valid requests in turn: HEARTBEAT (a GCS's), PARAM_REQUEST_LIST, REQUEST_MESSAGE
    of AUTOPILOT_VERSION — each a legitimate message, together a flood."""
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=190)
    msgs = (
        mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3),
        mavlink.MAVLink_param_request_list_message(target_sysid, 1),
        mavlink.MAVLink_command_long_message(
            target_sysid,
            1,
            mavlink.MAV_CMD_REQUEST_MESSAGE,
            0,
            AUTOPILOT_VERSION_ID,
            0,
            0,
            0,
            0,
            0,
            0,
        ),
    )
    out = []
    for i in range(n):
        out.append(msgs[i % 3].pack(mav))
    return out


def _drain(sock: socket.socket, answers: Counter) -> None:
    while True:
        try:
            data = sock.recv(4096)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:  # ICMP unreachable (nobody there yet)
            return
        if len(data) >= 10 and data[0] == MAGIC_V2:
            msg_id = data[7] | data[8] << 8 | data[9] << 16
            answers[msg_id] += 1
            if msg_id == PARAM_VALUE_ID and len(data) >= 18:  # payload: value, count, index…
                count, index = _U16X2.unpack_from(data, 14)
                answers["downloads"] += index == count - 1  # a download's last value


def send(
    sock: socket.socket, addr: tuple, frames: Sequence[bytes], rate_hz: float = 0.0,
    duration_s: float = 0.0, settle_s: float = 0.5,
) -> tuple[int, float, Counter]:  # fmt: skip
    """Send ``frames`` (cycled for ``duration_s`` when given) to ``addr``: as fast as the
    kernel takes them (``rate_hz`` 0) or paced. (sent, wall seconds, answers by msg id)."""
    answers: Counter = Counter()
    sock.setblocking(False)
    n = len(frames)
    sent = 0
    t0 = time.perf_counter()
    end = t0 + duration_s if duration_s > 0 else None
    period = 1.0 / rate_hz if rate_hz > 0 else 0.0
    i = 0
    while end is not None or i < n:
        now = time.perf_counter()
        if end is not None and now >= end:
            break
        if period and sent >= (now - t0) * rate_hz:  # paced: what is due, each tick of 1 ms
            _drain(sock, answers)
            select.select([sock], [], [], TICK_S)
            continue
        try:
            sock.sendto(frames[i % n], addr)
            sent += 1
            i += 1
        except (BlockingIOError, InterruptedError):
            select.select([], [sock], [], 0.01)  # the kernel's queue is full: as it delivers
        except OSError:  # ICMP port unreachable from an earlier datagram: send on
            i += 1
        if (sent & 63) == 0:
            _drain(sock, answers)
    wall = time.perf_counter() - t0
    settle = time.monotonic() + settle_s  # answers still in flight
    while time.monotonic() < settle:
        if select.select([sock], [], [], 0.05)[0]:
            _drain(sock, answers)
    return sent, wall, answers


def flood(argv: list[str] | None = None) -> str:
    """Run a flood as the command line says (see :func:`main`); its ``flood: …`` line."""
    p = argparse.ArgumentParser(prog="python -m sim.flood", description=__doc__.split("\n\n")[0])
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--to", metavar="HOST:PORT", help="a udpin ground port")
    where.add_argument("--listen", type=int, metavar="PORT",
                       help="bind PORT and flood whoever sends there first")  # fmt: skip
    p.add_argument("--kind", choices=("fuzz", "requests"), default="fuzz")
    p.add_argument("--count", type=int, default=100_000, help="frames (fuzz)")
    p.add_argument("--rate", type=float, default=0.0, help="frames/s (0: as fast as it goes)")
    p.add_argument("--duration", type=float, default=0.0, help="seconds (requests)")
    p.add_argument("--settle", type=float, default=0.5, help="seconds to count answers after")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--sysid", type=int, default=1, help="the vehicle's system id")
    args = p.parse_args(argv)
    if args.kind == "fuzz":
        frames = fuzz_frames(args.count, args.seed, args.sysid)
    else:
        frames = request_frames(3 * 64, args.sysid)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        if args.to:
            host, port = args.to.rsplit(":", 1)
            sock.bind(("127.0.0.1", 0))
            addr: tuple = (host, int(port))
        else:
            sock.bind(("127.0.0.1", args.listen))
            if not select.select([sock], [], [], 30.0)[0]:
                return "flood: nobody sent to the listen port"
            _, addr = sock.recvfrom(4096)
        sent, wall, answers = send(sock, addr, frames, args.rate, args.duration, args.settle)
    named = " ".join(
        f"{mavlink.mavlink_map[k].msgname if k in mavlink.mavlink_map else k}={v}"
        for k, v in sorted(answers.items(), key=lambda kv: str(kv[0]))
    )
    return f"flood: sent={sent} wall_s={wall:.3f} rate={sent / max(wall, 1e-9):.0f} {named}"


def main(argv: list[str] | None = None) -> int:
    line = flood(argv)
    print(line, flush=True)
    return 0 if line.startswith("flood: sent=") else 1


if __name__ == "__main__":
    sys.exit(main())
