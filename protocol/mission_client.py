"""The mission protocol, client side, over a pymavlink link: what a script, the bench and (to
come) ``quadpilot mission`` and the GCS use. Synchronous, every wait bounded."""

from __future__ import annotations

import time
from typing import Any

from protocol.mission import MISSION, MissionItem, item_from_message, item_int_message


class MissionError(RuntimeError):
    """The vehicle refused (``result`` is its MAV_MISSION_RESULT) or stopped answering."""

    def __init__(self, text: str, result: int = -1) -> None:
        super().__init__(text)
        self.result = result


def _recv(link: Any, types: list[str], deadline: float) -> Any:
    while time.monotonic() < deadline:
        m = link.recv_match(type=types, blocking=True, timeout=0.2)
        if m is not None:
            return m
    raise MissionError(f"no {'/'.join(types)} from the vehicle")


def upload(
    link: Any, target: tuple[int, int], items: list[MissionItem], mission_type: int = MISSION,
    timeout_s: float = 10.0,
) -> int:  # fmt: skip
    """Send ``items`` (renumbered in order); the vehicle's MAV_MISSION_RESULT (0 = accepted)."""
    deadline = time.monotonic() + timeout_s
    link.mav.mission_count_send(target[0], target[1], len(items), mission_type)
    while True:
        m = _recv(link, ["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], deadline)
        if m.mission_type != mission_type:
            continue
        if m.get_type() == "MISSION_ACK":
            return int(m.type)
        if 0 <= m.seq < len(items):
            it = items[m.seq]
            msg = item_int_message(
                MissionItem(m.seq, it.frame, it.command, it.current, it.autocontinue, it.param1,
                            it.param2, it.param3, it.param4, it.x, it.y, it.z, mission_type),
                target,
            )  # fmt: skip
            link.mav.send(msg)


def download(
    link: Any, target: tuple[int, int], mission_type: int = MISSION, timeout_s: float = 10.0
) -> list[MissionItem]:
    """The vehicle's list (item 0 of a mission is its home)."""
    deadline = time.monotonic() + timeout_s
    link.mav.mission_request_list_send(target[0], target[1], mission_type)
    count = _recv(link, ["MISSION_COUNT"], deadline)
    items: list[MissionItem] = []
    for seq in range(int(count.count)):
        link.mav.mission_request_int_send(target[0], target[1], seq, mission_type)
        while True:
            m = _recv(link, ["MISSION_ITEM_INT", "MISSION_ACK"], deadline)
            if m.get_type() == "MISSION_ACK":
                raise MissionError(f"download refused at item {seq}", int(m.type))
            if m.seq == seq:
                break
        it = item_from_message(m)
        if it is None:
            raise MissionError(f"item {seq} unreadable")
        items.append(it)
    link.mav.mission_ack_send(target[0], target[1], 0, mission_type)
    return items
