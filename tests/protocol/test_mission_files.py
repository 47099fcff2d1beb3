"""Mission files (protocol/mission_files.py): QGC WPL 110 and QGroundControl .plan read and
written by one API; the shipped examples; every error names the file, where and why."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as C

from protocol.mission import FENCE, MISSION, RALLY, MissionItem, check_item
from protocol.mission_files import (
    MissionFile,
    MissionFileError,
    read_mission_file,
    write_mission_file,
)
from sim.gps import DEFAULT_HOME

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
M_PER_DEG = 6378137.0 * math.pi / 180.0
LAT, LON = 473977420, 85455940


def _ne_m(it: MissionItem) -> tuple[float, float]:
    """North/east metres of an item from the sim's default home."""
    lat0, lon0, _ = DEFAULT_HOME
    return ((it.lat_deg - lat0) * M_PER_DEG,
            (it.lon_deg - lon0) * M_PER_DEG * math.cos(math.radians(lat0)))  # fmt: skip


def _same(a: MissionItem, b: MissionItem) -> bool:
    """Equal items, NaN equal to NaN and GLOBAL_RELATIVE_ALT equal to its _INT twin."""
    rel = {C.MAV_FRAME_GLOBAL_RELATIVE_ALT, C.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}

    def key(it: MissionItem) -> tuple:
        frame = -1 if it.frame in rel else it.frame
        ps = tuple("nan" if math.isnan(p) else p for p in (it.param1, it.param2, it.param3,
                                                            it.param4, it.z))  # fmt: skip
        return (it.seq, frame, it.command, it.autocontinue, it.x, it.y, it.mission_type, ps)

    return key(a) == key(b)


def _all_same(xs: list[MissionItem], ys: list[MissionItem]) -> bool:
    return len(xs) == len(ys) and all(_same(a, b) for a, b in zip(xs, ys, strict=True))


# --- the examples ---------------------------------------------------------------------------
def test_square_examples_are_one_mission_a_20_m_square_at_10_m():
    wpl = read_mission_file(EXAMPLES / "square.waypoints")
    plan = read_mission_file(EXAMPLES / "square.plan")
    assert wpl.fence == wpl.rally == plan.fence == plan.rally == []
    assert all(it.frame == C.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT for it in wpl.mission[1:])
    assert all(it.frame == C.MAV_FRAME_GLOBAL_RELATIVE_ALT for it in plan.mission[1:])
    assert _all_same([replace(it, current=0) for it in wpl.mission], plan.mission)
    m = plan.mission
    assert [it.command for it in m] == [C.MAV_CMD_NAV_WAYPOINT, C.MAV_CMD_NAV_TAKEOFF,
                                        *[C.MAV_CMD_NAV_WAYPOINT] * 5, C.MAV_CMD_NAV_LAND]  # fmt: skip
    home = m[0]
    assert (home.lat_deg, home.lon_deg, home.z) == pytest.approx(DEFAULT_HOME, abs=1e-7)
    assert m[1].z == 10.0
    corners = [_ne_m(it) for it in m[2:6]]
    assert corners == [pytest.approx(c, abs=0.02) for c in [(10, 10), (10, -10), (-10, -10),
                                                            (-10, 10)]]  # fmt: skip
    assert all(it.z == 10.0 and it.param1 == 0 and it.param2 == 0 for it in m[2:7])
    assert all(math.isnan(it.param4) for it in m[1:])  # yaw: the vehicle's own heading mode
    assert _ne_m(m[6]) == pytest.approx((0, 0), abs=0.02) and _ne_m(m[7]) == _ne_m(m[6])


