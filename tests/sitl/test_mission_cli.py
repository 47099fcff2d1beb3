"""``quadpilot mission upload|download|clear|fly`` against a real vehicle (one ``quadpilot sitl
--no-gcs --speedup max`` for the module, its scripts port over loopback UDP): the command runs
in this process (``quadpilot.cli.main``) or, for the flights, as a process of its own while the
test records the vehicle's track on the GCS port. The tests share the vehicle, in file order;
the last one kills its autopilot.

Every wait is bounded on the wall clock; what is judged is what the vehicle reports.
"""

from __future__ import annotations

import json
import math
import os
import signal
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from protocol.client import connect
from protocol.link import open_link
from protocol.mission import MissionItem, to_wpl
from protocol.mission_files import read_mission_file
from quadpilot.cli import main
from tests.sitl.conftest import SITL_BASES, free_udp_port

_SIM, GCS_BASE, API_BASE = SITL_BASES
EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
LAT, LON = 473977420, 85455940
WALL_S = 120.0
M_PER_DEG = 6378137.0 * math.pi / 180.0
WPNAV_RADIUS_M = 2.0  # the default: a waypoint with radius 0 is reached within it


@pytest.fixture(scope="module")
def sitl(module_sitl):  # type: ignore[no-untyped-def]
    return module_sitl  # one vehicle for the module (tests/sitl/conftest.py)


@pytest.fixture(scope="module")
def instance(sitl) -> str:
    return str(sitl[1])


def _mission(capsys, *args: str) -> tuple[int, str, str]:
    rc = main(["mission", *args])
    out = capsys.readouterr()
    return rc, out.out, out.err


def _key(it: MissionItem) -> tuple:
    ps = (it.param1, it.param2, it.param3, it.param4, it.z)
    return (it.command, it.x, it.y, tuple("nan" if math.isnan(p) else p for p in ps))


def test_upload_download_and_clear(instance, capsys, tmp_path):
    rc, out, err = _mission(capsys, "upload", str(EXAMPLES / "fence.plan"), "-I", instance)
    assert rc == 0, err
    assert out.splitlines() == ["mission: 8 items uploaded", "fence: 5 items uploaded",
                                "rally: 1 items uploaded"]  # fmt: skip
    plan = read_mission_file(EXAMPLES / "fence.plan")
    rc, out, err = _mission(capsys, "download", str(tmp_path / "got.plan"), "-I", instance)
    assert rc == 0, err
    assert f"wrote {tmp_path / 'got.plan'}" in out
    got = read_mission_file(tmp_path / "got.plan")
    assert [_key(it) for it in got.mission[1:]] == [_key(it) for it in plan.mission[1:]]
    assert got.fence == plan.fence and got.rally == plan.rally
    assert json.loads((tmp_path / "got.plan").read_text())["fileType"] == "Plan"
    # A .waypoints holds one list: the mission by default, another with --type.
    rc, out, err = _mission(capsys, "download", str(tmp_path / "m.waypoints"), "-I", instance)
    assert rc == 0 and out.startswith("mission: 8 items downloaded"), err
    assert len(read_mission_file(tmp_path / "m.waypoints").mission) == 8
    rc, _, err = _mission(capsys, "download", str(tmp_path / "f.txt"), "--type", "fence",
                          "-I", instance)  # fmt: skip
    assert rc == 0, err
    assert read_mission_file(tmp_path / "f.txt").fence == plan.fence
    rc, _, err = _mission(capsys, "download", str(tmp_path / "x.waypoints"), "--type", "all",
                          "-I", instance)  # fmt: skip
    assert rc == 2 and "holds one list" in err and not (tmp_path / "x.waypoints").exists()
    # Clear one list, then all.
    rc, out, _ = _mission(capsys, "clear", "--type", "fence", "-I", instance)
    assert rc == 0 and out.strip() == "cleared fence"
    _mission(capsys, "download", str(tmp_path / "after.plan"), "-I", instance)
    after = read_mission_file(tmp_path / "after.plan")
    assert after.fence == [] and len(after.mission) == 8 and len(after.rally) == 1
    rc, out, _ = _mission(capsys, "clear", "--type", "all", "-I", instance)
    assert rc == 0 and out.strip() == "cleared mission, fence and rally"
    _mission(capsys, "download", str(tmp_path / "empty.plan"), "-I", instance)
    empty = read_mission_file(tmp_path / "empty.plan")
    assert empty.mission == empty.fence == empty.rally == []


