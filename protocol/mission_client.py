"""The mission protocol, client side: upload, download and clear a mission, fence or rally list.
Synchronous, every wait bounded, what is resent is resent on a timer (the vehicle's side:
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

from protocol.mission import MISSION, TYPE_NAMES, MissionItem, item_from_message, item_int_message
from protocol.names import result_name

__all__ = ["MissionError", "MissionTimeout", "result_name"]  # and the functions below

RETRY_S = 1.0  # resend what the vehicle did not answer (it retries its requests every 1.5 s)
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


def _recv(port: MissionPort, types: Sequence[str], deadline: float, mission_type: int,
          until: float) -> Any | None:  # fmt: skip
    """The next message of ``types`` for ``mission_type`` before ``min(until, deadline)``."""
    end = min(until, deadline)
    while (left := end - time.monotonic()) > 0:
        m = port.recv(types, min(left, 0.2))
        if m is not None and int(getattr(m, "mission_type", MISSION)) == mission_type:
            return m
    return None


def _expired(deadline: float, what: str) -> None:
    if time.monotonic() >= deadline:
        raise MissionTimeout(f"no {what} from the vehicle")


def upload_items(
    port: MissionPort, target: tuple[int, int], items: list[MissionItem],
    mission_type: int = MISSION, timeout_s: float = 10.0, progress: Progress | None = None,
) -> int:  # fmt: skip
    """Send ``items`` (renumbered in order) as the ``mission_type`` list; the vehicle's
    MAV_MISSION_RESULT (0 = accepted). Raises :class:`MissionTimeout` after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    types = ["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"]
    asked = False
    last: object | None = None
    port.send(mavlink.MAVLink_mission_count_message(*target, len(items), mission_type))
    while True:
        m = _recv(port, types, deadline, mission_type, time.monotonic() + RETRY_S)
        if m is None:
            _expired(deadline, f"MISSION_REQUEST/ACK for the {TYPE_NAMES.get(mission_type)} upload")
            if not asked:  # the count was lost: start again
                port.send(mavlink.MAVLink_mission_count_message(*target, len(items), mission_type))
            elif last is not None:  # our item was lost: the vehicle asks again for a repeat
                port.send(last)
            continue
        if m.get_type() == "MISSION_ACK":
            if progress is not None and int(m.type) == ACCEPTED:
                progress(len(items), len(items))
            return int(m.type)
        asked = True
        if 0 <= m.seq < len(items):
            it = items[m.seq]
            last = item_int_message(
                MissionItem(m.seq, it.frame, it.command, it.current, it.autocontinue, it.param1,
                            it.param2, it.param3, it.param4, it.x, it.y, it.z, mission_type),
                target,
            )  # fmt: skip
            port.send(last)
            if progress is not None:
                progress(m.seq, len(items))


def download_items(
    port: MissionPort, target: tuple[int, int], mission_type: int = MISSION,
    timeout_s: float = 10.0, progress: Progress | None = None,
) -> list[MissionItem]:  # fmt: skip
    """The vehicle's ``mission_type`` list (item 0 of a mission is its home). Raises
    :class:`MissionError` when it refuses, :class:`MissionTimeout` after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    name = TYPE_NAMES.get(mission_type, str(mission_type))
    count = None
    while count is None:
        port.send(mavlink.MAVLink_mission_request_list_message(*target, mission_type))
        m = _recv(port, ["MISSION_COUNT", "MISSION_ACK"], deadline, mission_type,
                  time.monotonic() + RETRY_S)  # fmt: skip
        if m is not None and m.get_type() == "MISSION_ACK":
            raise MissionError(f"{name} download refused: {result_name(m.type)}", int(m.type))
        count = None if m is None else int(m.count)
        if count is None:
            _expired(deadline, f"MISSION_COUNT for the {name} download")
    items: list[MissionItem] = []
    for seq in range(count):
        m = None
        while m is None:
            port.send(mavlink.MAVLink_mission_request_int_message(*target, seq, mission_type))
            until = time.monotonic() + RETRY_S
            while (m := _recv(port, ["MISSION_ITEM_INT", "MISSION_ACK"], deadline,
                              mission_type, until)) is not None:  # fmt: skip
                if m.get_type() == "MISSION_ACK":
                    raise MissionError(f"{name} download refused at item {seq}: "
                                       f"{result_name(m.type)}", int(m.type))  # fmt: skip
                if m.seq == seq:
                    break
            if m is None:
                _expired(deadline, f"{name} item {seq} of {count}")
        it = item_from_message(m)
        if it is None:
            raise MissionError(f"{name} item {seq} unreadable")
        items.append(it)
        if progress is not None:
            progress(seq + 1, count)
    port.send(mavlink.MAVLink_mission_ack_message(*target, ACCEPTED, mission_type))
    return items


def clear_items(
    port: MissionPort, target: tuple[int, int], mission_type: int = MISSION,
    timeout_s: float = 5.0,
) -> int:  # fmt: skip
    """MISSION_CLEAR_ALL for one list (or MAV_MISSION_TYPE_ALL); the vehicle's result."""
    deadline = time.monotonic() + timeout_s
    while True:
        port.send(mavlink.MAVLink_mission_clear_all_message(*target, mission_type))
        m = _recv(port, ["MISSION_ACK"], deadline, mission_type, time.monotonic() + RETRY_S)
        if m is not None:
            return int(m.type)
        _expired(deadline, f"MISSION_ACK for clearing the {TYPE_NAMES.get(mission_type, 'all')}")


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
