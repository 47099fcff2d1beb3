"""Mission, fence and rally lists through the client's reader: the transfers of
``protocol/mission_client.py`` run over a queue the reader feeds (:class:`QueuePort`), one at a
time. A refusal raises :class:`MissionError` with the vehicle's MAV_MISSION_RESULT."""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from protocol import mission_client as mc
from protocol.client.core import VehicleCore
from protocol.client.errors import CommandError, MissionError
from protocol.client.reader import QueuePort
from protocol.mission import FENCE, MISSION, RALLY, TYPE_NAMES, MissionItem

MISSION_MESSAGES = frozenset(
    {"MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK", "MISSION_COUNT", "MISSION_ITEM_INT"}
)
ALL_TYPES = mavlink.MAV_MISSION_TYPE_ALL


class MissionsMixin(VehicleCore):
    @contextmanager
    def _mission_port(self) -> Iterator[QueuePort]:
        with self._mission_lock, self._reader.subscribe(
            lambda m: m.get_type() in MISSION_MESSAGES
        ) as sub:  # fmt: skip
            yield QueuePort(sub)

    def upload_items(
        self, items: list[MissionItem], mission_type: int = MISSION, *, timeout_s: float = 30.0,
        progress: mc.Progress | None = None,
    ) -> None:  # fmt: skip
        """Replace the vehicle's ``mission_type`` list with ``items`` (renumbered in order;
        item 0 of a mission is home, whatever it holds). ``progress(done, total)`` is called as
        items go out. Raises :class:`MissionError` (``.result``: the MAV_MISSION_RESULT) when
        refused — the vehicle keeps its old list then — or :class:`MissionTimeout`."""
        with self._mission_port() as port:
            result = mc.upload_items(port, self.target, items, mission_type, timeout_s, progress)
        if result != mc.ACCEPTED:
            name = TYPE_NAMES.get(mission_type, str(mission_type))
            raise MissionError(f"{name} upload refused: {mc.result_name(result)}", result)

    def download_items(
        self, mission_type: int = MISSION, *, timeout_s: float = 30.0,
        progress: mc.Progress | None = None,
    ) -> list[MissionItem]:  # fmt: skip
        """The vehicle's ``mission_type`` list (a mission's item 0 is its home)."""
        with self._mission_port() as port:
            return mc.download_items(port, self.target, mission_type, timeout_s, progress)

    def clear_items(self, mission_type: int = MISSION, *, timeout_s: float = 5.0) -> None:
        """Clear one list, or all three with ``MAV_MISSION_TYPE_ALL`` (255)."""
        with self._mission_port() as port:
            result = mc.clear_items(port, self.target, mission_type, timeout_s)
        if result != mc.ACCEPTED:
            raise MissionError(f"clear refused: {mc.result_name(result)}", result)

    # ---- by name -------------------------------------------------------------------------
    def upload_mission(self, items: list[MissionItem], **kw: Any) -> None:
        """:meth:`upload_items` for the mission (item 0 = home)."""
        self.upload_items(items, MISSION, **kw)

    def download_mission(self, **kw: Any) -> list[MissionItem]:
        return self.download_items(MISSION, **kw)

    def clear_mission(self, **kw: Any) -> None:
        self.clear_items(MISSION, **kw)

    def upload_fence(self, items: list[MissionItem], **kw: Any) -> None:
        self.upload_items(items, FENCE, **kw)

    def download_fence(self, **kw: Any) -> list[MissionItem]:
        return self.download_items(FENCE, **kw)

    def clear_fence(self, **kw: Any) -> None:
        self.clear_items(FENCE, **kw)

    def upload_rally(self, items: list[MissionItem], **kw: Any) -> None:
        self.upload_items(items, RALLY, **kw)

    def download_rally(self, **kw: Any) -> list[MissionItem]:
        return self.download_items(RALLY, **kw)

    def clear_rally(self, **kw: Any) -> None:
        self.clear_items(RALLY, **kw)

    # ---- flying it -----------------------------------------------------------------------
    def start_mission(self, first_seq: int = 0, last_seq: int = 0, *, timeout_s: float = 5.0
                      ) -> None:  # fmt: skip
        """MAV_CMD_MISSION_START (p1 first item, p2 last; 0 = the whole mission). Raises
        :class:`CommandError` with the vehicle's reason when refused."""
        self.command(mavlink.MAV_CMD_MISSION_START, (first_seq, last_seq), timeout_s=timeout_s)

    def set_current(self, seq: int, *, timeout_s: float = 5.0) -> None:
        """Make mission item ``seq`` the current one: MAV_CMD_DO_SET_MISSION_CURRENT, or the
        MISSION_SET_CURRENT message where the vehicle does not take the command; returns once
        MISSION_CURRENT reports ``seq``. Raises :class:`MissionError` when the vehicle refuses
        or reports another."""
        deadline = time.monotonic() + timeout_s
        with self._reader.subscribe(lambda m: m.get_type() == "MISSION_CURRENT") as sub:
            try:
                self.command(mavlink.MAV_CMD_DO_SET_MISSION_CURRENT, (seq,), timeout_s=timeout_s)
            except CommandError as exc:
                if exc.result != mavlink.MAV_RESULT_UNSUPPORTED:
                    raise MissionError(f"set_current({seq}) not taken: {exc}") from None
                self.send(mavlink.MAVLink_mission_set_current_message(*self.target, seq))
            last = None
            while (m := sub.get(deadline - time.monotonic())) is not None:
                if m.seq == seq:
                    return
                if last is None:  # answered with another: give a periodic one time to differ
                    deadline = min(deadline, time.monotonic() + 1.5)
                last = m
        now = "no MISSION_CURRENT" if last is None else f"current is {last.seq}"
        total = f" of {last.total}" if last is not None and hasattr(last, "total") else ""
        raise MissionError(f"set_current({seq}) not taken: {now}{total}")
