"""AUTO in process (Vehicle + Simulation with the sim's GPS): every supported item does what
ArduCopter's does, in order, on the sim clock; what AUTO refuses and why; resuming, restarting
and a mission replaced in flight. Judged on the sim's truth, the items the vehicle reports
reached (MISSION_ITEM_REACHED) and its messages (STATUSTEXT)."""

from __future__ import annotations

import math

import pytest

from autopilot import auto_mode as am
from autopilot import nav_modes as nm
from protocol import mission as pm
from sim.gps import DEFAULT_HOME
from sim.scenarios.runner import ClosedLoop, ScenarioConfig, ScenarioError
from sim.world import SimConfig

C = pm.mavlink
LAT0, LON0, _ = DEFAULT_HOME
NAN = math.nan


def _loop(**params: float) -> ClosedLoop:
    loop = ClosedLoop(ScenarioConfig(params=dict(params)), SimConfig())
    loop.record_every = 0
    loop.run_until(loop.position_ready, 10.0, "a position")
    return loop


def _at(seq: int, command: int, n: float = 0.0, e: float = 0.0, alt: float = 10.0,
        **p: float) -> pm.MissionItem:  # fmt: skip
    lat, lon = pm.offset_deg(LAT0, LON0, n, e)
    return pm.nav_item(seq, command, lat, lon, alt, p.get("p1", 0.0), p.get("p2", 0.0),
                       p.get("p3", 0.0), p.get("p4", NAN))  # fmt: skip


def _do(seq: int, command: int, p1: float = 0.0, p2: float = 0.0, p3: float = 0.0,
        p4: float = 0.0) -> pm.MissionItem:  # fmt: skip
    return pm.MissionItem(seq, C.MAV_FRAME_MISSION, command, param1=p1, param2=p2, param3=p3,
                          param4=p4)  # fmt: skip


def _mission(*body: tuple) -> list[pm.MissionItem]:
    """Home, then the items (command, args…) numbered from 1."""
    items = [pm.nav_item(0, C.MAV_CMD_NAV_WAYPOINT, LAT0, LON0, 488.0, frame=C.MAV_FRAME_GLOBAL)]
    for spec in body:
        kind, command, *args = spec
        kw = args[-1] if args and isinstance(args[-1], dict) else {}
        pos = [a for a in args if not isinstance(a, dict)]
        make = _at if kind == "at" else _do
        items.append(make(len(items), command, *pos, **kw))
    return items


def _fly(loop: ClosedLoop, items: list[pm.MissionItem], until, timeout_s: float, what: str):
    """Upload, arm in GUIDED, MISSION_START, run until ``until()``: (reached seqs, start times
    of the items by seq — from the vehicle's "Mission: N …" messages)."""
    loop.upload(items)
    loop.set_mode(nm.GUIDED)
    loop.arm()
    loop.mission_start()
    loop.run_until(until, timeout_s, what)
    return list(loop.vehicle.auto.reached), _starts(loop)


def _starts(loop: ClosedLoop) -> dict[int, list[float]]:
    out: dict[int, list[float]] = {}
    for e in loop.events:
        t, _, text = e.strip().partition(" ")
        if text.startswith("Mission: ") and text[9:].split(" ")[0].isdigit():
            out.setdefault(int(text[9:].split(" ")[0]), []).append(float(t))
    return out


def _landed_and_disarmed(loop: ClosedLoop):
    return lambda: not loop.armed()


