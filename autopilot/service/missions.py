"""The vehicle's mission, fence and rally lists on disk: ``<state dir>/{mission,fence,rally}-
<sysid>.waypoints`` (QGC WPL 110, what MAVProxy's ``wp load`` reads), loaded at start (stale
temp files of a write interrupted by a crash removed first) and written atomically — temp file,
fsync, rename, fsync of the directory — on every change, before the MISSION_ACK; the mission goes to the vehicle's AUTO mode, the fence
and rally lists to its geofence; and the home item (item 0 of the mission, as ArduPilot
reports it) from the vehicle's home."""

from __future__ import annotations

from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from autopilot.params import write_atomic
from autopilot.service.mission_server import MissionServer
from autopilot.types import SEVERITY_WARNING
from autopilot.vehicle import Vehicle
from protocol import mission as pm


def list_path(state_dir: Path, sysid: int, mission_type: int) -> Path:
    return Path(state_dir) / f"{pm.TYPE_NAMES[mission_type]}-{sysid}.waypoints"


def open_missions(
    state_dir: Path, sysid: int, vehicle: Vehicle, boot_messages: list[tuple[int, str]]
) -> MissionServer:
    """The server with the lists saved last time (problems go to ``boot_messages``)."""
    lists: dict[int, list[pm.MissionItem]] = {}
    for t in pm.TYPES:
        path = list_path(state_dir, sysid, t)
        for tmp in path.parent.glob(path.name + ".*.tmp"):  # write_atomic's, killed mid-write
            try:
                tmp.unlink()
            except OSError as exc:
                boot_messages.append((SEVERITY_WARNING, f"cannot remove {tmp.name}: {exc}"))
        if not path.exists():
            continue
        try:
            items, errors = pm.from_wpl(path.read_text(encoding="utf-8"), t)
        except (OSError, UnicodeDecodeError) as exc:
            items, errors = [], [str(exc)]
        bad = [e for it in items if (e := pm.check_item(it, t)) is not None]
        whole = pm.list_problem(items, t)
        if whole is not None:
            bad.append(whole)
        if errors or bad:
            why = (errors + [b[1] for b in bad])[0]
            boot_messages.append((SEVERITY_WARNING, f"{path.name}: not loaded ({why})"))
            continue  # a damaged file never becomes a mission flown
        lists[t] = items

    def save(mission_type: int, items: list[pm.MissionItem]) -> None:
        write_atomic(list_path(state_dir, sysid, mission_type), pm.to_wpl(items))
        if mission_type != pm.MISSION:  # the server puts ``items`` in force after this
            new = {**server.lists, mission_type: items}
            vehicle.fence.load(new[pm.FENCE], new[pm.RALLY])

    def home() -> pm.MissionItem | None:
        nav, pos = vehicle.nav, vehicle.pos
        if not nav.home_set:
            return None
        lat, lon = pos.global_of(nav.home_n_m, nav.home_e_m)
        return pm.MissionItem(
            0, mavlink.MAV_FRAME_GLOBAL_INT, mavlink.MAV_CMD_NAV_WAYPOINT, 0, 1, 0.0, 0.0, 0.0,
            0.0, round(lat * 1e7), round(lon * 1e7), pos.origin_alt_m + nav.home_alt_m,
        )  # fmt: skip

    def notify(text: str) -> None:
        vehicle.statustext_refusal(text)

    server = MissionServer(lists, save, home, vehicle.auto, notify)
    vehicle.fence.load(server.lists[pm.FENCE], server.lists[pm.RALLY])
    return server