def test_fence_example_has_the_square_an_inclusion_polygon_an_exclusion_circle_and_rally():
    f = read_mission_file(EXAMPLES / "fence.plan")
    assert _all_same(f.mission, read_mission_file(EXAMPLES / "square.plan").mission)
    poly = [it for it in f.fence if it.command == C.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION]
    assert len(poly) == 4 and all(it.param1 == 4 for it in poly)
    assert sorted(_ne_m(it) for it in poly) == [
        pytest.approx(c, abs=0.02) for c in [(-30, -30), (-30, 30), (30, -30), (30, 30)]
    ]
    (circle,) = [it for it in f.fence if it.command == C.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION]
    assert circle.param1 == 5.0 and math.hypot(*_ne_m(circle)) > 14 + 5  # off the square's path
    assert [it.command for it in f.rally] == [C.MAV_CMD_NAV_RALLY_POINT]
    for t, items in f.lists().items():
        assert all(check_item(it, t) is None for it in items)


# --- round trips ----------------------------------------------------------------------------
def _mission() -> list[MissionItem]:
    nan = math.nan
    rel = C.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    return [
        MissionItem(0, C.MAV_FRAME_GLOBAL, C.MAV_CMD_NAV_WAYPOINT, x=LAT, y=LON, z=488.0),
        MissionItem(1, rel, C.MAV_CMD_NAV_TAKEOFF, 0, 1, 0, 0, 0, nan, LAT, LON, 12.5),
        MissionItem(2, rel, C.MAV_CMD_NAV_WAYPOINT, 0, 1, 2.0, 1.5, 0, nan, LAT + 900, LON, 12.5),
        MissionItem(3, C.MAV_FRAME_MISSION, C.MAV_CMD_DO_CHANGE_SPEED, 0, 1, 1, 3.0, -1, 0),
        MissionItem(4, C.MAV_FRAME_MISSION, C.MAV_CMD_CONDITION_DELAY, 0, 0, 4.0),
        MissionItem(5, C.MAV_FRAME_MISSION, C.MAV_CMD_DO_JUMP, 0, 1, 2.0, 3.0),
        MissionItem(6, C.MAV_FRAME_GLOBAL, C.MAV_CMD_NAV_LOITER_TIME, 0, 1, 5, 0, 0, nan,
                    LAT - 900, LON + 1300, 500.25),
        MissionItem(7, rel, C.MAV_CMD_NAV_RETURN_TO_LAUNCH),
    ]  # fmt: skip


def _fence() -> list[MissionItem]:
    incl, excl = (C.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                  C.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION)  # fmt: skip
    sq = [(LAT + 2700, LON - 4000), (LAT + 2700, LON + 4000), (LAT - 2700, LON + 4000),
          (LAT - 2700, LON - 4000)]  # fmt: skip
    tri = [(LAT + 1000, LON), (LAT + 1500, LON + 500), (LAT + 1000, LON + 1000)]
    items = [MissionItem(0, 0, incl, 0, 1, 4.0, x=x, y=y, mission_type=FENCE) for x, y in sq]
    items += [MissionItem(0, 0, excl, 0, 1, 3.0, x=x, y=y, mission_type=FENCE) for x, y in tri]
    items += [
        MissionItem(0, 0, C.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, 0, 1, 80.0, x=LAT, y=LON,
                    mission_type=FENCE),
        MissionItem(0, 0, C.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, 0, 1, 4.5, x=LAT - 900, y=LON,
                    mission_type=FENCE),
        MissionItem(0, C.MAV_FRAME_GLOBAL_RELATIVE_ALT, C.MAV_CMD_NAV_FENCE_RETURN_POINT, x=LAT,
                    y=LON + 10, z=20.0, mission_type=FENCE),
    ]  # fmt: skip
    return [replace(it, seq=k) for k, it in enumerate(items)]


def _rally(frame: int = C.MAV_FRAME_GLOBAL_RELATIVE_ALT) -> list[MissionItem]:
    return [MissionItem(k, frame, C.MAV_CMD_NAV_RALLY_POINT, x=LAT + 100 * k, y=LON, z=15.0 + k,
                        mission_type=RALLY) for k in range(3)]  # fmt: skip


