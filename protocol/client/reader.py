"""The client's one reader of the link: a thread that receives every message, feeds the
telemetry state of the vehicle it follows, and hands copies to whoever subscribed (a command
waiting for its COMMAND_ACK, a mission transfer, a parameter read). It also sends the ground
station's heartbeat at 1 Hz, as a GCS does, so a vehicle reached through ``udpout:`` learns
where to answer. Sends from any thread go through one lock (pymavlink's sequence numbers)."""

from __future__ import annotations

import contextlib
import queue
import socket
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from protocol.client.telemetry import TelemetryState

HEARTBEAT_S = 1.0
POLL_S = 0.05  # the reader's longest sleep: close() waits at most this long for it
NOTIFY_S = 0.01  # waiters are woken at most this often by routine telemetry…
URGENT = frozenset({"HEARTBEAT", "CURRENT_MODE", "COMMAND_ACK", "STATUSTEXT", "MISSION_CURRENT",
                    "EXTENDED_SYS_STATE", "HOME_POSITION", "PARAM_VALUE"})  # …these at once  # fmt: skip
RCVBUF_BYTES = 1 << 20  # the vehicle at --speedup max sends a few thousand messages a second


class Subscription:
    """A queue of the messages ``match`` accepts, from the moment of subscribing."""

    def __init__(self, reader: Reader, match: Callable[[Any], bool]) -> None:
        self.reader = reader
        self.match = match
        self.queue: queue.SimpleQueue[Any] = queue.SimpleQueue()

    def get(self, timeout_s: float) -> Any | None:
        """The next message within ``timeout_s``, or None."""
        try:
            return self.queue.get(timeout=max(timeout_s, 0.0))
        except queue.Empty:
            return None


class QueuePort:
    """A :class:`protocol.mission_client.MissionPort` over a subscription: the mission transfers
    of ``protocol/mission_client.py`` run unchanged behind the reader thread."""

    def __init__(self, sub: Subscription) -> None:
        self.sub = sub

    def send(self, msg: Any) -> None:
        self.sub.reader.send(msg)

    def recv(self, types: Sequence[str], timeout_s: float) -> Any | None:
        deadline = time.monotonic() + timeout_s
        while (m := self.sub.get(deadline - time.monotonic())) is not None:
            if m.get_type() in types:
                return m
        return None


class Reader:
    """Owns ``link`` (a pymavlink connection): :meth:`start` the thread, :meth:`close` it."""

    def __init__(self, link: Any, sysid: int | None) -> None:
        self.link = link
        self.sysid = sysid  # the vehicle followed (None: the first one heard)
        self.state: TelemetryState | None = None
        self.cond = threading.Condition()  # guards state and subscriptions
        self.received = 0
        self.error: BaseException | None = None
        self._subs: list[Subscription] = []
        self._send_lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="quadpilot-client", daemon=True)
        self._last_notify = 0.0
        sock = getattr(link, "port", None)
        if isinstance(sock, socket.socket):
            with contextlib.suppress(OSError):
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RCVBUF_BYTES)

    def start(self) -> None:
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=2.0)
        with contextlib.suppress(Exception):
            self.link.close()

    def send(self, msg: Any) -> None:
        with self._send_lock:
            self.link.mav.send(msg)

    @contextlib.contextmanager
    def subscribe(self, match: Callable[[Any], bool]) -> Iterator[Subscription]:
        """Messages ``match`` accepts, queued from now until the block ends (subscribe, then
        send the request: nothing of the answer is missed)."""
        sub = Subscription(self, match)
        with self.cond:
            self._subs.append(sub)
        try:
            yield sub
        finally:
            with self.cond:
                self._subs.remove(sub)

    # ------------------------------------------------------------------ the thread
    def _run(self) -> None:
        link = self.link
        fd = getattr(link, "fd", None)
        next_hb = 0.0
        while not self._stop.is_set():
            now = time.monotonic()
            if now >= next_hb:
                next_hb = now + HEARTBEAT_S
                self._heartbeat()
            try:
                if fd is not None:
                    link.select(POLL_S)
                m = link.recv_msg()
                while m is not None and not self._stop.is_set():
                    self._dispatch(m)
                    m = link.recv_msg()
            except Exception as exc:  # a link error (serial unplugged …): keep the last one
                self.error = exc
                self._stop.wait(POLL_S)
            if fd is None:
                self._stop.wait(0.005)  # a link without a file descriptor: poll it

    def _heartbeat(self) -> None:
        msg = mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE, 3
        )
        with contextlib.suppress(Exception):  # udpin before the vehicle is heard: nowhere yet
            self.send(msg)

    def _dispatch(self, m: Any) -> None:
        kind = m.get_type()
        if kind == "BAD_DATA":
            return
        src = m.get_srcSystem()
        with self.cond:
            if self.sysid is None and kind == "HEARTBEAT" and _is_vehicle(m):
                self.sysid = src
            if src != self.sysid:
                return
            self.received += 1
            if self.state is None:
                self.state = TelemetryState(src)
            self.state.sysid = src
            if m.get_srcComponent() == 1:  # the autopilot (MAV_COMP_ID_AUTOPILOT1)
                self.state.update(m)
            for sub in self._subs:
                if sub.match(m):
                    sub.queue.put(m)
            now = time.monotonic()
            if kind in URGENT or now - self._last_notify >= NOTIFY_S:
                self._last_notify = now
                self.cond.notify_all()


def _is_vehicle(m: Any) -> bool:
    return m.type != mavlink.MAV_TYPE_GCS and m.autopilot != mavlink.MAV_AUTOPILOT_INVALID
