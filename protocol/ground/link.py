"""The ground station's link: a background thread that reads one MAVLink connection (or replays
a ``.tlog``), records every frame, and keeps :class:`protocol.ground.state.GroundState` up to date.

* Records every frame both ways in the ``.tlog`` (``tlog``; the GCS's own messages too, as
  MAVProxy's logs do, once anything was heard), with their times; the file is made on the first
  record and flushed within :data:`protocol.ground.tlog.FLUSH_S`.
* Connects with :func:`protocol.link.open_link` (any pymavlink connection string: ``udpin:``,
  ``udpout:``, ``tcp:``, serial ``DEV,BAUD``); on an error it closes and reconnects every
  ``RECONNECT_S`` (TCP included), saying so in :attr:`GcsLink.status`.
* Sends a GCS heartbeat at 1 Hz. When a vehicle is first heard it asks for the streams the
  screens need with ``SET_MESSAGE_INTERVAL`` and falls back to the legacy ``REQUEST_DATA_STREAM``
  when a vehicle refuses or does not answer (real autopilots send little unasked), and asks for
  ``AVAILABLE_MODES``.
* Commands (``COMMAND_LONG``) are tracked until their ``COMMAND_ACK``: resent with
  ``confirmation`` + 1 after ``COMMAND_RETRY_S``, at most ``COMMAND_ATTEMPTS`` times; the outcome
  (result name, or "no answer") lands in :attr:`GcsLink.results`.
* The UI reads the state under :attr:`GcsLink.lock` at its own pace; it never waits for the link.
* A replay (``replay``: a :class:`protocol.ground.replay.ReplayPlayer`) is read-only: nothing is
  sent, no command is tracked, and :attr:`GcsLink.clock` is the recorded time.
* MAVLink 2 signing (``signing_key``, :meth:`GcsLink.set_signing`, :meth:`GcsLink.setup_signing`;
  pymavlink signs and checks, :mod:`protocol.signing`): everything sent is signed; a message not
  signed with the key is dropped (HEARTBEAT and RADIO_STATUS are taken unsigned) and counted in
  ``state.link.signing_rejected``; the timestamp is kept up with the clock every
  ``SIGNING_CLOCK_S``, as MAVProxy's signing module does.
"""

from __future__ import annotations

import contextlib
import math
import select
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import all as mavlink

from protocol.ground.state import GroundState, VehicleView
from protocol.ground.tlog import TlogWriter
from protocol.link import mavutil, open_link
from protocol.signing import (
    allow_unsigned,
    guard_stream_timestamps,
    is_zero_key,
    signing_timestamp,
)

DIALECT = "all"  # ArduPilot's messages and the newer common ones (AVAILABLE_MODES …)
GCS_SYSID = 255
GCS_COMPID = 190  # MAV_COMP_ID_MISSIONPLANNER, as MAVProxy/QGC use
RECONNECT_S = 1.0
HEARTBEAT_S = 1.0
COMMAND_RETRY_S = 1.0
COMMAND_ATTEMPTS = 3
STREAM_ANSWER_S = 1.5  # no ACK to SET_MESSAGE_INTERVAL by then → REQUEST_DATA_STREAM
SIGNING_CLOCK_S = 10.0  # the signing timestamp is pushed up to the clock this often (MAVProxy)
INVALID_SIGNATURE = "Invalid signature"  # pymavlink's BAD_DATA reason for a refused signature