def test_plan_round_trip_keeps_all_three_lists(tmp_path):
    f = MissionFile(_mission(), _fence(), _rally())
    path = tmp_path / "all.plan"
    write_mission_file(path, f)
    doc = json.loads(path.read_text())  # strict JSON: NaN written as null
    assert doc["fileType"] == "Plan" and doc["version"] == 1
    assert doc["mission"]["items"][0]["params"][3] is None
    assert doc["rallyPoints"]["version"] == 2
    back = read_mission_file(path)
    assert _all_same(back.mission, _mission())  # the _INT frames written as QGC's float ones
    assert [it.frame for it in back.mission[1:3]] == [C.MAV_FRAME_GLOBAL_RELATIVE_ALT] * 2
    assert back.fence == _fence() and back.rally == _rally()
    write_mission_file(tmp_path / "again.plan", back)
    assert (tmp_path / "again.plan").read_text() == path.read_text()


def test_plan_rally_with_an_amsl_frame_is_written_as_version_3(tmp_path):
    rally = _rally(C.MAV_FRAME_GLOBAL)
    write_mission_file(tmp_path / "r.plan", MissionFile(rally=rally))
    doc = json.loads((tmp_path / "r.plan").read_text())
    assert doc["rallyPoints"]["version"] == 3
    assert doc["rallyPoints"]["points"][0]["frame"] == C.MAV_FRAME_GLOBAL
    back = read_mission_file(tmp_path / "r.plan")
    assert back.rally == rally and back.mission == [] and back.fence == []


@pytest.mark.parametrize("suffix", [".waypoints", ".txt"])
def test_wpl_round_trip(tmp_path, suffix):
    path = tmp_path / f"m{suffix}"
    write_mission_file(path, MissionFile(_mission()))
    assert path.read_text().startswith("QGC WPL 110\n")
    assert _all_same(read_mission_file(path).mission, _mission())


@pytest.mark.parametrize(("kind", "items"), [("fence", _fence()), ("rally", _rally())])
def test_wpl_of_fence_or_rally_items_reads_back_as_that_list(tmp_path, kind, items):
    path = tmp_path / f"{kind}.waypoints"
    write_mission_file(path, MissionFile(**{kind: items}))
    back = read_mission_file(path)
    assert getattr(back, kind) == items and back.mission == []


def test_plan_do_jump_names_a_doJumpId_and_becomes_a_sequence_number(tmp_path):
    def item(cmd: int, jid: int, p1: float = 0, frame: int = 3) -> dict:
        return {"autoContinue": True, "command": cmd, "doJumpId": jid, "frame": frame,
                "params": [p1, 2, None, None, 47.3978, 8.5456, 10], "type": "SimpleItem"}

    doc = _plan_doc([item(16, 10), item(16, 20), item(16, 30),
                     {**item(177, 40, 20, 2), "params": [20, 5, 0, 0, 0, 0, 0]}])  # fmt: skip
    path = tmp_path / "jump.plan"
    path.write_text(json.dumps(doc))
    m = read_mission_file(path).mission
    assert m[4].command == C.MAV_CMD_DO_JUMP and m[4].param1 == 2.0 and m[4].param2 == 5.0
    assert math.isnan(m[1].param3) and math.isnan(m[1].param4)  # null → NaN


def _plan_doc(items: list, **extra: object) -> dict:
    doc = {"fileType": "Plan", "version": 1, "groundStation": "test",
           "mission": {"items": items, "plannedHomePosition": [47.397742, 8.545594, 488],
                       "version": 2},
           "geoFence": {"circles": [], "polygons": [], "version": 2},
           "rallyPoints": {"points": [], "version": 2}}  # fmt: skip
    doc.update(extra)
    return doc


# --- errors ---------------------------------------------------------------------------------
SIMPLE = {"autoContinue": True, "command": 16, "doJumpId": 1, "frame": 3,
          "params": [0, 0, 0, None, 47.3978, 8.5456, 10], "type": "SimpleItem"}  # fmt: skip


def _bad(tmp_path: Path, doc: object, *expected: str) -> None:
    path = tmp_path / "bad.plan"
    path.write_text(doc if isinstance(doc, str) else json.dumps(doc))
    with pytest.raises(MissionFileError) as e:
        read_mission_file(path)
    msg = str(e.value)
    assert msg.startswith(f"{path}: "), msg
    for part in expected:
        assert part in msg, msg