def test_an_upload_the_vehicle_refuses_says_why(instance, capsys, tmp_path):
    """701 waypoints: each item is fine (checked before sending), but the vehicle keeps 700 at
    most and refuses the count with MAV_MISSION_NO_SPACE."""
    items = [MissionItem(0, 0, 16, x=LAT, y=LON, z=488.0)] + [
        MissionItem(k, 3, 16, x=LAT + k, y=LON, z=10.0) for k in range(1, 702)
    ]
    path = tmp_path / "big.waypoints"
    path.write_text(to_wpl(items))
    rc, _, err = _mission(capsys, "upload", str(path), "-I", instance)
    assert rc == 1
    assert err.strip() == "quadpilot mission upload: mission upload refused: MAV_MISSION_NO_SPACE"


def test_bad_files_exit_2_naming_file_and_place(capsys, tmp_path):
    doc = json.loads((EXAMPLES / "square.plan").read_text())
    doc["mission"]["items"][2] = {"type": "ComplexItem", "complexItemType": "survey"}
    path = tmp_path / "survey.plan"
    path.write_text(json.dumps(doc))
    rc, _, err = _mission(capsys, "upload", str(path), "--connect", "udpin:127.0.0.1:1")
    assert rc == 2
    assert err.strip() == (f"quadpilot mission upload: {path}: mission.items[2]: ComplexItem "
                           "'survey' is not supported (surveys, corridor and structure scans "
                           "are QGroundControl's own; only SimpleItems)")  # fmt: skip
    rc, _, err = _mission(capsys, "fly", str(tmp_path / "none.plan"))
    assert rc == 2 and "cannot read" in err


def test_no_vehicle_on_the_link_exits_1(capsys):
    url = f"udpin:127.0.0.1:{free_udp_port()}"
    rc, _, err = _mission(capsys, "upload", str(EXAMPLES / "square.plan"), "--connect", url,
                          "--timeout", "0.5")  # fmt: skip
    assert rc == 1
    assert err.strip() == f"quadpilot mission upload: no vehicle heartbeat on {url} within 0.5 s"


# --- fly --------------------------------------------------------------------------------------
def _fly(procs, instance: str, path: Path, *extra: str,
         during: Callable[[list], bool] | None = None) -> tuple[int, str, str, list]:  # fmt: skip
    """``quadpilot mission fly PATH`` as a process; the GLOBAL_POSITION_INT track on the GCS
    port until it exits; ``during(track)`` is called as the track grows until it returns True."""
    gcs = open_link(f"udpin:127.0.0.1:{GCS_BASE + 10 * int(instance)}", 255, 191)
    try:
        p = procs.start([sys.executable, "-m", "quadpilot.cli", "mission", "fly", str(path),
                         "-I", instance, *extra], name="fly")  # fmt: skip
        track: list = []
        deadline = time.monotonic() + 3 * WALL_S
        while p.popen.poll() is None:
            assert time.monotonic() < deadline, f"fly did not end: {p.stdout()[-2000:]}"
            m = gcs.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=0.2)
            if m is not None:
                track.append(m)
                if during is not None and during(track):
                    during = None
        rc = p.popen.wait(timeout=10)
        return rc, p.stdout(), p.stderr(), track
    finally:
        gcs.close()


def _ne_m(lat_e7: float, lon_e7: float, it: MissionItem) -> tuple[float, float]:
    return ((lat_e7 - it.x) * 1e-7 * M_PER_DEG,
            (lon_e7 - it.y) * 1e-7 * M_PER_DEG * math.cos(math.radians(it.lat_deg)))  # fmt: skip


def _flew(track: list, mission: list[MissionItem]) -> None:
    """The track passed each waypoint, in order, at its altitude, and landed on the last."""
    k = 0
    for it in mission[2:-1]:  # the corners and back over home: the first sample near each
        near = [i for i in range(k, len(track))
                if math.hypot(*_ne_m(track[i].lat, track[i].lon, it)) < WPNAV_RADIUS_M + 1.0]
        assert near, f"never within {WPNAV_RADIUS_M + 1.0} m of {it}"
        k = near[0]
        assert abs(track[k].relative_alt * 1e-3 - it.z) < 1.0, (it, track[k].relative_alt)
    assert max(m.relative_alt for m in track) * 1e-3 < mission[1].z + 1.5
    end = track[-1]
    assert math.hypot(*_ne_m(end.lat, end.lon, mission[-1])) < 1.5
    assert abs(end.relative_alt) < 500


