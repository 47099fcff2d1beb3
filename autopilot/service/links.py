"""Endpoints of the vehicle process: one :class:`Endpoint` per connection string.

Each wraps a pymavlink connection (opened by :func:`protocol.link.open_link`) but reads and
writes UDP itself, one datagram at a time, so that

* every message is known with the address it came from (replies go to whoever wrote);
* a truncated or garbage datagram never leaks bytes into the parse of the next one (the parser
  is reset per datagram) and never raises: it is counted in :attr:`Endpoint.bad`;
* a ``udpin`` endpoint only sends telemetry to addresses that have sent valid MAVLink 2;
* with MAVLink 2 signing on (:meth:`Endpoint.set_signing`: pymavlink signs and checks), every
  message sent is signed and a message refused for its signature (unsigned, badly signed or
  replayed; HEARTBEAT and RADIO_STATUS are taken unsigned) is counted in
  :attr:`LinkStats.signing_rejected` (README "Signing").

Non-UDP endpoints (``tcp:``, ``tcpin:``, serial) use pymavlink's own byte stream.
"""

from __future__ import annotations

import contextlib
import socket
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

from protocol.fastframe import crc16
from protocol.link import open_link
from protocol.signing import allow_unsigned, guard_stream_timestamps

UDP_MAX = 65535
MAX_DATAGRAMS_PER_POLL = 64
MAGIC_V2 = 0xFD
INVALID_SIGNATURE = "Invalid signature"  # pymavlink's BAD_DATA reason for a refused signature
_HEADER_V1_PLUS_CRC = 8


@dataclass
class LinkStats:
    received: int = 0  # valid MAVLink 2 messages
    bad: int = 0  # garbage, bad CRC, truncated, MAVLink 1, parse errors
    wrong_target: int = 0  # valid, but addressed to another system/component
    signing_rejected: int = 0  # signing on: unsigned, badly signed or replayed (not in ``bad``)
    sent: int = 0
    send_errors: int = 0


