"""The mission protocol, client side: upload, download and clear a mission, fence or rally list.
Synchronous, every wait bounded: the blocking form of the state machines in
:mod:`protocol.mission_transfer` (what is resent is resent on their timer; the vehicle's side:
docs/architecture.md §3 "Missions").

The transfers run over a :class:`MissionPort` — something that sends a message and receives
the next one of some types within a timeout — so they work both on a bare pymavlink link read
here (:class:`LinkPort`; :func:`upload` / :func:`download` take the link itself, as the tests
and ``sim/bench_sitl.py`` call them) and behind a reader thread that owns the link and feeds a
queue (``protocol.client``).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any, Protocol

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from protocol import mission_transfer as mt
from protocol.mission import MISSION, TYPE_NAMES, MissionItem
from protocol.names import result_name

__all__ = ["MissionError", "MissionTimeout", "result_name"]  # and the functions below

RETRY_S = 1.0  # resend what the vehicle did not answer (it retries its requests every 1.5 s)
NO_GIVING_UP = 1_000_000  # re-sends: the caller's timeout_s ends a blocking transfer
TYPES = ("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK", "MISSION_COUNT",
         "MISSION_ITEM_INT", "MISSION_ITEM")  # fmt: skip
ACCEPTED = mavlink.MAV_MISSION_ACCEPTED
Progress = Callable[[int, int], None]  # (items done, items in all)


class MissionError(RuntimeError):
    """The vehicle refused (``result`` is its MAV_MISSION_RESULT) or stopped answering
    (``result`` −1, and the error is a :class:`MissionTimeout`)."""

    def __init__(self, text: str, result: int = -1) -> None:
        super().__init__(text)
        self.result = result


class MissionTimeout(MissionError, TimeoutError):
    """No answer within the transfer's timeout; the text says what was waited for."""


class MissionPort(Protocol):
    def send(self, msg: Any) -> None: ...

    def recv(self, types: Sequence[str], timeout_s: float) -> Any | None:
        """The next message of one of ``types`` within ``timeout_s``, or None."""
        ...


class LinkPort:
    """A pymavlink link read directly (nothing else may read it meanwhile)."""

    def __init__(self, link: Any) -> None:
        self.link = link

    def send(self, msg: Any) -> None:
        self.link.mav.send(msg)

    def recv(self, types: Sequence[str], timeout_s: float) -> Any | None:
        return self.link.recv_match(type=list(types), blocking=True, timeout=max(timeout_s, 0.0))


def _own(port: MissionPort) -> tuple[int, int]:
    """Who we are on the link (replies addressed to others are not ours)."""
    mav = getattr(getattr(port, "link", None), "mav", None)
    if mav is None:
        sub = getattr(port, "sub", None)  # protocol.client's QueuePort: its reader's link
        mav = getattr(getattr(getattr(sub, "reader", None), "link", None), "mav", None)
    return (int(mav.srcSystem), int(mav.srcComponent)) if mav is not None else mt.OWN_IDS


def _run(port: MissionPort, t: mt.Transfer, timeout_s: float, what: str,
         progress: Progress | None = None) -> mt.TransferResult:  # fmt: skip
    """Drive one :mod:`protocol.mission_transfer` state machine over ``port`` until it ends;
    raises :class:`MissionTimeout` naming ``what`` after ``timeout_s`` of silence in all."""
    deadline = time.monotonic() + timeout_s
    for m in t.start(time.monotonic()):
        port.send(m)
    done = -1
    while t.result is None:
        left = deadline - time.monotonic()
        if left <= 0:
            raise MissionTimeout(f"no {what} from the vehicle")
        m = port.recv(TYPES, min(left, 0.2))
        now = time.monotonic()
        for r in (t.on_message(m, now) if m is not None else []) + t.tick(now):
            port.send(r)
        if progress is not None and t.done != done and t.total > 0 and t.result is None:
            done = t.done
            progress(done, t.total)
    return t.result


def upload_items(
    port: MissionPort, target: tuple[int, int], items: list[MissionItem],
    mission_type: int = MISSION, timeout_s: float = 10.0, progress: Progress | None = None,
) -> int:  # fmt: skip
    """Send ``items`` (renumbered in order) as the ``mission_type`` list; the vehicle's
    MAV_MISSION_RESULT (0 = accepted). Raises :class:`MissionTimeout` after ``timeout_s``."""
    t = mt.Upload(target, mission_type, _own(port), RETRY_S, NO_GIVING_UP, items=items)
    name = TYPE_NAMES.get(mission_type)
    res = _run(port, t, timeout_s, f"MISSION_REQUEST/ACK for the {name} upload", progress)
    if progress is not None and res.ok:
        progress(len(items), len(items))
    return res.result


def download_items(
    port: MissionPort, target: tuple[int, int], mission_type: int = MISSION,
    timeout_s: float = 10.0, progress: Progress | None = None,
) -> list[MissionItem]:  # fmt: skip
    """The vehicle's ``mission_type`` list (item 0 of a mission is its home). Raises
    :class:`MissionError` when it refuses, :class:`MissionTimeout` after ``timeout_s``."""
    t = mt.Download(target, mission_type, _own(port), RETRY_S, NO_GIVING_UP)
    name = TYPE_NAMES.get(mission_type, str(mission_type))
    res = _run(port, t, timeout_s, f"MISSION_COUNT or items for the {name} download", progress)
    if not res.ok:
        raise MissionError(res.text, res.result)
    if progress is not None:
        progress(len(t.items), t.total)
    return t.items


def clear_items(
    port: MissionPort, target: tuple[int, int], mission_type: int = MISSION,
    timeout_s: float = 5.0,
) -> int:  # fmt: skip
    """MISSION_CLEAR_ALL for one list (or MAV_MISSION_TYPE_ALL); the vehicle's result."""
    t = mt.Clear(target, mission_type, _own(port), RETRY_S, NO_GIVING_UP)
    what = f"MISSION_ACK for clearing the {TYPE_NAMES.get(mission_type, 'all')}"
    return _run(port, t, timeout_s, what).result


# --- on a bare pymavlink link (the tests, the bench) -----------------------------------------
def upload(
    link: Any, target: tuple[int, int], items: list[MissionItem], mission_type: int = MISSION,
    timeout_s: float = 10.0,
) -> int:  # fmt: skip
    """:func:`upload_items` reading ``link`` here; the vehicle's MAV_MISSION_RESULT."""
    return upload_items(LinkPort(link), target, items, mission_type, timeout_s)


def download(
    link: Any, target: tuple[int, int], mission_type: int = MISSION, timeout_s: float = 10.0
) -> list[MissionItem]:
    """:func:`download_items` reading ``link`` here: the vehicle's list."""
    return download_items(LinkPort(link), target, mission_type, timeout_s)