def _with(**fields: object) -> dict:
    return {**SIMPLE, **fields}


@pytest.mark.parametrize(
    ("items", "expected"),
    [
        ([{"type": "ComplexItem", "complexItemType": "survey"}],
         ("mission.items[0]", "ComplexItem 'survey' is not supported")),
        ([SIMPLE, {"type": "ComplexItem", "complexItemType": "CorridorScan"}],
         ("mission.items[1]", "CorridorScan")),
        ([_with(command=183)], ("mission.items[0]", "command 183 not supported",
                                "MAV_MISSION_UNSUPPORTED")),
        ([_with(params=[0, 0, 0, 0, 95.0, 8.5, 10])], ("mission.items[0].params[4]", "latitude")),
        ([_with(params=[0, 0, 0, 0, 47.3, 181.0, 10])], ("params[5]", "longitude")),
        ([_with(params=[0, 0, 0, 0, 47.3, 8.5])], ("mission.items[0].params", "expected 7")),
        ([_with(params=[0, "x", 0, 0, 47.3, 8.5, 1])], ("params[1]", "expected a number")),
        ([SIMPLE, _with(frame=1, doJumpId=2)], ("mission.items[1]", "frame 1 not supported",
                                    "MAV_MISSION_UNSUPPORTED_FRAME")),
        ([_with(params=[0, 0, 0, 0, 47.3, 8.5, None])], ("mission.items[0]", "altitude nan")),
        ([SIMPLE, _with(command=177, frame=2, doJumpId=2, params=[7, 1, 0, 0, 0, 0, 0])],
         ("mission.items[1].params[0]", "DO_JUMP to doJumpId 7")),
        ([SIMPLE, SIMPLE], ("mission.items[1].doJumpId", "1 is also item 0's")),
        ([_with(type="Thing")], ("mission.items[0].type", "SimpleItem")),
        ([_with(autoContinue=1)], ("autoContinue", "true or false")),
        ([_with(command=22.5)], ("mission.items[0].command", "integer")),
    ],
)  # fmt: skip
def test_plan_item_errors_name_the_item_and_field(tmp_path, items, expected):
    _bad(tmp_path, _plan_doc(items), *expected)


def test_plan_infinite_param_is_refused_with_its_result(tmp_path):
    text = json.dumps(_plan_doc([SIMPLE])).replace('"params": [0,', '"params": [Infinity,')
    _bad(tmp_path, text, "mission.items[0]", "param1 inf", "MAV_MISSION_INVALID_PARAM1")


@pytest.mark.parametrize(
    ("change", "expected"),
    [
        ({"fileType": "Mission"}, ("fileType", "expected \"Plan\"")),
        ({"version": 2}, ("version", "not supported")),
        ({"mission": []}, ("mission", "expected an object, got array")),
        ({"geoFence": {"polygons": [{"inclusion": True, "polygon": [[47, 8], [47.1, 8]]}]}},
         ("geoFence.polygons[0].polygon", "3 vertices")),
        ({"geoFence": {"polygons": [{"inclusion": True,
                                     "polygon": [[47, 8], [47.1, 8], [47, 200]]}]}},
         ("geoFence.polygons[0].polygon[2][1]", "longitude")),
        ({"geoFence": {"circles": [{"circle": {"center": [47, 8], "radius": 0}}]}},
         ("geoFence.circles[0].circle.radius", "must be > 0")),
        ({"geoFence": {"circles": [{"circle": {"center": [47, 8], "radius": 9},
                                    "homeCentered": True, "version": 2}]}},
         ("geoFence.circles[0].homeCentered", "not supported")),
        ({"rallyPoints": {"points": [[47, 8]]}}, ("rallyPoints.points[0]", "expected 3")),
        ({"rallyPoints": {"points": [{"coordinate": [47, 8, 5], "frame": 1}]}},
         ("rallyPoints.points[0].coordinate", "frame 1 not supported")),
    ],
)  # fmt: skip
def test_plan_document_errors_name_the_json_path(tmp_path, change, expected):
    _bad(tmp_path, _plan_doc([SIMPLE], **change), *expected)


