"""The mission protocol's vehicle side as a pure state machine: uploads (INT and legacy float
items), downloads, clear, set-current, every refusal with its MAV_MISSION_RESULT, timeouts and
retries — and the list in force untouched by any upload that does not complete."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from autopilot.service.mission_server import RETRIES, RETRY_S, MissionServer
from protocol import mission as pm

GCS = (255, 190)
OTHER = (250, 1)
LAT, LON = 473977420, 85455940


def _wp(seq: int, north_m: float = 0.0, alt_m: float = 10.0, cmd: int = mav.MAV_CMD_NAV_WAYPOINT,
        frame: int = mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mtype: int = pm.MISSION,
        p1: float = 0.0, east_m: float = 0.0) -> object:  # fmt: skip
    return mav.MAVLink_mission_item_int_message(
        1, 1, seq, frame, cmd, 0, 1, p1, 2.0, 0, 0.0, LAT + round(north_m * 90),
        LON + round(east_m * 133), alt_m, mtype,
    )  # fmt: skip


def _square() -> list[object]:
    return [_wp(0)] + [_wp(k, 20.0 * k) for k in range(1, 5)]


def _upload(srv: MissionServer, items: list[object], sender=GCS, mtype: int = pm.MISSION) -> list:
    out = srv.handle(mav.MAVLink_mission_count_message(1, 1, len(items), mtype), sender, "to", 0.0)
    for it in items:
        assert out and out[-1].get_type() == "MISSION_REQUEST_INT", out
        out = srv.handle(it, sender, "to", 0.0)
    return out


def _ack(out: list) -> int:
    assert len(out) == 1 and out[0].get_type() == "MISSION_ACK", out
    return out[0].type


def test_upload_and_download_and_persist() -> None:
    saved: dict[int, list] = {}
    srv = MissionServer(save=lambda t, items: saved.__setitem__(t, items))
    assert _ack(_upload(srv, _square())) == mav.MAV_MISSION_ACCEPTED
    assert len(srv.lists[pm.MISSION]) == 5 and len(saved[pm.MISSION]) == 5
    count = srv.handle(mav.MAVLink_mission_request_list_message(1, 1, 0), GCS, "to", 0.0)
    assert count[0].count == 5
    item = srv.handle(mav.MAVLink_mission_request_int_message(1, 1, 3, 0), GCS, "to", 0.0)[0]
    assert item.get_type() == "MISSION_ITEM_INT" and item.x == LAT + 5400 and item.z == 10.0
    legacy = srv.handle(mav.MAVLink_mission_request_message(1, 1, 3, 0), GCS, "to", 0.0)[0]
    assert legacy.get_type() == "MISSION_ITEM" and legacy.x == pytest.approx((LAT + 5400) * 1e-7)
    past = srv.handle(mav.MAVLink_mission_request_int_message(1, 1, 5, 0), GCS, "to", 0.0)
    assert _ack(past) == mav.MAV_MISSION_INVALID_SEQUENCE


def test_a_nan_yaw_means_unchanged_and_is_taken() -> None:
    srv = MissionServer()
    nan_yaw = mav.MAVLink_mission_item_int_message(1, 1, 1, 6, 16, 0, 1, 0, 0, 0, math.nan,
                                                   LAT, LON, 10.0, 0)  # fmt: skip
    assert _ack(_upload(srv, [_wp(0), nan_yaw])) == mav.MAV_MISSION_ACCEPTED
    inf = mav.MAVLink_mission_item_int_message(1, 1, 1, 6, 16, 0, 1, math.inf, 0, 0, 0,
                                               LAT, LON, 10.0, 0)  # fmt: skip
    assert _ack(_upload(srv, [_wp(0), inf])) == mav.MAV_MISSION_INVALID_PARAM1


def test_legacy_float_items_are_taken() -> None:
    srv = MissionServer()
    items = [
        mav.MAVLink_mission_item_message(1, 1, k, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                                         mav.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0,
                                         47.397742 + k * 1e-4, 8.545594, 10.0, 0)
        for k in range(3)
    ]  # fmt: skip
    assert _ack(_upload(srv, items)) == mav.MAV_MISSION_ACCEPTED
    assert srv.lists[pm.MISSION][2].x == round((47.397742 + 2e-4) * 1e7)


@pytest.mark.parametrize(
    ("bad", "result"),
    [
        (_wp(2, cmd=mav.MAV_CMD_DO_SET_SERVO), mav.MAV_MISSION_UNSUPPORTED),
        (_wp(2, frame=mav.MAV_FRAME_LOCAL_NED), mav.MAV_MISSION_UNSUPPORTED_FRAME),
        (_wp(2, alt_m=math.nan), mav.MAV_MISSION_INVALID_PARAM7),
        (mav.MAVLink_mission_item_int_message(1, 1, 2, 6, 16, 0, 1, 0, 0, 0, 0, 950_000_000,
                                              LON, 10, 0), mav.MAV_MISSION_INVALID_PARAM5_X),
        (_wp(3), mav.MAV_MISSION_INVALID_SEQUENCE),  # item 3 when 2 was asked for
        (_wp(2, mtype=pm.FENCE), mav.MAV_MISSION_ERROR),  # not the type being uploaded
    ],
)  # fmt: skip
def test_a_bad_item_ends_the_upload_and_keeps_the_old_mission(bad: object, result: int) -> None:
    srv = MissionServer()
    assert _ack(_upload(srv, _square())) == mav.MAV_MISSION_ACCEPTED
    old = list(srv.lists[pm.MISSION])
    out = _upload(srv, [_wp(0), _wp(1), bad])
    assert _ack(out) == result
    assert srv.lists[pm.MISSION] == old and srv.upload is None


def test_a_repeated_item_is_asked_again_not_refused() -> None:
    srv = MissionServer()
    srv.handle(mav.MAVLink_mission_count_message(1, 1, 3, 0), GCS, "to", 0.0)
    srv.handle(_wp(0), GCS, "to", 0.0)
    again = srv.handle(_wp(0), GCS, "to", 0.0)  # the client's retry of item 0
    assert again[0].get_type() == "MISSION_REQUEST_INT" and again[0].seq == 1


def test_silence_is_retried_then_cancelled_and_the_old_mission_kept() -> None:
    srv = MissionServer()
    assert _ack(_upload(srv, _square())) == mav.MAV_MISSION_ACCEPTED
    old = list(srv.lists[pm.MISSION])
    srv.handle(mav.MAVLink_mission_count_message(1, 1, 4, 0), GCS, "to", 0.0)
    srv.handle(_wp(0), GCS, "to", 0.0)
    t = 0.0
    retries = []
    for _ in range(RETRIES + 1):
        t += RETRY_S + 0.01
        retries += srv.tick(t)
    assert [m.get_type() for _, m in retries] == ["MISSION_REQUEST_INT"] * RETRIES + ["MISSION_ACK"]
    assert all(m.seq == 1 for _, m in retries[:-1]) and all(to == "to" for to, _ in retries)
    assert retries[-1][1].type == mav.MAV_MISSION_OPERATION_CANCELLED
    assert srv.lists[pm.MISSION] == old and srv.upload is None


def test_a_second_client_is_denied_while_one_uploads() -> None:
    srv = MissionServer()
    srv.handle(mav.MAVLink_mission_count_message(1, 1, 3, 0), GCS, "to", 0.0)
    out = srv.handle(mav.MAVLink_mission_count_message(1, 1, 2, 0), OTHER, "other", 0.0)
    assert _ack(out) == mav.MAV_MISSION_DENIED and srv.upload is not None


def test_too_many_items_unknown_types_clear_and_set_current() -> None:
    srv = MissionServer()
    out = srv.handle(mav.MAVLink_mission_count_message(1, 1, pm.MAX_ITEMS + 1, 0), GCS, "to", 0)
    assert _ack(out) == mav.MAV_MISSION_NO_SPACE
    out = srv.handle(mav.MAVLink_mission_count_message(1, 1, 2, 7), GCS, "to", 0.0)
    assert _ack(out) == mav.MAV_MISSION_UNSUPPORTED
    assert _ack(_upload(srv, _square())) == mav.MAV_MISSION_ACCEPTED
    cur = srv.handle(mav.MAVLink_mission_set_current_message(1, 1, 3), GCS, "to", 0.0)
    assert cur[0].get_type() == "MISSION_CURRENT" and cur[0].seq == 3 and cur[0].total == 5
    cur = srv.handle(mav.MAVLink_mission_set_current_message(1, 1, 9), GCS, "to", 0.0)
    assert cur[0].seq == 3  # out of range: unchanged, and said so
    assert _ack(srv.handle(mav.MAVLink_mission_clear_all_message(1, 1, 0), GCS, "to", 0.0)) == 0
    assert srv.lists[pm.MISSION] == [] and srv.current == 0


def test_fence_and_rally_lists_are_their_own() -> None:
    srv = MissionServer()
    poly = mav.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
    corners = ((0.0, 0.0), (100.0, 0.0), (100.0, 100.0))
    fence = [_wp(k, n, cmd=poly, mtype=pm.FENCE, p1=3, east_m=e) for k, (n, e) in enumerate(corners)]
    assert _ack(_upload(srv, fence, mtype=pm.FENCE)) == mav.MAV_MISSION_ACCEPTED
    rally = [_wp(0, cmd=mav.MAV_CMD_NAV_RALLY_POINT, mtype=pm.RALLY)]
    assert _ack(_upload(srv, rally, mtype=pm.RALLY)) == mav.MAV_MISSION_ACCEPTED
    assert (len(srv.lists[pm.FENCE]), len(srv.lists[pm.RALLY]), len(srv.lists[pm.MISSION])) == (
        3, 1, 0,
    )  # fmt: skip
    wrong = [_wp(0, mtype=pm.FENCE)]  # a waypoint is not a fence item
    assert _ack(_upload(srv, wrong, mtype=pm.FENCE)) == mav.MAV_MISSION_UNSUPPORTED


def test_item_0_downloads_as_home_once_there_is_one() -> None:
    home = pm.MissionItem(0, mav.MAV_FRAME_GLOBAL_INT, mav.MAV_CMD_NAV_WAYPOINT, x=1, y=2, z=488.0)
    srv = MissionServer(home=lambda: home)
    _upload(srv, _square())
    item0 = srv.handle(mav.MAVLink_mission_request_int_message(1, 1, 0, 0), GCS, "to", 0.0)[0]
    assert (item0.x, item0.y, item0.z) == (1, 2, 488.0)


def test_wpl_round_trip() -> None:
    srv = MissionServer()
    _upload(srv, _square())
    text = pm.to_wpl(srv.lists[pm.MISSION])
    back, errors = pm.from_wpl(text)
    assert errors == [] and back == srv.lists[pm.MISSION]
    assert pm.from_wpl("hello\n")[1] and pm.from_wpl(pm.WPL_HEADER + "\n1 2 3\n")[1]


def test_the_lists_on_disk_load_and_a_damaged_one_is_refused(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from autopilot.service.missions import list_path, open_missions
    from autopilot.vehicle import Vehicle

    srv = MissionServer()
    _upload(srv, _square())
    list_path(tmp_path, 1, pm.MISSION).write_text(pm.to_wpl(srv.lists[pm.MISSION]))
    bad = pm.to_wpl([pm.MissionItem(0, 6, mav.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
                                    mission_type=pm.FENCE),
                     pm.MissionItem(1, 6, mav.MAV_CMD_NAV_WAYPOINT, mission_type=pm.FENCE)])  # fmt: skip
    list_path(tmp_path, 1, pm.FENCE).write_text(bad)  # a waypoint in a fence: not flyable
    boot: list[tuple[int, str]] = []
    loaded = open_missions(tmp_path, 1, Vehicle(), boot)
    assert loaded.lists[pm.MISSION] == srv.lists[pm.MISSION]
    assert loaded.lists[pm.FENCE] == [] and len(boot) == 1 and "fence-1.waypoints" in boot[0][1]
    loaded.save(pm.RALLY, [])  # written atomically, no temp file left
    assert list_path(tmp_path, 1, pm.RALLY).read_text() == pm.WPL_HEADER + "\n"
    assert not list(tmp_path.glob("*.tmp"))


def test_whole_list_checks_refuse_and_keep_the_old_list_and_say_why() -> None:
    said: list[str] = []
    srv = MissionServer(notify=said.append)
    _upload(srv, _square())
    poly = mav.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
    short = [_wp(k, 10.0 * k, cmd=poly, mtype=pm.FENCE, p1=4) for k in range(3)]  # 3 of 4
    assert _ack(_upload(srv, short, mtype=pm.FENCE)) == mav.MAV_MISSION_INVALID_PARAM1
    assert "polygon of 4 vertices is not 4 items long" in said[-1], said
    two = [_wp(k, 10.0 * k, cmd=poly, mtype=pm.FENCE, p1=2) for k in range(2)]
    assert _ack(_upload(srv, two, mtype=pm.FENCE)) == mav.MAV_MISSION_INVALID_PARAM1
    circle = [_wp(0, cmd=mav.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, mtype=pm.FENCE, p1=0.0)]
    assert _ack(_upload(srv, circle, mtype=pm.FENCE)) == mav.MAV_MISSION_INVALID_PARAM1
    assert srv.lists[pm.FENCE] == []
    jump = [_wp(0), _wp(1), _wp(2, cmd=mav.MAV_CMD_DO_JUMP, p1=7)]  # item 7 does not exist
    assert _ack(_upload(srv, jump)) == mav.MAV_MISSION_INVALID_PARAM1
    assert "DO_JUMP to 7" in said[-1]
    delay = [_wp(0), _wp(1, cmd=mav.MAV_CMD_NAV_DELAY, p1=-1.0)]  # until a time of day
    assert _ack(_upload(srv, delay)) == mav.MAV_MISSION_INVALID_PARAM1
    assert len(srv.lists[pm.MISSION]) == 5  # the square is still the mission
    unsupported = [_wp(0), _wp(1, cmd=mav.MAV_CMD_DO_SET_SERVO)]
    assert _ack(_upload(srv, unsupported)) == mav.MAV_MISSION_UNSUPPORTED
    assert "command 183 not supported" in said[-1], said