# What the screens need, Hz (SET_MESSAGE_INTERVAL); the legacy streams cover the same.
STREAMS_HZ: dict[int, float] = {
    mavlink.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: 2.0,
    mavlink.MAVLINK_MSG_ID_ATTITUDE: 20.0,
    mavlink.MAVLINK_MSG_ID_ATTITUDE_TARGET: 10.0,
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0,
    mavlink.MAVLINK_MSG_ID_VFR_HUD: 4.0,
    mavlink.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: 10.0,
    mavlink.MAVLINK_MSG_ID_RC_CHANNELS: 5.0,
    mavlink.MAVLINK_MSG_ID_BATTERY_STATUS: 1.0,
    mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: 2.0,  # the flight screen's GPS line
    mavlink.MAVLINK_MSG_ID_HOME_POSITION: 0.2,  # the map (ours sends these unasked, others not)
    mavlink.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
}
LEGACY_STREAMS_HZ = (
    (mavlink.MAV_DATA_STREAM_EXTENDED_STATUS, 2),
    (mavlink.MAV_DATA_STREAM_POSITION, 5),
    (mavlink.MAV_DATA_STREAM_EXTRA1, 20),
    (mavlink.MAV_DATA_STREAM_EXTRA2, 4),
    (mavlink.MAV_DATA_STREAM_EXTRA3, 2),
    (mavlink.MAV_DATA_STREAM_RC_CHANNELS, 5),
)
AVAILABLE_MODES_ID = 435
RESULT_NAMES = {
    v: k.removeprefix("MAV_RESULT_")
    for k, v in vars(mavlink).items()
    if k.startswith("MAV_RESULT_")
}


@dataclass
class PendingCommand:
    target: tuple[int, int]
    command: int
    params: tuple[float, ...]
    label: str
    sent_s: float
    attempts: int = 1
    frame: int | None = None  # COMMAND_INT's frame (params 5, 6 then degE7); None: COMMAND_LONG
    detail: str = ""  # what was asked, for the result line (e.g. "5 m/s from 0°")
    first_sent_s: float = math.nan  # the first attempt (``sent_s`` moves with each retry)

    def __post_init__(self) -> None:
        if self.first_sent_s != self.first_sent_s:
            self.first_sent_s = self.sent_s


@dataclass(frozen=True)
class CommandResult:
    label: str
    command: int
    result: int  # MAV_RESULT, or −1 for "no answer"
    t_s: float
    sent_s: float = math.nan  # when the command was first sent (NaN: unknown)
    detail: str = ""  # what was asked (PendingCommand.detail)

    @property
    def ok(self) -> bool:
        return self.result == mavlink.MAV_RESULT_ACCEPTED

    @property
    def text(self) -> str:
        if self.result < 0:
            return f"{self.label}: no answer"
        return f"{self.label}: {RESULT_NAMES.get(self.result, str(self.result))}"


@dataclass
class _StreamSetup:
    asked_s: float
    answered: int = 0
    refused: int = 0
    legacy: bool = False