def test_square_flies_every_item_in_order_and_lands_at_home() -> None:
    loop = _loop()
    items = _mission(("at", C.MAV_CMD_NAV_TAKEOFF, 0, 0, 10.0),
                     *(("at", C.MAV_CMD_NAV_WAYPOINT, n, e, 10.0)
                       for n, e in ((20, 0), (20, 20), (0, 20), (0, 0))),
                     ("at", C.MAV_CMD_NAV_LAND, 0, 0, 0.0))  # fmt: skip
    reached, starts = _fly(loop, items, _landed_and_disarmed(loop), 120.0, "landed")
    assert reached == [1, 2, 3, 4, 5, 6]
    assert sorted(starts) == [1, 2, 3, 4, 5, 6]
    v = loop.vehicle
    assert v.auto.state == am.MS_COMPLETE and v.mode == nm.AUTO
    s = loop.sim.truth()
    assert math.hypot(s.x_m, s.y_m) < 0.6, (s.x_m, s.y_m)
    text = "\n".join(loop.events)
    assert "Mission complete: landed" in text and "Disarming motors: landed" in text


def test_hold_times_loiter_time_and_nav_delay_last_as_long_as_asked() -> None:
    loop = _loop()
    items = _mission(("at", C.MAV_CMD_NAV_TAKEOFF, 0, 0, 6.0),
                     ("at", C.MAV_CMD_NAV_WAYPOINT, 10, 0, 6.0, {"p1": 3.0}),
                     ("at", C.MAV_CMD_NAV_LOITER_TIME, 10, 10, 6.0, {"p1": 4.0}),
                     ("do", C.MAV_CMD_NAV_DELAY, 2.5),
                     ("at", C.MAV_CMD_NAV_LAND, 0, 0, 0.0))  # fmt: skip
    loop.upload(items)
    loop.set_mode(nm.GUIDED)
    loop.arm()
    loop.mission_start()
    auto = loop.vehicle.auto
    reached_at: dict[int, float] = {}

    def watch() -> bool:
        for seq in auto.reached:
            reached_at.setdefault(seq, loop.t_s)
        return not loop.armed()

    loop.run_until(watch, 120.0, "landed")
    starts = _starts(loop)
    assert starts[3][0] - reached_at[2] == pytest.approx(3.0, abs=0.01)  # the waypoint's hold
    assert starts[4][0] - reached_at[3] == pytest.approx(4.0, abs=0.01)  # LOITER_TIME
    assert starts[5][0] - starts[4][0] == pytest.approx(2.5, abs=0.01)  # NAV_DELAY


def test_do_jump_repeats_and_the_mission_goes_on_after_it() -> None:
    loop = _loop()
    items = _mission(("at", C.MAV_CMD_NAV_TAKEOFF, 0, 0, 5.0),
                     ("at", C.MAV_CMD_NAV_WAYPOINT, 8, 0, 5.0),
                     ("at", C.MAV_CMD_NAV_WAYPOINT, 8, 8, 5.0),
                     ("do", C.MAV_CMD_DO_JUMP, 2, 2),  # back to item 2, twice
                     ("at", C.MAV_CMD_NAV_LAND, 0, 0, 0.0))  # fmt: skip
    reached, _ = _fly(loop, items, _landed_and_disarmed(loop), 200.0, "landed")
    assert reached == [1, 2, 3, 2, 3, 2, 3, 5]


def test_a_condition_delay_holds_back_the_do_commands_after_it_not_the_flight() -> None:
    loop = _loop()
    items = _mission(("at", C.MAV_CMD_NAV_TAKEOFF, 0, 0, 5.0),
                     ("at", C.MAV_CMD_NAV_WAYPOINT, 60, 0, 5.0),
                     ("do", C.MAV_CMD_CONDITION_DELAY, 4.0),
                     ("do", C.MAV_CMD_DO_CHANGE_SPEED, 0, 2.0),
                     ("at", C.MAV_CMD_NAV_LAND, 60, 0, 0.0))  # fmt: skip
    v = loop.vehicle
    _fly(loop, items, lambda: v.auto.current == 2, 60.0, "the long leg")
    t_leg = loop.t_s
    loop.run_until(lambda: v.nav.speed_override_mps > 0.0, 20.0, "DO_CHANGE_SPEED")
    assert loop.t_s - t_leg == pytest.approx(4.0, abs=0.01)
    assert v.nav.speed_override_mps == 2.0 and v.auto.current == 2  # still on the leg
    loop.run_for(3.0)
    s = loop.sim.truth()
    assert math.hypot(s.vn_mps, s.ve_mps) == pytest.approx(2.0, abs=0.3)  # the new speed


