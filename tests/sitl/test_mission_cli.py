"""``quadpilot mission upload|download|clear`` against a real vehicle (one ``quadpilot sitl
--no-gcs --speedup max`` for the module, its scripts port over loopback UDP): the command runs
in this process (``quadpilot.cli.main``), the vehicle in its own two."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from protocol.mission import MissionItem, to_wpl
from protocol.mission_files import read_mission_file
from quadpilot.cli import main
from tests.sitl.conftest import free_udp_port, launch_sitl

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
LAT, LON = 473977420, 85455940


@pytest.fixture(scope="module")
def instance(tmp_path_factory: pytest.TempPathFactory):
    with launch_sitl(tmp_path_factory.mktemp("state"), "--speedup", "max") as (_p, inst, _k):
        yield str(inst)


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
