"""The MAVLink parameter protocol, ground side, as a pure state machine.

No sockets and no clocks: every method takes ``now_s`` (any monotonic seconds) and returns the
messages to send as small request dataclasses (:class:`RequestList`, :class:`RequestRead`,
:class:`SetParam`) that the link layer turns into pymavlink calls. Received ``PARAM_VALUE``
messages go to :meth:`ParamClient.on_param_value`; :meth:`ParamClient.tick` drives the retries.

* Download: ``PARAM_REQUEST_LIST``, then every ``PARAM_VALUE`` is stored by name and index.
  When the stream stalls for :data:`STALL_S` before every index arrived, the missing indices
  are re-requested by index, :data:`READ_BATCH` at a time, for at most :data:`MAX_ROUNDS`
  rounds; then the client gives up (``stalled``, ``failed_indices``) rather than flood a link.
* Sets: refused locally when the name is unknown, the value NaN/infinite or (for our own
  vehicle, whose declarations are known) out of range. A sent set is a :class:`PendingChange`
  confirmed only by the vehicle's ``PARAM_VALUE`` echo: the same float32 → CONFIRMED, another
  value (the vehicle kept its old one) → REFUSED, no echo after :data:`MAX_SET_ATTEMPTS` sends
  → TIMED_OUT. The value shown is always the vehicle's last report, never the requested one.

Works with any vehicle: ours (pass ``known=`` our declarations for defaults, ranges, units and
descriptions), ArduPilot or PX4 (``known=None``: the vehicle's answer is the only check).
"""

from __future__ import annotations

import math
import os
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass
from enum import StrEnum

from protocol.params import ParamDecl, f32, from_wire, param_name, read_parm, write_parm

REAL32 = 9  # MAV_PARAM_TYPE_REAL32
NO_INDEX = 65535  # param_index of a value sent outside the list (e.g. a set's echo)
STALL_S = 1.0  # list stream silent this long before complete → re-request the missing
READ_BATCH = 10  # at most this many RequestRead per tick
MAX_ROUNDS = 3  # passes over the missing indices before giving up
SET_RETRY_S = 1.0  # resend a set whose echo has not come after this long
MAX_SET_ATTEMPTS = 3  # sends of one set before it is TIMED_OUT
MAX_CHANGES = 50  # recent changes kept


@dataclass(frozen=True, slots=True)
class RequestList:
    """Send PARAM_REQUEST_LIST."""


@dataclass(frozen=True, slots=True)
class RequestRead:
    """Send PARAM_REQUEST_READ; ``index`` −1 means by ``name``."""

    name: str | None
    index: int


@dataclass(frozen=True, slots=True)
class SetParam:
    """Send PARAM_SET of ``name`` to ``value`` with MAV_PARAM_TYPE ``type``."""

    name: str
    value: float
    type: int


Request = RequestList | RequestRead | SetParam


@dataclass(slots=True)
class ParamInfo:
    """One parameter as the vehicle last reported it, plus what our declarations say of it."""

    name: str
    value: float
    index: int
    type: int
    default: float | None = None
    min: float | None = None
    max: float | None = None
    unit: str = ""
    description: str = ""

    @property
    def is_default(self) -> bool | None:
        """Whether the value equals the default (float32), None when the default is unknown."""
        return None if self.default is None else f32(self.value) == f32(self.default)


class ChangeState(StrEnum):
    PENDING = "PENDING"
    CONFIRMED = "CONFIRMED"
    REFUSED = "REFUSED"
    TIMED_OUT = "TIMED_OUT"
    SUPERSEDED = "SUPERSEDED"  # a newer set of the same name replaced it before its echo


PENDING = ChangeState.PENDING
CONFIRMED = ChangeState.CONFIRMED
REFUSED = ChangeState.REFUSED
TIMED_OUT = ChangeState.TIMED_OUT
SUPERSEDED = ChangeState.SUPERSEDED


@dataclass(slots=True)
class PendingChange:
    """A set sent to the vehicle: ``old`` value, ``requested`` one, and how it went.

    ``reported`` is the value the vehicle's echo carried (the kept value when REFUSED)."""

    name: str
    old: float
    requested: float
    sent_at: float
    attempts: int
    state: ChangeState = PENDING
    type: int = REAL32
    reported: float | None = None
    undo_of: PendingChange | None = None
    undone: bool = False


def matches(p: ParamInfo, text: str) -> bool:
    """``text`` (case-insensitive, surrounding blanks ignored) is in the name or description."""
    t = text.strip().lower()
    return t in p.name.lower() or t in p.description.lower()


def same_f32(a: float, b: float) -> bool:
    """Equal once both are rounded to float32 (how every value travels)."""
    return f32(a) == f32(b)


