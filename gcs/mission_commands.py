"""What the mission, fence and go-to verbs (:mod:`gcs.cmdline_nav`) do: read a file, start a
transfer (:class:`protocol.ground.mission_sync.MissionSync`; its progress and result show on the message
line), show a list, or send the command. Nothing here waits."""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

from gcs import cmdline_nav as n
from gcs.mission_list_screen import MissionListScreen, summary
from protocol.ground.link import mavlink
from protocol.mission import FENCE, MISSION, TYPE_NAMES, MissionItem
from protocol.mission_files import read_mission_file

if TYPE_CHECKING:
    from gcs.app import GcsApp

REPOSITION_CHANGE_MODE = 1  # MAV_DO_REPOSITION_FLAGS_CHANGE_MODE: switch to GUIDED first


def read_lists(path: Path) -> dict[int, list[MissionItem]]:
    """The mission, fence and rally lists of a mission file (QGC WPL ``.waypoints`` or a
    QGroundControl ``.plan``, :mod:`protocol.mission_files`). Raises ValueError
    (:class:`~protocol.mission_files.MissionFileError`) naming the file, where and why, for a
    file that cannot be read; what the items ask is the vehicle's to refuse (a GCS may fly any
    MAVLink vehicle), and its MISSION_ACK says why."""
    return read_mission_file(path, vehicle_checks=False).lists()


class MissionCommands:
    def __init__(self, app: GcsApp) -> None:
        self.app = app

    def run(self, a: n.NavAction) -> None:
        if isinstance(a, n.WpLoad | n.FenceLoad):
            self.load(MISSION if isinstance(a, n.WpLoad) else FENCE, a.path)
        elif isinstance(a, n.WpList | n.FenceList):
            self.show(MISSION if isinstance(a, n.WpList) else FENCE)
        elif isinstance(a, n.WpClear | n.FenceClear):
            self.clear(MISSION if isinstance(a, n.WpClear) else FENCE)
        elif isinstance(a, n.WpSet):
            self.set_current(a.seq)
        elif isinstance(a, n.Guided):
            self.guided(a)

    def _vehicle_or_say(self, sends: bool = True) -> bool:
        """A vehicle to talk to (or, ``sends`` False, to read from); else say why not."""
        link = self.app.link
        with link.lock:
            v = link.state.vehicle
        if v is None:
            self.app.say("no vehicle", ok=False)
        elif sends and link.read_only:
            self.app.say("a replay is read-only: nothing is sent", ok=False)
            return False
        return v is not None

    def load(self, mission_type: int, path_text: str) -> None:
        name = TYPE_NAMES[mission_type]
        try:
            lists = read_lists(Path(path_text).expanduser())
        except ValueError as exc:
            self.app.say(str(exc), ok=False)
            return
        items = lists[mission_type]
        others = [f"{TYPE_NAMES[t]} ({len(v)})" for t, v in lists.items() if v and t != mission_type]
        if not items:
            held = f": it holds a {', '.join(others)}" if others else ""
            self.app.say(f"{path_text}: no {name} items in it{held}", ok=False)
            return
        if not self._vehicle_or_say():
            return
        busy = self.app.missions.busy
        self.app.missions.upload(mission_type, items)
        also = f" (it also holds a {', '.join(others)})" if others else ""
        self.app.say(f"upload {name}: {len(items)} items from {path_text}{also}"
                     + (" after the transfer running" if busy else "") + "…")  # fmt: skip

    def show(self, mission_type: int) -> None:
        name = TYPE_NAMES[mission_type]
        if not self._vehicle_or_say(sends=False):
            return
        with self.app.link.lock:
            v = self.app.link.state.vehicle
            assert v is not None
            nav = v.nav
            known = mission_type in nav.lists_s
            items = list(nav.lists[mission_type])
            seq = nav.mission_seq if mission_type == MISSION else -1
        if not known:
            if self.app.link.read_only:
                self.app.say(f"no {name} in this replay", ok=False)
                return
            self.app.missions.download(mission_type)
            self.app.say(f"the {name} is not downloaded yet: fetching it (then :{_verb(name)} "
                         "list again)")  # fmt: skip
            return
        self.app.say(summary(name, items, seq))
        if items:
            self.app.push_screen(MissionListScreen(name, items, seq))

    def clear(self, mission_type: int) -> None:
        if self._vehicle_or_say():
            self.app.missions.clear(mission_type)
            self.app.say(f"clearing the {TYPE_NAMES[mission_type]}…")

    def set_current(self, seq: int) -> None:
        if not self._vehicle_or_say():
            return
        with self.app.link.lock:
            v = self.app.link.state.vehicle
            assert v is not None
            downloaded = MISSION in v.nav.lists_s
            count = len(v.nav.lists[MISSION])
        if downloaded and seq >= count:
            last = f"0 (home) … {count - 1}" if count else "none: the mission is empty"
            self.app.say(f"wp set {seq}: no such item (items {last})", ok=False)
            return
        self.app.missions.set_current(seq)
        self.app.say(f"wp set {seq}…")

    def guided(self, a: n.Guided) -> None:
        if not self._vehicle_or_say():
            return
        link = self.app.link
        with link.lock:
            v = link.state.vehicle
            if v is not None:
                v.nav.guided_target = (a.lat_deg, a.lon_deg)  # the map marks it (X)
        link.command_int(
            mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink.MAV_CMD_DO_REPOSITION, -1.0,
            REPOSITION_CHANGE_MODE, 0.0, math.nan, round(a.lat_deg * 1e7), round(a.lon_deg * 1e7),
            a.alt_m, label=f"guided {a.lat_deg:.6f} {a.lon_deg:.6f} {a.alt_m:g} m",
        )  # fmt: skip
        self.app.say("guided: going there…")


def _verb(name: str) -> str:
    return "wp" if name == "mission" else name