def test_condition_yaw_and_a_waypoint_heading_turn_the_vehicle() -> None:
    loop = _loop(WP_YAW_BEHAVIOR=0)
    items = _mission(("at", C.MAV_CMD_NAV_TAKEOFF, 0, 0, 5.0),
                     ("do", C.MAV_CMD_NAV_DELAY, 6.0),
                     ("do", C.MAV_CMD_CONDITION_YAW, 90.0, 45.0, 0, 0),
                     ("at", C.MAV_CMD_NAV_WAYPOINT, 5, 0, 5.0, {"p1": 5.0, "p4": -135.0}),
                     ("at", C.MAV_CMD_NAV_LAND, 5, 0, 0.0))  # fmt: skip
    v = loop.vehicle
    _fly(loop, items, lambda: v.auto.current == 2, 60.0, "the delay")
    loop.run_for(5.0)
    assert math.degrees(v.est.yaw_rad) == pytest.approx(90.0, abs=3.0)
    loop.run_until(lambda: v.auto.current == 5, 60.0, "the waypoint's hold to end")
    assert math.degrees(v.est.yaw_rad) == pytest.approx(-135.0, abs=3.0)


def test_loiter_unlim_holds_until_told_and_an_rtl_item_comes_home() -> None:
    loop = _loop()
    items = _mission(("at", C.MAV_CMD_NAV_TAKEOFF, 0, 0, 8.0),
                     ("at", C.MAV_CMD_NAV_LOITER_UNLIM, 15, 10, 8.0),
                     ("at", C.MAV_CMD_NAV_WAYPOINT, 30, 0, 8.0),
                     ("do", C.MAV_CMD_NAV_RETURN_TO_LAUNCH))  # fmt: skip
    v = loop.vehicle
    _fly(loop, items, lambda: 2 in v.auto.reached, 60.0, "LOITER_UNLIM's point")
    loop.run_for(20.0)
    assert v.auto.current == 2
    s = loop.sim.truth()
    assert math.hypot(s.x_m - 15.0, s.y_m - 10.0) < 1.0
    assert v.mission_set_current(3)[0]  # MISSION_SET_CURRENT: on with the mission now
    loop.run_until(lambda: not loop.armed(), 120.0, "RTL to land")
    s = loop.sim.truth()
    assert math.hypot(s.x_m, s.y_m) < 0.6 and 4 in v.auto.reached


def test_auto_refuses_what_it_cannot_fly_and_says_why() -> None:
    loop = _loop()
    v = loop.vehicle
    ok, text = v.set_mode(nm.AUTO)
    assert not ok and text == "Mode change to AUTO refused: no mission"
    assert not v.mission_start()[0]  # disarmed
    loop.step()  # the vehicle's messages reach the loop's log with a step
    assert "Mission start: refused, not armed" in loop.events[-1]
    no_takeoff = _mission(("at", C.MAV_CMD_NAV_WAYPOINT, 10, 0, 10.0))
    loop.upload(no_takeoff)
    assert v.set_mode(nm.AUTO)[0]  # disarmed on the ground: may be selected...
    assert "PreArm: Mode not armable (AUTO)" in [f.message for f in v.prearm_failures()]
    loop.set_mode(nm.GUIDED)
    loop.arm()
    ok, text = v.set_mode(nm.AUTO)  # ...but armed on the ground it must start with a take-off
    assert not ok and "does not start with a take-off" in text, text
    with pytest.raises(ScenarioError, match="not supported"):
        loop.upload(_mission(("do", C.MAV_CMD_DO_SET_SERVO, 1, 1500)))
    assert not v.mission_set_current(9)[0]