@dataclass(eq=False)
class Endpoint:
    """One link: ``url`` opened as a pymavlink connection speaking as ``sysid``/``compid``."""

    url: str
    sysid: int
    compid: int = 1
    stats: LinkStats = field(default_factory=LinkStats)

    def __post_init__(self) -> None:
        self.conn = open_link(self.url, self.sysid, self.compid)
        self.mav = self.conn.mav
        self.mav.robust_parsing = True
        sock = getattr(self.conn, "port", None)
        self.udp: socket.socket | None = (
            sock if isinstance(sock, socket.socket) and (sock.type == socket.SOCK_DGRAM) else None
        )
        self.is_server = bool(getattr(self.conn, "udp_server", False))
        self.destination: tuple | None = (
            None if self.udp is None or self.is_server else self.conn.destination_addr
        )
        self.clients: set[tuple] = set()

    # ------------------------------------------------------------------ receive
    def fileno(self) -> int | None:
        try:
            return self.udp.fileno() if self.udp is not None else int(self.conn.fd)
        except (TypeError, ValueError, OSError, AttributeError):
            return None

    def poll(
        self, fast: Callable[[bytes, object], bool] | None = None
    ) -> Iterator[tuple[object, object]]:
        """Yield ``(message, reply_address)`` for every valid MAVLink 2 message waiting now.

        ``fast(datagram, address)`` may take a datagram first (True = handled)."""
        if self.udp is None:
            yield from self._poll_stream()
            return
        for _ in range(MAX_DATAGRAMS_PER_POLL):
            try:
                data, addr = self.udp.recvfrom(UDP_MAX)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # e.g. ICMP port unreachable reported on a udpout socket
                return
            if fast is not None and fast(data, addr):
                self.stats.received += 1
                continue
            for msg in self.parse_datagram(data):
                if self.is_server:
                    self.clients.add(addr)
                yield msg, addr

    def parse_datagram(self, data: bytes) -> list:
        mav = self.mav
        mav.buf = bytearray()
        mav.buf_index = 0
        mav.expected_length = _HEADER_V1_PLUS_CRC
        mav.have_prefix_error = False
        try:
            msgs = mav.parse_buffer(data) or []
        except Exception:
            self.stats.bad += 1
            return []
        good = []
        for m in msgs:
            if self._valid(m):
                good.append(m)
        if not msgs:  # nothing complete in it: truncated
            self.stats.bad += 1
        return good

    def _valid(self, m: object) -> bool:
        try:
            if m.get_type() == "BAD_DATA" and getattr(m, "reason", "") == INVALID_SIGNATURE:  # type: ignore[attr-defined]
                self.stats.signing_rejected += 1
                return False
            if m.get_type() == "BAD_DATA" or m.get_msgbuf()[0] != MAGIC_V2:  # type: ignore[attr-defined]
                self.stats.bad += 1
                return False
        except Exception:
            self.stats.bad += 1
            return False
        self.stats.received += 1
        return True

    def _poll_stream(self) -> Iterator[tuple[object, object]]:
        for _ in range(MAX_DATAGRAMS_PER_POLL):
            try:
                m = self.conn.recv_msg()
            except Exception:
                self.stats.bad += 1
                continue
            if m is None:
                return
            if self._valid(m):
                yield m, None

    # ------------------------------------------------------------------ signing
    @property
    def signing(self) -> bool:
        return self.mav.signing.secret_key is not None

    def set_signing(self, key: bytes | None, timestamp: int = 0, link_id: int = 0) -> None:
        """Sign everything sent and refuse what is not signed with ``key`` (None: off), from
        ``timestamp`` (10 µs since 2015), as link ``link_id`` of this system."""
        if key is None:
            self.conn.disable_signing()
            return
        self.conn.setup_signing(key, sign_outgoing=True, allow_unsigned_callback=allow_unsigned,
                                initial_timestamp=timestamp, link_id=link_id)  # fmt: skip
        guard_stream_timestamps(self.mav)

    # ------------------------------------------------------------------ send
    def send(self, msg: object, addr: object = None) -> None:
        """Send to ``addr`` (a reply) or, with None, to every destination of this link."""
        buf = self.pack(msg)
        if buf is not None:
            self.send_bytes(buf, addr)

    def pack(self, msg: object) -> bytes | None:
        """``msg`` framed with this link's sequence number (advanced); None if it cannot be."""
        mav = self.mav
        try:
            buf = msg.pack(mav)  # type: ignore[attr-defined]
        except Exception:
            self.stats.send_errors += 1
            return None
        mav.seq = (mav.seq + 1) % 256
        return buf

    def reframe(self, frame: bytes, crc_extra: int) -> bytes:
        """An unsigned MAVLink 2 ``frame`` packed by another link (same system and component),
        with this link's sequence number (advanced) and the CRC recomputed (never for a signed
        link: a signature covers the sequence number, see ``Service.broadcast``)."""
        mav = self.mav
        b = bytearray(frame)
        b[4] = mav.seq
        mav.seq = (mav.seq + 1) % 256
        crc = crc16(bytes(b[1:-2]) + bytes((crc_extra,)))
        b[-2] = crc & 0xFF
        b[-1] = crc >> 8
        return bytes(b)

    def send_bytes(self, buf: bytes, addr: object = None) -> None:
        """Send an already framed message (the lockstep hot path) to ``addr`` or, with None, to
        every destination of this link."""
        try:
            if self.udp is not None and addr is not None:
                self.udp.sendto(buf, addr)
            elif self.udp is None:
                self.conn.write(buf)
            elif self.destination is not None:
                self.udp.sendto(buf, self.destination)
            else:
                for a in self.clients:
                    self.udp.sendto(buf, a)
            self.stats.sent += 1
        except OSError:
            self.stats.send_errors += 1

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.conn.close()
