"""The mission, fence and go-to verbs against our real vehicle (the ``sitl`` fixture: autopilot
and sim processes on loopback), typed on the GCS command line with Textual's Pilot as an
operator would: the lists downloaded on connect, ``:wp load`` of a ``.waypoints`` file and of a
``.plan`` and the list the vehicle then holds, ``:wp list``, ``:wp set``, an upload the vehicle
refuses with its reason (and the old list kept) — too many items, an item it cannot fly —
``:fence load``, ``:wp clear``; and
a GUIDED flight to a ``:guided`` target, watched on the map. Every wait is a bounded
condition."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from textual import events
from textual.widgets import DataTable, Input

from gcs.app import GcsApp, build_app
from gcs.map_screen import MapScreen
from gcs.mission_list_screen import MissionListScreen
from gcs.widgets.map import MissionMap
from gcs.widgets.map_geometry import M_PER_DEG
from protocol.mission import FENCE, MAX_ITEMS, MISSION, RALLY, from_wpl
from tests.gcs.pilot_helpers import run, wait_for

HOME = (47.397742, 8.545594)  # the sim's default home (sim/gps.py)
EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
SIZE = (80, 24)


def at(north_m: float, east_m: float) -> tuple[float, float]:
    return (HOME[0] + north_m / M_PER_DEG,
            HOME[1] + east_m / (M_PER_DEG * math.cos(math.radians(HOME[0]))))  # fmt: skip


def wpl_line(seq: int, cmd: int, p: tuple[float, float] | None, alt_m: float, frame: int = 3,
             param1: float = 0.0) -> str:  # fmt: skip
    lat, lon = p if p is not None else (0.0, 0.0)
    return "\t".join(str(v) for v in (seq, 0, frame, cmd, param1, 0, 0, 0, f"{lat:.7f}",
                                         f"{lon:.7f}", alt_m, 1))  # fmt: skip


def write_mission(path: Path, bad_item_3: bool = False) -> Path:
    """home, take-off 10 m, four waypoints of a box, RTL (item 3 a DO_SET_SERVO if asked)."""
    box = [at(60, 0), at(60, 80), at(-30, 80), at(-30, -40)]
    lines = ["QGC WPL 110", wpl_line(0, 16, HOME, 488.0, frame=0), wpl_line(1, 22, None, 10.0)]
    lines += [wpl_line(k, 16, p, 15.0) for k, p in enumerate(box, 2)]
    lines.append(wpl_line(6, 20, None, 0.0))
    if bad_item_3:
        lines[4] = wpl_line(3, 183, None, 0.0, frame=2, param1=9)  # MAV_CMD_DO_SET_SERVO
    path.write_text("\n".join(lines) + "\n")
    return path


def write_too_long(path: Path, n: int = MAX_ITEMS + 1) -> Path:
    """``n`` waypoints: more than the vehicle keeps (protocol.mission.MAX_ITEMS)."""
    lines = ["QGC WPL 110", wpl_line(0, 16, HOME, 488.0, frame=0)]
    lines += [wpl_line(k, 16, at(k % 50, k // 50), 15.0) for k in range(1, n)]
    path.write_text("\n".join(lines) + "\n")
    return path


def write_fence(path: Path) -> Path:
    corners = [at(100, -70), at(100, 130), at(-70, 130), at(-70, -70)]
    lines = ["QGC WPL 110"] + [wpl_line(k, 5001, p, 0.0, param1=4) for k, p in enumerate(corners)]
    lines.append(wpl_line(4, 5004, at(20, 40), 0.0, param1=12))
    path.write_text("\n".join(lines) + "\n")
    return path


def vehicle(app: GcsApp) -> Any:
    with app.link.lock:
        return app.link.state.vehicle


def message(app: GcsApp) -> str:
    return str(app._message)


async def command(pilot: Any, line: str, path: Path | str | None = None) -> None:
    """``line`` typed key by key on the ':' line, then ``path`` pasted (a key costs the Pilot
    ~0.1 s: a long temporary path would cost seconds), then enter."""
    app = pilot.app
    await pilot.press("colon")
    box = app.screen.query_one("#cmdline", Input)
    await wait_for(pilot, lambda: box.has_focus and box.has_class("open"), 5.0, ": line open")
    await pilot.press(*line)
    if path is not None:
        text = line + " " + str(path)
        box.post_message(events.Paste(" " + str(path)))
        await wait_for(pilot, lambda: box.value == text, 5.0, "the path pasted")
    await pilot.press("enter")
    await wait_for(pilot, lambda: not box.has_class("open"), 5.0, ": line closed")


def same_items(a: list, b: list) -> bool:
    key = [(it.seq, it.command, it.x, it.y, it.z) for it in a]
    return key == [(it.seq, it.command, it.x, it.y, it.z) for it in b]


def test_wp_load_list_set_refuse_fence_clear(sitl: int, tmp_path: Path) -> None:
    app = build_app(f"udpin:127.0.0.1:{sitl}", tmp_path / "gcs")
    mission_file = write_mission(tmp_path / "box.waypoints")
    bad_file = write_mission(tmp_path / "bad.waypoints", bad_item_3=True)
    too_long = write_too_long(tmp_path / "long.waypoints")
    fence_file = write_fence(tmp_path / "fence.waypoints")
    sent, _ = from_wpl(mission_file.read_text())

    async def body() -> None:
        async with app.run_test(size=SIZE) as pilot:
            await wait_for(pilot, lambda: vehicle(app) is not None, 20.0, "a heartbeat")
            v = vehicle(app)
            await wait_for(pilot, lambda: {MISSION, FENCE, RALLY} <= set(v.nav.lists_s), 30.0,
                           "the three lists downloaded on connect")  # fmt: skip
            assert v.nav.lists[MISSION] == [] and v.nav.lists[FENCE] == []

            # upload: the result, then the list the vehicle holds is downloaded again
            t0 = v.nav.lists_s[MISSION]
            await command(pilot, "wp load", mission_file)
            await wait_for(pilot, lambda: "upload mission: 7 items accepted" in message(app),
                           30.0, "the upload accepted")  # fmt: skip
            await wait_for(pilot, lambda: v.nav.lists_s[MISSION] > t0, 30.0, "the re-download")
            held = v.nav.lists[MISSION]
            assert same_items(held[1:], sent[1:]), held  # item 0 is the vehicle's home
            assert (tmp_path / "mission-1.waypoints").exists()  # the vehicle keeps it
            assert "upload mission: 7 items accepted" in message(app)  # not overwritten

            # list: one line an item, in a table over the screen
            await command(pilot, "wp list")
            await wait_for(pilot, lambda: isinstance(app.screen, MissionListScreen), 10.0,
                           "the list")  # fmt: skip
            table = app.screen.query_one(DataTable)
            assert table.row_count == 7
            assert [table.get_row_at(k)[2] for k in (1, 2, 6)] == [
                "NAV_TAKEOFF", "NAV_WAYPOINT", "NAV_RETURN_TO_LAUNCH"]  # fmt: skip
            await pilot.press("escape")
            await wait_for(pilot, lambda: not isinstance(app.screen, MissionListScreen), 10.0,
                           "the list closed")  # fmt: skip

            # set current: confirmed by MISSION_CURRENT
            await command(pilot, "wp set 3")
            await wait_for(pilot, lambda: "current mission item: 3" in message(app), 20.0,
                           "wp set 3 confirmed")  # fmt: skip
            assert v.nav.mission_seq == 3
            await command(pilot, "wp set 9")
            await wait_for(pilot, lambda: "wp set 9: no such item" in message(app), 5.0,
                           "wp set 9 refused here")  # fmt: skip

            # the map shows what the vehicle holds, the current item highlighted
            await pilot.press("g")
            await wait_for(pilot, lambda: isinstance(app.screen, MapScreen), 10.0, "the map")
            await wait_for(pilot, lambda: all(c in app.screen.query_one(MissionMap).render().plain
                                              for c in "H2345"), 10.0, "the mission drawn")  # fmt: skip

            # a list longer than the vehicle keeps: refused by the vehicle, its result shown
            await command(pilot, "wp load", too_long)
            await wait_for(pilot, lambda: "MAV_MISSION_NO_SPACE" in message(app), 30.0,
                           "the vehicle's refusal")  # fmt: skip
            assert f"the vehicle refused the {MAX_ITEMS + 1}-item mission" in message(app)
            # an item this vehicle cannot fly: sent (the vehicle answers for itself), refused
            await command(pilot, "wp load", bad_file)
            await wait_for(pilot, lambda: "MAV_MISSION_UNSUPPORTED" in message(app), 30.0,
                           "the vehicle's refusal of item 3")  # fmt: skip
            assert "item 3" in message(app) and not app.missions.busy, message(app)
            t1 = v.nav.lists_s[MISSION]
            with app.link.lock:
                app.missions.download(MISSION)
            await wait_for(pilot, lambda: v.nav.lists_s[MISSION] > t1, 30.0, "a download")
            assert same_items(v.nav.lists[MISSION][1:], sent[1:])  # the old list, whole

            # a QGroundControl .plan: its mission (it holds a fence and a rally point too)
            plan = EXAMPLES / "fence.plan"
            await command(pilot, "wp load", plan)
            await wait_for(pilot, lambda: "upload mission: 8 items accepted" in message(app),
                           30.0, "the .plan's mission accepted")  # fmt: skip
            await wait_for(pilot, lambda: len(v.nav.lists[MISSION]) == 8, 30.0, "8 items held")
            await command(pilot, "fence load", plan)
            await wait_for(pilot, lambda: "upload fence: 5 items accepted" in message(app),
                           30.0, "the .plan's fence accepted")  # fmt: skip
            await wait_for(pilot, lambda: len(v.nav.lists[FENCE]) == 5, 30.0, "its fence held")
            await command(pilot, "fence clear")
            await wait_for(pilot, lambda: v.nav.lists[FENCE] == [], 30.0, "the fence cleared")

            # the fence
            await command(pilot, "fence load", fence_file)
            await wait_for(pilot, lambda: "upload fence: 5 items accepted" in message(app),
                           30.0, "the fence upload")  # fmt: skip
            await wait_for(pilot, lambda: len(v.nav.lists[FENCE]) == 5, 30.0, "the fence held")

            # clear: the mission empty on the vehicle and here
            await command(pilot, "wp clear")
            await wait_for(pilot, lambda: "clear mission: done" in message(app), 30.0, "clear")
            await wait_for(pilot, lambda: v.nav.lists[MISSION] == [], 30.0, "the list empty")
            assert len(v.nav.lists[FENCE]) == 5  # the fence is its own list
            await command(pilot, "wp load", "/no/such/file.waypoints")
            await wait_for(pilot, lambda: "cannot read" in message(app), 5.0, "no file")

    run(body)


def test_a_guided_go_to_watched_on_the_map(sitl: int, tmp_path: Path) -> None:
    """GUIDED on its key, arm, ``:takeoff 10``, ``:guided`` 40 m north: the vehicle goes there;
    the map marks the target (X) and follows the vehicle (its arrow in the middle)."""
    app = build_app(f"udpin:127.0.0.1:{sitl}", tmp_path / "gcs")
    target = at(40, 0)

    async def body() -> None:
        async with app.run_test(size=SIZE) as pilot:
            await wait_for(pilot, lambda: vehicle(app) is not None, 20.0, "a heartbeat")
            v = vehicle(app)
            await wait_for(pilot, lambda: v.nav.position is not None and v.nav.home is not None,
                           40.0, "a position and home")  # fmt: skip
            await command(pilot, "mode GUIDED")
            await wait_for(pilot, lambda: v.mode_name == "GUIDED", 20.0, "GUIDED")
            await wait_for(pilot, lambda: v.prearm_ok is True, 30.0, "ready to arm")
            await pilot.press("A")
            await wait_for(pilot, lambda: v.armed, 20.0, "armed")
            await command(pilot, "takeoff 10")
            await wait_for(pilot, lambda: v.alt_m > 8.0, 60.0, "up at 10 m")
            await pilot.press("g")
            await wait_for(pilot, lambda: isinstance(app.screen, MapScreen), 10.0, "the map")
            await command(pilot, f"guided {target[0]:.7f} {target[1]:.7f} 12")
            await wait_for(pilot, lambda: message(app).startswith("guided ")
                           and message(app).endswith(": ACCEPTED"), 20.0, "the go-to taken")  # fmt: skip
            m = app.screen.query_one(MissionMap)
            await wait_for(pilot, lambda: "X" in m.render().plain, 10.0, "the target marked")

            def off_m() -> float:
                p = v.nav.position
                if p is None:
                    return math.inf
                north = (p[0] - target[0]) * M_PER_DEG
                east = (p[1] - target[1]) * M_PER_DEG * math.cos(math.radians(p[0]))
                return math.hypot(north, east)

            await wait_for(pilot, lambda: off_m() < 3.0, 90.0, "at the target")
            rows = m.render().plain.split("\n")
            centre = rows[m.size.height // 2][m.size.width // 2]
            assert centre in "↑↗→↘↓↙←↖", rows  # followed: the vehicle in the middle
            assert len(v.nav.track) > 20  # its track, a metre a point at least
            await command(pilot, "land")
            await wait_for(pilot, lambda: "land: ACCEPTED" in message(app), 20.0, "landing")

    run(body)