@pytest.mark.parametrize("name", ["square.waypoints", "square.plan"])
def test_fly_flies_the_example_square_and_lands(instance, procs, name):
    rc, out, err, track = _fly(procs, instance, EXAMPLES / name)
    assert rc == 0, (out, err)
    assert err == ""
    lines = out.splitlines()
    assert lines[0] == "mission: 8 items uploaded" and "mission started: 7 items" in lines
    assert [ln for ln in lines if ln.startswith("item ")] == [
        "item 1/7: NAV_TAKEOFF", *[f"item {k}/7: NAV_WAYPOINT" for k in range(2, 7)],
        "item 7/7: NAV_LAND",
    ]  # fmt: skip
    assert "vehicle: Mission complete: landed" in lines
    assert lines[-1] == "mission complete: landed and disarmed (7 items)"
    _flew(track, read_mission_file(EXAMPLES / name).mission)


def test_the_example_script_flies_the_square(instance, procs):
    """examples/fly_square.py (README "Missions from a script"), as a user runs it."""
    url = f"udpin:127.0.0.1:{API_BASE + 10 * int(instance)}"
    p = procs.start([sys.executable, str(EXAMPLES / "fly_square.py"), "--connect", url],
                    name="fly_square")  # fmt: skip
    rc = p.wait(timeout=3 * WALL_S)
    assert rc == 0, (p.stdout(), p.stderr())
    lines = p.stdout().splitlines()
    assert lines[-1] == "landed and disarmed"
    assert any(ln.startswith("item 4/7") for ln in lines) and any("item 7/7" in ln for ln in lines)


def test_fly_arming_refused_says_the_vehicles_reason(instance, capsys):
    """A pre-arm check that fails (the battery below BATT_ARM_VOLT) is the vehicle's words on
    one line. (The throttle stick is not checked when a script arms in GUIDED: ArduCopter.)"""
    url = f"udpin:127.0.0.1:{API_BASE + 10 * int(instance)}"
    with connect(url) as v:
        v.param_set("BATT_ARM_VOLT", 30.0)
    try:
        rc, _, err = _mission(capsys, "fly", str(EXAMPLES / "square.plan"), "-I", instance)
    finally:
        with connect(url) as v:
            v.param_set("BATT_ARM_VOLT", 14.0)
    assert rc == 1
    assert err.startswith("quadpilot mission fly: arming refused: PreArm: Battery voltage too "
                          "low ("), err  # fmt: skip
    assert err.strip().endswith("< 30.0 V)") and len(err.strip().splitlines()) == 1, err


def test_fly_mission_start_refused_says_why_and_leaves_it_disarmed(instance, capsys, tmp_path):
    items = [MissionItem(0, 0, 16, x=LAT, y=LON, z=488.0),
             MissionItem(1, 3, 16, x=LAT + 900, y=LON, z=10.0)]  # fmt: skip
    path = tmp_path / "no_takeoff.waypoints"
    path.write_text(to_wpl(items))
    rc, _, err = _mission(capsys, "fly", str(path), "-I", instance)
    assert rc == 1
    assert err.strip() == ("quadpilot mission fly: mission start refused: Mode change to AUTO "
                           "refused: mission does not start with a take-off (on the ground)")
    with connect(f"udpin:127.0.0.1:{API_BASE + 10 * int(instance)}") as v:
        v.wait_until(lambda t: not t.armed and t.on_ground, 30.0, "disarmed on the ground")


def test_fly_timeout_exits_1_and_the_vehicle_flies_on(instance, capsys):
    rc, out, err = _mission(capsys, "fly", str(EXAMPLES / "square.plan"), "-I", instance,
                            "--fly-timeout", "0.5")  # fmt: skip
    assert rc == 1 and "mission started: 7 items" in out
    assert err.startswith("quadpilot mission fly: timed out after 0.5 s at item ")
    assert err.strip().endswith("(mode AUTO; the vehicle flies on)")
    with connect(f"udpin:127.0.0.1:{API_BASE + 10 * int(instance)}") as v:
        t = v.wait_until(lambda t: not t.armed and t.on_ground, 2 * WALL_S, "landed")
    assert t.mode == "AUTO" and t.mission_state == 5  # MISSION_STATE_COMPLETE


def test_fly_when_the_vehicle_stops_answering_exits_1(instance, procs, sitl):
    """Last: the autopilot is killed (by PID) once the vehicle is up; fly says so."""
    kids = sitl[2]
    (ap,) = [k for k in kids if b"autopilot" in Path(f"/proc/{k}/cmdline").read_bytes()]

    def kill_when_up(track: list) -> bool:
        if track[-1].relative_alt < 5000:
            return False
        os.kill(ap, signal.SIGKILL)
        return True

    rc, _, err, track = _fly(procs, instance, EXAMPLES / "square.plan", during=kill_when_up)
    assert rc == 1 and track[-1].relative_alt > 4000
    assert err.strip() == ("quadpilot mission fly: the vehicle stopped answering (no heartbeat "
                           "for 5 s)")