@dataclass
class GcsLink:
    """One connection (``url``) or one replay (``replay``: a :class:`protocol.ground.replay.ReplayPlayer`)."""

    url: str
    state: GroundState = field(default_factory=GroundState)
    tlog: TlogWriter | None = None
    replay: object | None = None
    request_streams: bool = True
    clock: Callable[[], float] = time.monotonic
    signing_key: bytes | None = None  # MAVLink 2 signing with this key (None: unsigned)

    def __post_init__(self) -> None:
        self.lock = threading.RLock()
        self.status = "starting"
        self.connected = False
        self.results: deque[CommandResult] = deque(maxlen=50)
        self.result_count = 0  # results ever added (the deque keeps the last 50)
        self.listeners: list[Callable[[object, float], None]] = []
        self._conn: mavutil.mavfile | None = None
        # (sysid, command) → the ones awaiting an ACK, oldest first (an ACK names only the
        # command, so two of the same kind are answered in the order they were sent)
        self._pending: dict[tuple[int, int], deque[PendingCommand]] = {}
        self._streams: dict[int, _StreamSetup] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="gcs-link", daemon=True)
        self._next_hb = 0.0
        self._next_signing_clock = 0.0
        self.state.link.signing = self.signing_key is not None
        self.read_only = self.replay is not None
        self.reset_listeners: list[Callable[[], None]] = []  # after a replay's seek back
        self.replay_gcs_frames = 0  # the ground station's own messages passed over in a replay
        if self.replay is not None:
            self.clock = self.replay.now_s  # type: ignore[attr-defined]  # the recorded time

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> GcsLink:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=3.0)
        self._close()
        if self.tlog is not None:
            self.tlog.close()

    def _close(self) -> None:
        conn, self._conn = self._conn, None
        self.connected = False
        if conn is not None:
            with contextlib.suppress(Exception):
                conn.close()

    # ------------------------------------------------------------------ the thread
    def _run(self) -> None:
        if self.replay is not None:
            from protocol.ground.replay import serve_replay

            serve_replay(self, self.replay, self._stop)  # type: ignore[arg-type]
            return
        while not self._stop.is_set():
            try:
                extra = {"retries": 1} if self.url.startswith("tcp") else {}  # we retry here
                self._conn = open_link(self.url, GCS_SYSID, GCS_COMPID, dialect=DIALECT, **extra)
                self._conn.mav.robust_parsing = True
                self._conn.mav.set_send_callback(self._on_sent)
                with self.lock:
                    self._apply_signing(self._conn)
            except Exception as exc:
                self.status = f"cannot open {self.url}: {exc}"
                self._stop.wait(RECONNECT_S)
                continue
            self.status = f"listening on {self.url}" if "in:" in self.url else f"{self.url}"
            self.connected = True
            try:
                self._serve(self._conn)
            except Exception as exc:
                self.status = f"link lost ({exc}); reconnecting"
            self._close()
            if not self._stop.is_set():
                self._stop.wait(RECONNECT_S)

    def _serve(self, conn: mavutil.mavfile) -> None:
        fd = getattr(conn, "fd", None)
        while not self._stop.is_set():
            now = self.clock()
            self._housekeeping(now)
            if fd is not None:
                select.select([fd], [], [], 0.05)
            msg = conn.recv_msg()
            while msg is not None:
                self._on_message(msg)
                msg = conn.recv_msg()
            if fd is None:
                self._stop.wait(0.01)

    def feed(self, msg: object, now_s: float) -> None:
        """One message of a replay, at its recorded time ``now_s`` (not recorded again)."""
        self._on_message(msg, record=False, now_s=now_s)

    def reset_state(self) -> None:
        """Start the state afresh (a replay seeking back rebuilds it from the log's start)."""
        with self.lock:
            self.state = GroundState()
            self.state.link.signing = self.signing_key is not None
            self._pending.clear()
            self._streams.clear()
            for listener in self.reset_listeners:
                listener()

    def _on_sent(self, msg: object) -> None:
        """pymavlink's send callback (the sender holds the lock): the frame goes in the log,
        once anything was heard (a GCS that never heard a vehicle leaves no log of its own
        heartbeats, which a ``udpin:`` link sends to nobody until then)."""
        if self.tlog is not None and self.state.link.received:
            if msg.get_type() == "SETUP_SIGNING":  # type: ignore[attr-defined]
                return  # it carries the secret key: never in a log file
            self.tlog.write(bytes(msg.get_msgbuf()))  # type: ignore[attr-defined]

    def _on_message(self, msg: object, record: bool = True, now_s: float | None = None) -> None:
        now = self.clock() if now_s is None else now_s
        kind = msg.get_type()  # type: ignore[attr-defined]
        with self.lock:
            if kind == "BAD_DATA":
                if getattr(msg, "reason", "") == INVALID_SIGNATURE:
                    self.state.link.signing_rejected += 1
                else:
                    self.state.link.on_bad()
                return
            if record and self.tlog is not None:
                self.tlog.write(bytes(msg.get_msgbuf()))  # type: ignore[attr-defined]
            v = self.state.on_message(msg, now)
            if kind == "COMMAND_ACK":
                self._on_ack(msg, now)
            if v is not None and kind == "HEARTBEAT" and v.sysid not in self._streams:
                self._setup_streams(v, now)
            for listener in self.listeners:
                listener(msg, now)

    # ------------------------------------------------------------------ housekeeping
    def _housekeeping(self, now: float) -> None:
        if now >= self._next_hb:
            self._next_hb = now + HEARTBEAT_S
            self._send(lambda mav: mav.heartbeat_send(
                mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE
            ))  # fmt: skip
        with self.lock:
            if self.tlog is not None:
                self.tlog.flush_due()
            if now >= self._next_signing_clock:
                self._next_signing_clock = now + SIGNING_CLOCK_S
                conn = self._conn
                sig = conn.mav.signing if conn is not None else None
                if sig is not None and sig.sign_outgoing:
                    sig.timestamp = max(sig.timestamp, signing_timestamp())
            for key, queue in list(self._pending.items()):
                for pc in list(queue):
                    if now - pc.sent_s < COMMAND_RETRY_S:
                        continue
                    if pc.attempts >= COMMAND_ATTEMPTS:
                        queue.remove(pc)
                        self._result(CommandResult(pc.label, pc.command, -1, now,
                                                   pc.first_sent_s, pc.detail))  # fmt: skip
                        continue
                    pc.attempts += 1
                    pc.sent_s = now
                    self._send_command(pc, confirmation=pc.attempts - 1)
                if not queue:
                    del self._pending[key]
            for sysid, st in self._streams.items():
                if not st.legacy and not st.answered and now - st.asked_s > STREAM_ANSWER_S:
                    self._legacy_streams(sysid)

    def _setup_streams(self, v: VehicleView, now: float) -> None:
        self._streams[v.sysid] = _StreamSetup(now)
        if not self.request_streams:
            return
        target = (v.sysid, v.compid)
        for msgid, hz in STREAMS_HZ.items():
            self.send_message_interval(target, msgid, hz)
        for msgid in (mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, AVAILABLE_MODES_ID,
                      mavlink.MAVLINK_MSG_ID_HOME_POSITION):  # fmt: skip
            self._send(lambda mav, m=msgid: mav.command_long_send(
                *target, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, m, 0, 0, 0, 0, 0, 0
            ))  # fmt: skip

    def _legacy_streams(self, sysid: int) -> None:
        st = self._streams[sysid]
        st.legacy = True
        v = self.state.vehicles.get(sysid)
        comp = v.compid if v is not None else 1
        for stream, hz in LEGACY_STREAMS_HZ:
            self._send(lambda mav, s=stream, hz=hz: mav.request_data_stream_send(
                sysid, comp, s, hz, 1
            ))  # fmt: skip

    def _on_ack(self, m: object, now: float) -> None:
        src = m.get_srcSystem()  # type: ignore[attr-defined]
        cmd, result = m.command, m.result  # type: ignore[attr-defined]
        if result == mavlink.MAV_RESULT_IN_PROGRESS:
            return
        queue = self._pending.get((src, cmd))
        if queue:
            pc = queue.popleft()
            if not queue:
                del self._pending[(src, cmd)]
            self._result(CommandResult(pc.label, cmd, result, now, pc.first_sent_s, pc.detail))
            return
        if cmd == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL and src in self._streams:
            st = self._streams[src]
            if result == mavlink.MAV_RESULT_ACCEPTED:
                st.answered += 1
            else:
                st.refused += 1
                if not st.legacy and st.refused >= len(STREAMS_HZ) // 2:
                    self._legacy_streams(src)

    # ------------------------------------------------------------------ signing
    def _apply_signing(self, conn: mavutil.mavfile) -> None:
        key = self.signing_key
        if key is None:
            conn.disable_signing()
        else:  # from the clock (as MAVProxy), never back from one already used (a new key)
            ts = max(conn.mav.signing.timestamp, signing_timestamp())
            conn.setup_signing(key, sign_outgoing=True, allow_unsigned_callback=allow_unsigned,
                               initial_timestamp=ts)  # fmt: skip
            guard_stream_timestamps(conn.mav)
        self.state.link.signing = key is not None

    def set_signing(self, key: bytes | None) -> None:
        """Sign with ``key`` from now on and refuse what is not signed with it (None: off)."""
        with self.lock:
            self.signing_key = key
            self.state.link.signing = key is not None
            if self._conn is not None:
                self._apply_signing(self._conn)

    def setup_signing(self, key: bytes) -> bool:
        """SETUP_SIGNING with ``key`` to the selected vehicle (sent as the link is now: signed
        or not), then the link signs with it; an all-zero key turns signing off on both
        (MAVProxy's ``signing setup`` / ``signing remove``). False: no vehicle or no link."""
        v = self.state.vehicle
        if v is None or self.read_only:
            return False
        ts = signing_timestamp()
        sent = self._send(lambda mav: mav.setup_signing_send(v.sysid, v.compid, list(key), ts))
        if sent:
            self.set_signing(None if is_zero_key(key) else key)
        return sent

    # ------------------------------------------------------------------ sending
    def _send(self, fn: Callable[[Any], None]) -> bool:
        conn = self._conn
        if conn is None or self.read_only:
            return False
        with self.lock:
            try:
                fn(conn.mav)
            except Exception:
                return False
        return True

    def send(self, fn: Callable[[Any], None]) -> bool:
        """Send with the link's pymavlink ``mav`` (e.g. ``lambda mav: mav.rc_channels_...``).
        False when there is no connection (or in a replay)."""
        return self._send(fn)

    def send_message_interval(self, target: tuple[int, int], msgid: int, hz: float) -> bool:
        """SET_MESSAGE_INTERVAL, sent once and not tracked (its ACKs feed the stream setup)."""
        return self.send(lambda mav: mav.command_long_send(
            *target, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msgid, 1e6 / hz, 0, 0, 0, 0, 0
        ))  # fmt: skip

    def command(self, cmd: int, *params: float, label: str = "", detail: str = "") -> bool:
        """COMMAND_LONG to the selected vehicle, tracked until its ACK (see module); ``detail``
        (what was asked) comes back on its result. In a replay nothing is sent or tracked (a
        recorded ACK answers nothing): False."""
        v = self.state.vehicle
        if self.read_only:
            return False
        if v is None:
            self._result(CommandResult(label or str(cmd), cmd, -1, self.clock()))
            return False
        p = tuple(float(x) for x in params) + (0.0,) * (7 - len(params))
        pc = PendingCommand((v.sysid, v.compid), cmd, p, label or str(cmd), self.clock(),
                            detail=detail)  # fmt: skip
        with self.lock:
            self._pending.setdefault((v.sysid, cmd), deque()).append(pc)
        return self._send_command(pc, 0)

    def command_int(self, frame: int, cmd: int, p1: float, p2: float, p3: float, p4: float,
                    x_e7: int, y_e7: int, z: float, label: str = "") -> bool:  # fmt: skip
        """COMMAND_INT (a position as degE7 in ``frame``) to the selected vehicle, tracked
        until its ACK as :meth:`command` is (in a replay: nothing, False)."""
        v = self.state.vehicle
        if self.read_only:
            return False
        if v is None:
            self._result(CommandResult(label or str(cmd), cmd, -1, self.clock()))
            return False
        params = (float(p1), float(p2), float(p3), float(p4), float(x_e7), float(y_e7), float(z))
        pc = PendingCommand((v.sysid, v.compid), cmd, params, label or str(cmd), self.clock(),
                            frame=frame)  # fmt: skip
        with self.lock:
            self._pending.setdefault((v.sysid, cmd), deque()).append(pc)
        return self._send_command(pc, 0)

    def _send_command(self, pc: PendingCommand, confirmation: int) -> bool:
        if pc.frame is not None:
            p = pc.params
            return self._send(lambda mav: mav.command_int_send(
                *pc.target, pc.frame, pc.command, 0, 0, *p[:4], int(p[4]), int(p[5]), p[6]
            ))  # fmt: skip
        return self._send(lambda mav: mav.command_long_send(
            *pc.target, pc.command, confirmation, *pc.params
        ))  # fmt: skip

    def _result(self, r: CommandResult) -> None:
        self.results.append(r)
        self.result_count += 1

    def new_results(self, seen: int) -> tuple[list[CommandResult], int]:
        """The results after the first ``seen`` ever added (those still kept), and the count."""
        fresh = min(self.result_count - seen, len(self.results))
        return (list(self.results)[-fresh:] if fresh > 0 else []), self.result_count

    def pending_commands(self) -> list[str]:
        with self.lock:
            return [pc.label for queue in self._pending.values() for pc in queue]
