"""The MAVLink mission protocol, vehicle side, for mission, fence and rally lists (pure: returns
the messages; the service sends them and passes the wall clock in).

* **Upload**: MISSION_COUNT → MISSION_REQUEST_INT for item 0, 1, … as each arrives (as
  MISSION_ITEM_INT, or the legacy float MISSION_ITEM) → MISSION_ACK. Every item is checked
  (:func:`protocol.mission.check_item`); the first bad one ends the upload with its
  MAV_MISSION_RESULT. An item ahead of the one asked for is MAV_MISSION_INVALID_SEQUENCE; a
  repeat of an earlier one (a client's retry) is answered by asking again. Silence is answered
  by asking again every ``RETRY_S`` and, after ``RETRIES``, MAV_MISSION_OPERATION_CANCELLED.
  The list in force changes only when an upload completes: a failed or abandoned upload leaves
  the old one intact. One upload at a time: another sender meanwhile gets MAV_MISSION_DENIED.
* **Download**: MISSION_REQUEST_LIST → MISSION_COUNT; MISSION_REQUEST_INT / MISSION_REQUEST →
  the item (INT or float form); a seq past the end → MAV_MISSION_INVALID_SEQUENCE. Item 0 of the
  mission is home (ArduPilot's convention) once the vehicle has one.
* MISSION_CLEAR_ALL (one type, or MAV_MISSION_TYPE_ALL), MISSION_SET_CURRENT (→ MISSION_CURRENT).

Every change of a list is handed to ``save(mission_type, items)`` before it is in force or
acknowledged (the service writes the state dir atomically, fsync'd: a MISSION_ACK ACCEPTED means
the list is on disk); a save that fails (``OSError``) is MAV_MISSION_ERROR, the old list kept. The mission itself is handed to an :class:`Executor` — the vehicle's
AUTO mode, which owns the current item (MISSION_CURRENT, MISSION_SET_CURRENT) — or, without a
vehicle, to a :class:`ListExecutor` that only keeps the number.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable
from dataclasses import dataclass, field, replace
from typing import Protocol

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from protocol import mission as pm
from protocol.mission import MissionItem

RETRY_S = 1.5  # the mission service's default item timeout
RETRIES = 5
ALL_TYPES = mavlink.MAV_MISSION_TYPE_ALL
MAV_MISSION_ACCEPTED = mavlink.MAV_MISSION_ACCEPTED


@dataclass
class Upload:
    sender: Hashable  # (sysid, compid) of the client
    reply_to: object  # where the service sends (link, address)
    target: tuple[int, int]
    mission_type: int
    count: int
    items: list[MissionItem] = field(default_factory=list)
    last_request_s: float = 0.0
    retries: int = 0


Reply = tuple[object, object]  # (reply_to, message)

# MISSION_CURRENT.mission_state
NO_MISSION = mavlink.MISSION_STATE_NO_MISSION
NOT_STARTED = mavlink.MISSION_STATE_NOT_STARTED


class Executor(Protocol):
    """What flies the mission: its current item and state (MISSION_CURRENT's fields)."""

    current: int
    state: int
    active: bool

    def load(self, items: list[MissionItem]) -> None: ...

    def set_current(self, seq: int) -> bool: ...


@dataclass
class ListExecutor:
    """An :class:`Executor` that flies nothing (a server without a vehicle)."""

    current: int = 0
    state: int = NO_MISSION
    active: bool = False
    n: int = 0

    def load(self, items: list[MissionItem]) -> None:
        self.n = len(items)
        self.current = 1 if self.n > 1 else 0
        self.state = NOT_STARTED if self.n > 1 else NO_MISSION

    def set_current(self, seq: int) -> bool:
        if not 0 < seq < self.n:
            return False
        self.current = seq
        return True


class MissionServer:
    """The vehicle's mission, fence and rally lists and the protocol that changes them."""

    def __init__(
        self,
        lists: dict[int, list[MissionItem]] | None = None,
        save: Callable[[int, list[MissionItem]], None] | None = None,
        home: Callable[[], MissionItem | None] | None = None,
        executor: Executor | None = None,
        notify: Callable[[str], None] | None = None,
    ) -> None:
        self.lists: dict[int, list[MissionItem]] = {t: [] for t in pm.TYPES}
        for t, items in (lists or {}).items():
            self.lists[t] = pm.renumbered(items)
        self.save = save or (lambda t, items: None)
        self.home = home or (lambda: None)
        self.executor: Executor = executor if executor is not None else ListExecutor()
        self.notify = notify or (lambda text: None)  # a refusal's reason, for a STATUSTEXT
        self.executor.load(self.lists[pm.MISSION])
        self.upload: Upload | None = None
        self.uploads_done = 0
        self.uploads_failed = 0

    # ------------------------------------------------------------------ messages in
    def handle(
        self, msg: object, sender: tuple[int, int], reply_to: object, now_s: float
    ) -> list[object]:
        """The replies (to ``sender``) to one mission-protocol message."""
        t = msg.get_type()  # type: ignore[attr-defined]
        m = msg
        mtype = int(getattr(m, "mission_type", pm.MISSION))
        if t == "MISSION_COUNT":
            return self._count(int(m.count), mtype, sender, reply_to, now_s)  # type: ignore[attr-defined]
        if t in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            return self._item(m, sender, now_s)
        if t == "MISSION_REQUEST_LIST":
            if mtype not in pm.TYPES:
                return [self._ack(sender, mtype, mavlink.MAV_MISSION_UNSUPPORTED)]
            n = len(self.lists[mtype])
            return [mavlink.MAVLink_mission_count_message(sender[0], sender[1], n, mtype)]
        if t in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            return [self._send_item(int(m.seq), mtype, sender, t == "MISSION_REQUEST_INT")]  # type: ignore[attr-defined]
        if t == "MISSION_CLEAR_ALL":
            return [self._clear(mtype, sender)]
        if t == "MISSION_SET_CURRENT":
            self.executor.set_current(int(m.seq))  # type: ignore[attr-defined]
            return [self.current_message()]
        return []  # MISSION_ACK of a finished download: nothing to do

    def tick(self, now_s: float) -> list[Reply]:
        """Ask again for an item that did not come; give up after RETRIES."""
        up = self.upload
        if up is None or now_s - up.last_request_s < RETRY_S:
            return []
        if up.retries >= RETRIES:
            self.upload = None
            self.uploads_failed += 1
            self.notify(f"{pm.TYPE_NAMES[up.mission_type].capitalize()} upload failed: no item "
                        f"{len(up.items)} after {RETRIES} requests; the old list is kept")  # fmt: skip
            return [(up.reply_to, self._ack(up.target, up.mission_type,
                                            mavlink.MAV_MISSION_OPERATION_CANCELLED))]  # fmt: skip
        up.retries += 1
        up.last_request_s = now_s
        return [(up.reply_to, self._request(up))]

    @property
    def current(self) -> int:
        return self.executor.current

    def current_message(self) -> object:
        """MISSION_CURRENT: the item flown (or next), the count, the state, AUTO or not."""
        ex = self.executor
        n = len(self.lists[pm.MISSION])
        mode = (1 if ex.active else 2) if n > 1 else 0  # mission_mode: in AUTO / suspended
        return mavlink.MAVLink_mission_current_message(ex.current, n, ex.state, mode)

    # ------------------------------------------------------------------ the parts
    def _count(
        self, count: int, mtype: int, sender: tuple[int, int], reply_to: object, now_s: float
    ) -> list[object]:
        up = self.upload
        if up is not None and up.sender != sender:
            self.notify("Mission upload: refused, another upload is in progress")
            return [self._ack(sender, mtype, mavlink.MAV_MISSION_DENIED)]
        if mtype not in pm.TYPES:
            return [self._ack(sender, mtype, mavlink.MAV_MISSION_UNSUPPORTED)]
        if count > pm.MAX_ITEMS or count < 0:
            self.notify(f"Mission upload: refused, {count} items (at most {pm.MAX_ITEMS})")
            return [self._ack(sender, mtype, mavlink.MAV_MISSION_NO_SPACE)]
        if count == 0:
            self.upload = None
            return [self._clear(mtype, sender)]
        self.upload = Upload(sender, reply_to, sender, mtype, count, last_request_s=now_s)
        return [self._request(self.upload)]

    def _item(self, m: object, sender: tuple[int, int], now_s: float) -> list[object]:
        up = self.upload
        it = pm.item_from_message(m)
        mtype = int(getattr(m, "mission_type", pm.MISSION))
        if up is None or up.sender != sender:
            return [self._ack(sender, mtype, mavlink.MAV_MISSION_ERROR)]  # no upload of theirs
        if up.mission_type != mtype:
            return self._fail(up, mavlink.MAV_MISSION_ERROR, sender, "item of another list")
        if it is None:
            return self._fail(up, mavlink.MAV_MISSION_INVALID, sender, "item not readable")
        expected = len(up.items)
        if it.seq < expected:
            up.last_request_s = now_s
            return [self._request(up)]  # a repeat (the client's retry): ask for the next again
        if it.seq > expected:
            why_seq = f"item {it.seq} sent, item {expected} expected"
            return self._fail(up, mavlink.MAV_MISSION_INVALID_SEQUENCE, sender, why_seq)
        why = pm.check_item(it, mtype)
        if why is not None:
            return self._fail(up, why[0], sender, why[1])
        up.items.append(replace(it, current=0))
        up.retries = 0
        up.last_request_s = now_s
        if len(up.items) < up.count:
            return [self._request(up)]
        bad = pm.list_problem(up.items, mtype)
        if bad is not None:
            return self._fail(up, bad[0], sender, bad[1])
        try:
            self.save(mtype, up.items)  # on disk before it is in force and acknowledged
        except OSError as exc:
            return self._fail(up, mavlink.MAV_MISSION_ERROR, sender, f"cannot save: {exc}")
        self.lists[mtype] = up.items
        if mtype == pm.MISSION:
            self.executor.load(up.items)
        self.upload = None
        self.uploads_done += 1
        return [self._ack(sender, mtype, MAV_MISSION_ACCEPTED)]

    def _fail(self, up: Upload, result: int, sender: tuple[int, int], why: str) -> list[object]:
        self.notify(f"{pm.TYPE_NAMES[up.mission_type].capitalize()} upload failed: {why}")
        self.upload = None
        self.uploads_failed += 1
        return [self._ack(sender, up.mission_type, result)]

    def _send_item(self, seq: int, mtype: int, sender: tuple[int, int], as_int: bool) -> object:
        items = self.lists.get(mtype)
        if items is None or not 0 <= seq < len(items):
            return self._ack(sender, mtype, mavlink.MAV_MISSION_INVALID_SEQUENCE)
        it = items[seq]
        if mtype == pm.MISSION and seq == 0:
            home = self.home()
            if home is not None:
                it = home
        it = replace(it, current=1 if mtype == pm.MISSION and seq == self.current else 0)
        return pm.item_int_message(it, sender) if as_int else pm.item_float_message(it, sender)

    def _clear(self, mtype: int, sender: tuple[int, int]) -> object:
        types = pm.TYPES if mtype == ALL_TYPES else (mtype,) if mtype in pm.TYPES else ()
        if not types:
            return self._ack(sender, mtype, mavlink.MAV_MISSION_UNSUPPORTED)
        for t in types:
            try:
                self.save(t, [])
            except OSError as exc:
                self.notify(f"{pm.TYPE_NAMES[t].capitalize()} clear failed: cannot save: {exc}")
                return self._ack(sender, mtype, mavlink.MAV_MISSION_ERROR)
            self.lists[t] = []
        if pm.MISSION in types:
            self.executor.load([])
        return self._ack(sender, mtype, MAV_MISSION_ACCEPTED)

    def _request(self, up: Upload) -> object:
        return mavlink.MAVLink_mission_request_int_message(
            up.target[0], up.target[1], len(up.items), up.mission_type
        )

    @staticmethod
    def _ack(target: tuple[int, int], mtype: int, result: int) -> object:
        return mavlink.MAVLink_mission_ack_message(target[0], target[1], result, mtype)