def test_plan_without_home_and_bad_json(tmp_path):
    doc = _plan_doc([SIMPLE])
    del doc["mission"]["plannedHomePosition"]
    _bad(tmp_path, doc, "mission.plannedHomePosition", "expected an array, got null")
    _bad(tmp_path, '{"fileType": "Plan",\n "version": 1,,}', "line 2 column", "not valid JSON")


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47.39\t8.54\t488\t1\n1\t0\t3\t16\t0\t0\n",
         ("line 3", "expected 12 fields, got 6")),
        ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47.39\t8.54\t488\t1\n\n"
         "1\t0\t1\t16\t0\t0\t0\t0\t47.39\t8.54\t10\t1\n",
         ("line 4", "frame 1 not supported", "MAV_MISSION_UNSUPPORTED_FRAME")),
        ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47.39\t8.54\t488\t1\n"
         "1\t0\t3\t16\tinf\t0\t0\t0\t47.39\t8.54\t10\t1\n", ("line 3", "param1 inf")),
        ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47.39\t8.54\t488\t1\n"
         "1\t0\t3\t16\t0\t0\t0\t0\t47.39\tabc\t10\t1\n", ("line 3", "abc")),
        ("QGC WPL 120\n", ("line 1", "only QGC WPL 110")),
        ("hello\n", ("line 1", "neither a QGC WPL file")),
    ],
)  # fmt: skip
def test_wpl_errors_name_the_line(tmp_path, text, expected):
    path = tmp_path / "bad.waypoints"
    path.write_text(text)
    with pytest.raises(MissionFileError) as e:
        read_mission_file(path)
    assert str(e.value).startswith(f"{path}: ")
    for part in expected:
        assert part in str(e.value)


def test_unreadable_file(tmp_path):
    with pytest.raises(MissionFileError, match="cannot read"):
        read_mission_file(tmp_path / "missing.plan")


def test_write_errors(tmp_path):
    with pytest.raises(MissionFileError, match=r"unknown suffix '\.json'"):
        write_mission_file(tmp_path / "m.json", MissionFile(_mission()))
    with pytest.raises(MissionFileError, match="holds one list, not mission and fence"):
        write_mission_file(tmp_path / "m.waypoints", MissionFile(_mission(), _fence()))
    short = _fence()[:2]  # a polygon of 4 vertices with only 2 of them
    with pytest.raises(MissionFileError, match="fence item 0: polygon of 4 vertices"):
        write_mission_file(tmp_path / "m.plan", MissionFile(fence=short))
    assert not list(tmp_path.iterdir())  # nothing half-written


def test_empty_mission_round_trips_as_empty(tmp_path):
    write_mission_file(tmp_path / "e.plan", MissionFile(fence=_fence()))
    back = read_mission_file(tmp_path / "e.plan")
    assert back.mission == [] and back.fence == _fence()
    write_mission_file(tmp_path / "e.waypoints", MissionFile())
    assert read_mission_file(tmp_path / "e.waypoints") == MissionFile()
    assert MissionFile().lists() == {MISSION: [], FENCE: [], RALLY: []}


def test_without_vehicle_checks_an_item_this_vehicle_cannot_fly_is_read(tmp_path) -> None:
    from protocol.mission_files import MissionFileError, read_mission_file

    f = tmp_path / "servo.waypoints"
    f.write_text("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47.39774\t8.54559\t488\t1\n"
                 "1\t0\t2\t183\t9\t1500\t0\t0\t0\t0\t0\t1\n")  # fmt: skip
    with pytest.raises(MissionFileError, match="line 3: item 1: command 183 not supported"):
        read_mission_file(f)
    items = read_mission_file(f, vehicle_checks=False).mission
    assert [it.command for it in items] == [16, 183]