@pytest.mark.parametrize("restart", [0, 1])
def test_leaving_auto_and_coming_back_resumes_or_restarts(restart: int) -> None:
    loop = _loop(MIS_RESTART=restart)
    items = _mission(("at", C.MAV_CMD_NAV_TAKEOFF, 0, 0, 6.0),
                     ("at", C.MAV_CMD_NAV_WAYPOINT, 10, 0, 6.0),
                     ("at", C.MAV_CMD_NAV_WAYPOINT, 10, 10, 6.0),
                     ("at", C.MAV_CMD_NAV_LAND, 0, 0, 0.0))  # fmt: skip
    v = loop.vehicle
    _fly(loop, items, lambda: v.auto.current == 3, 60.0, "item 3")
    loop.set_mode(nm.LOITER)
    assert v.auto.state == am.MS_PAUSED
    loop.run_for(2.0)
    loop.set_mode(nm.AUTO)
    assert v.auto.current == (1 if restart else 3)


def test_a_mission_replaced_in_flight_carries_on_at_the_same_item() -> None:
    loop = _loop()
    first = _mission(("at", C.MAV_CMD_NAV_TAKEOFF, 0, 0, 6.0),
                     ("at", C.MAV_CMD_NAV_LOITER_UNLIM, 10, 0, 6.0))  # fmt: skip
    v = loop.vehicle
    _fly(loop, first, lambda: v.auto.current == 2, 60.0, "the loiter")
    second = _mission(("at", C.MAV_CMD_NAV_TAKEOFF, 0, 0, 6.0),
                      ("at", C.MAV_CMD_NAV_WAYPOINT, 0, 12, 6.0),
                      ("at", C.MAV_CMD_NAV_LAND, 0, 12, 0.0))  # fmt: skip
    loop.upload(second)
    assert v.auto.current == 2 and v.mode == nm.AUTO
    loop.run_until(lambda: not loop.armed(), 90.0, "landed")
    s = loop.sim.truth()
    assert math.hypot(s.x_m, s.y_m - 12.0) < 0.6


def test_amsl_and_relative_frames_and_float_items_fly_the_same_altitudes() -> None:
    loop = _loop()
    home_amsl = loop.vehicle.pos.origin_alt_m + loop.vehicle.nav.home_alt_m
    lat, lon = pm.offset_deg(LAT0, LON0, 10.0, 0.0)
    items = _mission(("at", C.MAV_CMD_NAV_TAKEOFF, 0, 0, 6.0))
    items.append(pm.nav_item(2, C.MAV_CMD_NAV_WAYPOINT, lat, lon, home_amsl + 12.0, p1=3.0,
                             frame=C.MAV_FRAME_GLOBAL))  # AMSL, float form  # fmt: skip
    items.append(pm.nav_item(3, C.MAV_CMD_NAV_WAYPOINT, 0.0, 0.0, 8.0, p1=3.0,
                             frame=C.MAV_FRAME_GLOBAL_RELATIVE_ALT))  # here, 8 m  # fmt: skip
    items.append(pm.nav_item(4, C.MAV_CMD_NAV_LAND))
    v = loop.vehicle
    _fly(loop, items, lambda: v.auto.current == 3, 60.0, "the AMSL waypoint and its hold")
    assert loop.true_alt_m() == pytest.approx(12.0, abs=0.6)
    s = loop.sim.truth()
    assert math.hypot(s.x_m - 10.0, s.y_m) < 2.0
    loop.run_until(lambda: v.auto.current == 4, 60.0, "the relative one and its hold")
    assert loop.true_alt_m() == pytest.approx(8.0, abs=0.6)  # lat/lon 0: where it was
    s2 = loop.sim.truth()
    assert math.hypot(s2.x_m - s.x_m, s2.y_m - s.y_m) < 1.0
    loop.run_until(lambda: not loop.armed(), 60.0, "landed")
