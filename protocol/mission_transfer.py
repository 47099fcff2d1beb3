"""The mission protocol, client side, as non-blocking state machines: no threads, no sockets and
no clock of their own. A transfer is fed the vehicle's messages and the time and returns the
messages to send, so a program that must never block (the GCS's message loop) can run it;
:mod:`protocol.mission_client` is the blocking form over a pymavlink link.

* :class:`Upload`: MISSION_COUNT → (MISSION_REQUEST_INT or the legacy MISSION_REQUEST for item
  *n* → that item) … → the vehicle's MISSION_ACK (accepted, or its MAV_MISSION_RESULT).
* :class:`Download`: MISSION_REQUEST_LIST → MISSION_COUNT → MISSION_REQUEST_INT 0, 1, … →
  our MISSION_ACK. Item 0 of a mission is the vehicle's home (docs/architecture.md §3).
* :class:`Clear`: MISSION_CLEAR_ALL → MISSION_ACK.

Each works on one list (``mission_type``: mission, fence or rally). Silence for ``RETRY_S`` (the
mission service's item timeout, docs/architecture.md §3 "Missions") re-sends the last message;
after ``RETRIES`` re-sends the transfer ends with MAV_MISSION_OPERATION_CANCELLED (and tells the
vehicle so). Progress is :attr:`Transfer.done` of :attr:`Transfer.total`; the outcome
:attr:`Transfer.result` (a MAV_MISSION_RESULT and a line of text). Only messages from the
target system, addressed to us (or to everyone) and about the same list are taken.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from protocol.mission import (
    MISSION,
    TYPE_NAMES,
    MissionItem,
    item_float_message,
    item_from_message,
    item_int_message,
)
from protocol.names import command_name, result_name

RETRY_S = 1.5  # the mission service's default item timeout (docs/architecture.md §3)
RETRIES = 5  # re-sends before giving up, as the vehicle's side does
ACCEPTED = mavlink.MAV_MISSION_ACCEPTED
CANCELLED = mavlink.MAV_MISSION_OPERATION_CANCELLED
OWN_IDS = (255, 190)  # a ground station's (sysid, compid), as protocol.ground.link uses


@dataclass(frozen=True)
class TransferResult:
    result: int  # MAV_MISSION_RESULT; ACCEPTED (0) is success
    text: str

    @property
    def ok(self) -> bool:
        return self.result == ACCEPTED


@dataclass
class Transfer:
    """What the three transfers share: the target, the list, retries, progress and result."""

    target: tuple[int, int]  # the vehicle (sysid, compid)
    mission_type: int = MISSION
    own: tuple[int, int] = OWN_IDS  # who we are: replies to others are not ours
    retry_s: float = RETRY_S
    retries: int = RETRIES
    done: int = 0
    total: int = 0
    result: TransferResult | None = None
    resent: int = 0  # re-sends so far, this step (reset by every answer)
    _last: object | None = field(default=None, repr=False)  # what a silence re-sends
    _last_s: float = field(default=0.0, repr=False)

    verb = "transfer"

    @property
    def finished(self) -> bool:
        return self.result is not None

    @property
    def label(self) -> str:
        """``upload mission``, ``download fence``, ``clear rally``."""
        return f"{self.verb} {TYPE_NAMES.get(self.mission_type, str(self.mission_type))}"

    def start(self, now_s: float) -> list[object]:
        raise NotImplementedError

    def on_message(self, msg: object, now_s: float) -> list[object]:
        """The replies to one message (none when it is not for this transfer)."""
        if self.finished or not self._ours(msg):
            return []
        return self._on(msg, msg.get_type(), now_s)  # type: ignore[attr-defined]

    def tick(self, now_s: float) -> list[object]:
        """Re-send after a silence of ``retry_s``; give up after ``retries`` re-sends."""
        if self.finished or self._last is None or now_s - self._last_s < self.retry_s:
            return []
        if self.resent >= self.retries:
            tries = self.retries + 1
            self._finish(CANCELLED, f"no answer from the vehicle ({tries} tries, "
                                    f"{self.retry_s:g} s apart)")  # fmt: skip
            return [self._ack(CANCELLED)]
        self.resent += 1
        self._last_s = now_s
        self._resending(now_s)
        return [self._last]

    def _resending(self, now_s: float) -> None:
        """The last message goes again at ``now_s`` (a hook for the upload's duplicates)."""

    def cancel(self) -> list[object]:
        """Stop now (the operator's choice); the vehicle is told."""
        if self.finished:
            return []
        self._finish(CANCELLED, "cancelled")
        return [self._ack(CANCELLED)]

    # ------------------------------------------------------------------ the parts
    def _on(self, msg: object, kind: str, now_s: float) -> list[object]:
        raise NotImplementedError

    def _ours(self, msg: object) -> bool:
        if msg.get_srcSystem() != self.target[0]:  # type: ignore[attr-defined]
            return False
        if self.target[1] and msg.get_srcComponent() != self.target[1]:  # type: ignore[attr-defined]
            return False
        if getattr(msg, "target_system", 0) not in (0, self.own[0]):
            return False
        if getattr(msg, "target_component", 0) not in (0, self.own[1]):
            return False
        return int(getattr(msg, "mission_type", MISSION)) == self.mission_type

    def _send(self, msg: object, now_s: float) -> list[object]:
        """Send ``msg``; it is what a silence re-sends. An answer came: the retries restart."""
        self._last, self._last_s, self.resent = msg, now_s, 0
        return [msg]

    def _finish(self, result: int, text: str) -> None:
        self.result = TransferResult(result, text)
        self._last = None

    def _ack(self, result: int) -> object:
        return mavlink.MAVLink_mission_ack_message(*self.target, result, self.mission_type)


@dataclass
class Upload(Transfer):
    """Send ``items`` (renumbered in order) as the vehicle's ``mission_type`` list."""

    items: list[MissionItem] = field(default_factory=list)
    _asked: int = field(default=-1, repr=False)  # the last item the vehicle asked for
    _sent: tuple[int, float] = field(default=(-1, 0.0), repr=False)  # (seq, when) last sent

    verb = "upload"

    def start(self, now_s: float) -> list[object]:
        self.total = len(self.items)
        count = mavlink.MAVLink_mission_count_message(*self.target, self.total, self.mission_type)
        return self._send(count, now_s)

    def _on(self, msg: object, kind: str, now_s: float) -> list[object]:
        if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            seq = int(msg.seq)  # type: ignore[attr-defined]
            if not 0 <= seq < self.total:
                return []  # not an item of ours: the vehicle's silence timer will speak
            if self._sent[0] == seq and now_s - self._sent[1] < self.retry_s / 2:
                # both sides' timers ran out at once: the vehicle's request and our re-send
                # crossed. Answering both would double every message to the end.
                return []
            self._asked = max(self._asked, seq)
            self._sent = (seq, now_s)
            self.done = max(self.done, seq)  # asking for n: the ones before it were taken
            it = self.items[seq]
            it = MissionItem(seq, it.frame, it.command, it.current, it.autocontinue, it.param1,
                             it.param2, it.param3, it.param4, it.x, it.y, it.z, self.mission_type)  # fmt: skip
            as_int = kind == "MISSION_REQUEST_INT"
            send = item_int_message if as_int else item_float_message
            return self._send(send(it, self.target), now_s)
        if kind == "MISSION_ACK":
            result = int(msg.type)  # type: ignore[attr-defined]
            if result == ACCEPTED:
                self.done = self.total
                self._finish(ACCEPTED, f"{self.label}: {self.total} items accepted")
            else:
                self._finish(result, self._refusal(result))
        return []

    def _resending(self, now_s: float) -> None:
        if self._sent[0] >= 0:
            self._sent = (self._sent[0], now_s)

    def _refusal(self, result: int) -> str:
        name = result_name(result)
        if self._asked < 0:
            return f"{name}: the vehicle refused the {self.total}-item {self.label.split()[1]}"
        it = self.items[self._asked]
        text = f"{name}: item {self._asked} ({command_name(it.command)}, frame {it.frame}) refused"
        if self._asked == self.total - 1 and self.resent:
            # a lost final ACK: the vehicle may hold the list already and not know our re-send
            text += " after a re-send of the last item: the upload may have completed"
        return text


@dataclass
class Download(Transfer):
    """Read the vehicle's ``mission_type`` list into :attr:`items`."""

    items: list[MissionItem] = field(default_factory=list)
    _counted: bool = field(default=False, repr=False)

    verb = "download"

    def start(self, now_s: float) -> list[object]:
        ask = mavlink.MAVLink_mission_request_list_message(*self.target, self.mission_type)
        return self._send(ask, now_s)

    def _on(self, msg: object, kind: str, now_s: float) -> list[object]:
        if kind == "MISSION_COUNT":
            if self._counted:
                return []  # our re-sent MISSION_REQUEST_LIST crossed the answer
            self._counted = True
            self.total = max(0, int(msg.count))  # type: ignore[attr-defined]
            return self._next(now_s)
        if kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            if not self._counted or int(msg.seq) != len(self.items):  # type: ignore[attr-defined]
                return []  # a late duplicate of one we have
            it = item_from_message(msg)
            if it is None:
                self._finish(mavlink.MAV_MISSION_INVALID, f"{self.label}: item "
                             f"{len(self.items)} has no readable position")  # fmt: skip
                return [self._ack(mavlink.MAV_MISSION_INVALID)]
            self.items.append(it)
            self.done = len(self.items)
            return self._next(now_s)
        if kind == "MISSION_ACK":
            result = int(msg.type)  # type: ignore[attr-defined]
            if result != ACCEPTED:
                at = f" at item {len(self.items)}" if self._counted else ""
                self._finish(result, f"{result_name(result)}: {self.label} refused{at}")
        return []

    def _next(self, now_s: float) -> list[object]:
        if len(self.items) >= self.total:
            self._finish(ACCEPTED, f"{self.label}: {self.total} items")
            return [self._ack(ACCEPTED)]
        ask = mavlink.MAVLink_mission_request_int_message(*self.target, len(self.items),
                                                          self.mission_type)  # fmt: skip
        return self._send(ask, now_s)


@dataclass
class Clear(Transfer):
    """Empty the vehicle's ``mission_type`` list."""

    verb = "clear"

    def start(self, now_s: float) -> list[object]:
        clear = mavlink.MAVLink_mission_clear_all_message(*self.target, self.mission_type)
        return self._send(clear, now_s)

    def _on(self, msg: object, kind: str, now_s: float) -> list[object]:
        if kind == "MISSION_ACK":
            result = int(msg.type)  # type: ignore[attr-defined]
            ok = result == ACCEPTED
            self._finish(result, f"{self.label}: done" if ok
                         else f"{result_name(result)}: {self.label} refused")  # fmt: skip
        return []
