"""The sim link's byte transports for :class:`sim.server.SimServer`: ``send(bytes)``,
``recv() -> bytes | None`` (non-blocking), ``wait(timeout_s) -> bool`` and ``close()``.

A pymavlink ``mavudp`` is read raw (``recv`` + ``poll``/``select`` on its socket), not through
``mavfile.recv_match``; any other link (tcp, serial) goes through the mavfile's bytes.
"""

from __future__ import annotations

import select
import socket
import time
from typing import Any

from protocol.link import lockstep_spin_s

SPIN_S = lockstep_spin_s()  # busy-wait budget for a lockstep answer


class UdpTransport:
    """Raw datagrams on a pymavlink ``mavudp``'s socket.

    ``udpout`` (the default): the socket is connected to the destination (faster ``send``,
    only the peer's datagrams arrive). ``udpin``: replies go to the last sender; nothing is sent
    before one has been heard from.
    """

    def __init__(self, link: Any) -> None:
        self.sock: socket.socket = link.port
        self.sock.setblocking(False)
        self.server = bool(getattr(link, "udp_server", False))
        self.peer: tuple | None = None
        if not self.server:
            host, port = link.destination_addr
            self.peer = (socket.gethostbyname(host), int(port))
            self.sock.connect(self.peer)
        self._poll = select.poll()
        self._poll.register(self.sock.fileno(), select.POLLIN)
        self.send_errors = 0

    def send(self, data: bytes) -> None:
        try:
            if self.server:
                if self.peer is not None:
                    self.sock.sendto(data, self.peer)
            else:
                self.sock.send(data)
        except OSError:  # no one listening yet (ICMP refused) or buffer full: a lost datagram
            self.send_errors += 1

    def recv(self) -> bytes | None:
        try:
            if self.server:
                data, self.peer = self.sock.recvfrom(4096)
                return data
            return self.sock.recv(4096)
        except (BlockingIOError, InterruptedError, ConnectionRefusedError):
            return None

    def wait(self, timeout_s: float, spin: bool = True) -> bool:
        """Block until readable or ``timeout_s``; True if readable. Sub-millisecond precise.

        With ``spin`` (waiting for a lockstep answer) the first :data:`SPIN_S` are spent
        polling without sleeping: the answer usually comes within tens of µs, and a sleeping
        process takes about as long again to be woken (measured: see :mod:`sim.server`)."""
        if timeout_s <= 0.0:
            return False
        if spin and SPIN_S > 0.0:
            poll, clock = self._poll.poll, time.perf_counter
            end = clock() + min(SPIN_S, timeout_s)
            while True:
                if poll(0):
                    return True
                if clock() >= end:
                    break
            timeout_s -= SPIN_S
            if timeout_s <= 0.0:
                return False
        if timeout_s >= 0.02:  # poll is cheaper; its 1 ms granularity does not matter here
            return bool(self._poll.poll(timeout_s * 1000.0))
        return bool(select.select((self.sock,), (), (), timeout_s)[0])

    def close(self) -> None:
        self.sock.close()


class LinkTransport:
    """Any other pymavlink link (tcp, serial): bytes through the mavfile, select on its fd."""

    def __init__(self, link: Any) -> None:
        self.link = link
        self.send_errors = 0

    def send(self, data: bytes) -> None:
        try:
            self.link.write(data)
        except OSError:
            self.send_errors += 1

    def recv(self) -> bytes | None:
        try:
            data = self.link.recv(4096)
        except OSError:
            return None
        return bytes(data) if data else None

    def wait(self, timeout_s: float, spin: bool = True) -> bool:
        if timeout_s <= 0.0:
            return False
        fd = getattr(self.link, "fd", None)
        if fd is None:  # no selectable descriptor: short sleep, then try
            time.sleep(min(timeout_s, 0.001))
            return True
        return bool(select.select((fd,), (), (), timeout_s)[0])

    def close(self) -> None:
        self.link.close()


def transport_for(link: Any) -> UdpTransport | LinkTransport:
    from pymavlink import mavutil

    if isinstance(link, mavutil.mavudp):
        return UdpTransport(link)
    return LinkTransport(link)