class ParamClient:
    """The parameter protocol, client side, for one vehicle (see the module text)."""

    def __init__(self, known: Mapping[str, ParamDecl] | None = None) -> None:
        self.known: dict[str, ParamDecl] | None = dict(known) if known is not None else None
        self._params: dict[str, ParamInfo] = {}
        self._name_at: dict[int, str] = {}
        self.count: int | None = None
        self.received: set[int] = set()
        self.downloading = False
        self.stalled = False
        self.failed_indices: list[int] = []
        self.rounds = 0
        self._activity_s = 0.0  # last new index received or last (re-)request sent
        self._retry_queue: list[int] = []
        self._batch: set[int] = set()
        self._changes: deque[PendingChange] = deque(maxlen=MAX_CHANGES)
        self._pending: dict[str, PendingChange] = {}

    # ---- download -----------------------------------------------------------------------
    def start_download(self, now_s: float) -> list[Request]:
        """Begin (or restart) a full download; known values are kept until replaced."""
        self.count = None
        self.received = set()
        self.downloading = True
        self.stalled = False
        self.failed_indices = []
        self.rounds = 0
        self._retry_queue = []
        self._batch = set()
        self._activity_s = now_s
        return [RequestList()]

    @property
    def complete(self) -> bool:
        return self.count is not None and len(self.received) >= self.count  # only < count kept

    @property
    def progress(self) -> float:
        """Fraction of the list received, 0..1 (0 until the count is known)."""
        if not self.count:
            return 1.0 if self.count == 0 else 0.0
        return min(1.0, len(self.received) / self.count)

    @property
    def missing(self) -> list[int]:
        """Indices not received yet (empty while the count is unknown)."""
        if self.count is None:
            return []
        return [i for i in range(self.count) if i not in self.received]

    def on_param_value(
        self, name: object, value: float, type: int, count: int, index: int, now_s: float
    ) -> list[Request]:
        """Handle any PARAM_VALUE (part of a download, a read's answer or a set's echo)."""
        pname = param_name(name)
        if not pname:
            return []
        shown = from_wire(float(value))
        ptype = int(type) or REAL32
        listed = 0 <= index < NO_INDEX
        if listed and self.count is None and 0 < count < NO_INDEX:
            self.count = int(count)
        info = self._params.get(pname)
        if listed:
            old_name = self._name_at.get(index)
            if old_name is not None and old_name != pname and old_name in self._params:
                self._params[old_name].index = -1  # the vehicle renumbered its list
            self._name_at[index] = pname
            idx = index
        else:
            idx = info.index if info is not None else -1
        if info is None:
            self._params[pname] = self._make_info(pname, shown, idx, ptype)
        else:
            info.value, info.index, info.type = shown, idx, ptype
        if listed and self.count is not None and index < self.count:
            if index not in self.received:
                self.received.add(index)
                self._activity_s = now_s
            self._batch.discard(index)
            if self.downloading and self.complete:
                self.downloading = False
                self._retry_queue = []
        self._on_echo(pname, shown)
        return []

    def _make_info(self, name: str, value: float, index: int, ptype: int) -> ParamInfo:
        d = self.known.get(name) if self.known is not None else None
        if d is None:
            return ParamInfo(name, value, index, ptype)
        return ParamInfo(name, value, index, ptype, d.default, d.min, d.max, d.unit, d.description)

    def _on_echo(self, name: str, value: float) -> None:
        ch = self._pending.pop(name, None)
        if ch is None:
            return
        ch.reported = value
        if same_f32(value, ch.requested):
            ch.state = CONFIRMED
            if ch.undo_of is not None:
                ch.undo_of.undone = True
        else:
            ch.state = REFUSED

    def _download_tick(self, now_s: float) -> list[Request]:
        if not self.downloading:
            return []
        if self.complete:
            self.downloading = False
            return []
        silent = now_s - self._activity_s >= STALL_S
        batch_done = not self._batch and bool(self._retry_queue)
        if not (silent or batch_done):
            return []
        if self.count is None:  # not one value yet: ask for the list again, a few times
            if self.rounds >= MAX_ROUNDS:
                return self._give_up()
            self.rounds += 1
            self._activity_s = now_s
            return [RequestList()]
        self._retry_queue = [i for i in self._retry_queue if i not in self.received]
        if not self._retry_queue:
            if not silent:
                return []
            if self.rounds >= MAX_ROUNDS:
                return self._give_up()
            self.rounds += 1
            self._retry_queue = self.missing
        batch, self._retry_queue = self._retry_queue[:READ_BATCH], self._retry_queue[READ_BATCH:]
        self._batch = set(batch)
        self._activity_s = now_s
        return [RequestRead(None, i) for i in batch]

    def _give_up(self) -> list[Request]:
        self.downloading = False
        self.stalled = True
        self.failed_indices = self.missing
        self._retry_queue = []
        self._batch = set()
        return []

    # ---- sets ---------------------------------------------------------------------------
    def tick(self, now_s: float) -> list[Request]:
        """Retries due at ``now_s``: missing indices of a stalled download, unechoed sets."""
        out = self._download_tick(now_s)
        for name, ch in list(self._pending.items()):
            if now_s - ch.sent_at < SET_RETRY_S:
                continue
            if ch.attempts >= MAX_SET_ATTEMPTS:
                ch.state = TIMED_OUT
                del self._pending[name]
                continue
            ch.attempts += 1
            ch.sent_at = now_s
            out.append(SetParam(name, ch.requested, ch.type))
        return out

    def check(self, name: str, value: float) -> str | None:
        """Why setting ``name`` to ``value`` is refused locally, or None."""
        if name not in self._params:
            return f"unknown parameter {name!r}: the vehicle has not reported it"
        if isinstance(value, bool) or not isinstance(value, int | float):
            return f"{name}: value must be a number"
        if math.isnan(value):
            return f"{name}: NaN refused"
        if math.isinf(value):
            return f"{name}: infinite value refused"
        d = self.known.get(name) if self.known is not None else None
        if d is not None:
            v = float(value)
            low_ok = v >= d.min or same_f32(v, d.min)
            high_ok = v <= d.max or same_f32(v, d.max)
            if not (low_ok and high_ok):
                return f"{name}: {v!r} out of range {d.min:g}..{d.max:g}"
            if d.integer and v != int(v):
                return f"{name}: {v!r} must be a whole number"
        return None

    def set(self, name: str, value: float, now_s: float) -> tuple[list[Request], str | None]:
        """Ask the vehicle to set ``name``; ([], reason) when refused locally."""
        return self._set(name, value, now_s, None)

    def _set(
        self, name: str, value: float, now_s: float, undo_of: PendingChange | None
    ) -> tuple[list[Request], str | None]:
        reason = self.check(name, value)
        if reason is not None:
            return [], reason
        info = self._params[name]
        prev = self._pending.pop(name, None)
        if prev is not None:
            prev.state = SUPERSEDED
        ptype = info.type or REAL32
        ch = PendingChange(name, info.value, float(value), now_s, 1, PENDING, ptype)
        ch.undo_of = undo_of
        self._pending[name] = ch
        self._changes.append(ch)
        return [SetParam(name, float(value), ptype)], None

    @property
    def changes(self) -> list[PendingChange]:
        """Recent changes, most recent last."""
        return list(self._changes)

    def last_change(self) -> PendingChange | None:
        return self._changes[-1] if self._changes else None

    def undo(self, now_s: float) -> tuple[list[Request], str | None]:
        """Set the last confirmed (not yet undone) change back to its old value."""
        for ch in reversed(self._changes):
            if ch.state is CONFIRMED and ch.undo_of is None and not ch.undone:
                return self._set(ch.name, ch.old, now_s, ch)
        return [], "nothing to undo"

    # ---- queries ------------------------------------------------------------------------
    def values(self) -> dict[str, float]:
        return {n: p.value for n, p in self._params.items()}

    def get(self, name: str) -> ParamInfo | None:
        return self._params.get(name)

    def names(self) -> set[str]:
        """Every parameter name (unsorted: cheaper than :meth:`all` for membership)."""
        return set(self._params)

    def __len__(self) -> int:
        return len(self._params)

    def all(self) -> list[ParamInfo]:
        """Every parameter, sorted by name."""
        return [self._params[n] for n in sorted(self._params)]

    def search(self, text: str) -> list[ParamInfo]:
        """Case-insensitive substring match over name and description, sorted by name."""
        return [p for p in self.all() if matches(p, text)]

    def changed_from_default(self) -> list[ParamInfo]:
        """Parameters whose default is known and whose value differs (float32)."""
        return [p for p in self.all() if p.is_default is False]

    # ---- files --------------------------------------------------------------------------
    def save_parm(self, path: str | os.PathLike[str]) -> str | None:
        """Write every current value to a ``.parm`` file; the error text, or None."""
        try:
            write_parm(path, self.values())
        except OSError as exc:
            return f"cannot write {os.fspath(path)}: {exc.strerror or exc}"
        return None

    def load_parm(
        self, path: str | os.PathLike[str], now_s: float
    ) -> tuple[list[Request], list[str]]:
        """Set every value of a ``.parm`` file that differs from the vehicle's.

        Returns the requests and the problems (bad lines, unknown names, local refusals)."""
        try:
            values, errors = read_parm(path)
        except FileNotFoundError:
            return [], [f"parameter file not found: {os.fspath(path)}"]
        except OSError as exc:
            return [], [f"cannot read {os.fspath(path)}: {exc.strerror or exc}"]
        out: list[Request] = []
        for name, value in values.items():
            info = self._params.get(name)
            if info is None:
                errors.append(f"{name}: unknown parameter (not on the vehicle)")
                continue
            if same_f32(info.value, value):
                continue
            reqs, reason = self.set(name, value, now_s)
            if reason is not None:
                errors.append(reason)
            out += reqs
        return out, errors
