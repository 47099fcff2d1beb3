"""The geofence and rally points: the zone geometry, and in process (Vehicle + Simulation with
the sim's GPS) what a breach does in the control step it is seen — RTL, LAND, BRAKE or a report
— the pre-arm check, GUIDED targets outside it refused, RTL to the nearest rally point."""

from __future__ import annotations

import math

import pytest

from autopilot import nav_modes as nm
from autopilot.geofence import ALT, CIRCLE, ZONES, Geofence, Zone
from autopilot.modes import ALT_HOLD
from autopilot.position_estimator import PositionEstimator
from protocol import mission as pm
from sim.gps import DEFAULT_HOME, GpsSpec
from sim.scenarios.runner import ClosedLoop, ScenarioConfig, ScenarioError
from sim.world import SimConfig

C = pm.mavlink
LAT0, LON0, _ = DEFAULT_HOME


def _fence_item(seq: int, command: int, n: float, e: float, p1: float) -> pm.MissionItem:
    lat, lon = pm.offset_deg(LAT0, LON0, n, e)
    return pm.nav_item(seq, command, lat, lon, 0.0, p1, mission_type=pm.FENCE)


def _square(n0: float, e0: float, side: float, command: int, seq0: int = 0) -> list:
    corners = ((n0, e0), (n0 + side, e0), (n0 + side, e0 + side), (n0, e0 + side))
    return [_fence_item(seq0 + k, command, n, e, 4) for k, (n, e) in enumerate(corners)]


def _loop(gps: GpsSpec | None = None, **params: float) -> ClosedLoop:
    loop = ClosedLoop(ScenarioConfig(params={"FENCE_ENABLE": 1.0, "FENCE_TYPE": 7.0, **params}),
                      SimConfig(gps=gps or GpsSpec()))  # fmt: skip
    loop.record_every = 0
    return loop


def _airborne(loop: ClosedLoop, alt_m: float = 10.0) -> ClosedLoop:
    loop.run_until(loop.position_ready, 10.0, "a position")
    loop.set_mode(nm.GUIDED)
    loop.arm()
    loop.guided_takeoff(alt_m)
    loop.run_until(lambda: loop.true_alt_m() > alt_m - 0.1, 30.0, "take-off")
    loop.set_mode(nm.LOITER)
    loop.sticks(0.0, 0.0, 0.0, 0.5)
    return loop


def _text(loop: ClosedLoop) -> str:
    return "\n".join(loop.events)


def test_zones_polygons_and_circles() -> None:
    square = Zone(True, [(0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0)], 0.0)
    assert square.contains(5.0, 5.0) and not square.contains(11.0, 5.0)
    assert not square.contains(5.0, -0.1) and not square.contains(-3.0, -3.0)
    ell = Zone(True, [(0, 0), (10, 0), (10, 3), (3, 3), (3, 10), (0, 10)], 0.0)  # concave
    assert ell.contains(1.0, 8.0) and ell.contains(8.0, 1.0) and not ell.contains(8.0, 8.0)
    circle = Zone(False, [(5.0, 5.0)], 2.0)
    assert circle.contains(6.0, 6.0) and not circle.contains(8.0, 5.0)


def test_the_fence_checks_what_its_type_says() -> None:
    pos = PositionEstimator()
    f = Geofence(pos)
    f.alt_max_m, f.radius_m = 50.0, 100.0
    f.types = ALT | CIRCLE | ZONES
    assert f.outside(10.0, 10.0, 20.0, 0.0, 0.0, True) == 0
    assert f.outside(0.0, 0.0, 51.0, 0.0, 0.0, True) == ALT
    assert f.outside(80.0, 80.0, 10.0, 0.0, 0.0, True) == CIRCLE
    assert f.outside(80.0, 80.0, 10.0, 0.0, 0.0, False) == 0  # no position: the ceiling only
    f.types = ALT
    assert f.outside(80.0, 80.0, 60.0, 0.0, 0.0, True) == ALT
    sn, se, salt = f.stopping_point(0.0, 0.0, 5.0, 0.0, 10.0, 2.5, 7.5, 30.0, 2.5)
    assert 2.5 < sn < 4.5 and se == 0.0 and 11.5 < salt < 12.5  # 5 m/s braked, 2.5 m/s up


def test_a_ceiling_breach_starts_rtl_in_the_same_step_and_stops_under_the_ceiling() -> None:
    loop = _airborne(_loop(FENCE_ALT_MAX=25.0))
    v = loop.vehicle
    loop.sticks(throttle=1.0)  # climb at full rate into the ceiling
    top = 0.0
    for _ in range(400 * 20):
        loop.step()
        top = max(top, loop.true_alt_m())
        if v.fence.breached:
            assert v.mode == nm.RTL  # acted in the step that saw it
            break
    else:
        pytest.fail("no breach")
    for _ in range(400 * 8):
        loop.step()
        top = max(top, loop.true_alt_m())
    assert loop.true_alt_m() < 25.0 - 1.0  # RTL flies FENCE_MARGIN under the ceiling
    assert top < 25.0 + 0.5  # it acts where it would stop: at the ceiling, not past it
    assert "Fence breach: altitude" in _text(loop) and "RTL" in _text(loop)
    loop.run_until(lambda: not loop.armed(), 120.0, "RTL home")
    s = loop.sim.truth()
    assert math.hypot(s.x_m, s.y_m) < 0.6


def test_a_radius_breach_with_fence_action_land_lands_where_it_stopped() -> None:
    loop = _airborne(_loop(FENCE_RADIUS=40.0, FENCE_ACTION=2.0))
    v = loop.vehicle
    loop.sticks(pitch=-1.0)  # north at LOIT_SPEED
    loop.run_until(lambda: v.mode != nm.LOITER, 30.0, "the fence")
    assert v.mode == nm.LAND and "Fence breach: radius" in _text(loop)
    loop.sticks(pitch=0.0)
    loop.run_until(lambda: not loop.armed(), 60.0, "landed")
    s = loop.sim.truth()
    assert 36.0 < math.hypot(s.x_m, s.y_m) < 40.0 + 2.0, (s.x_m, s.y_m)


def test_report_only_changes_nothing_and_brake_stops() -> None:
    loop = _airborne(_loop(FENCE_RADIUS=30.0, FENCE_ACTION=0.0))
    v = loop.vehicle
    loop.sticks(pitch=-1.0)
    loop.run_until(lambda: "Fence breach" in _text(loop), 30.0, "the report")
    assert v.mode == nm.LOITER  # report only
    loop.sticks(pitch=0.0)
    loop.run_for(3.0)
    loop.set_param("FENCE_ACTION", 4.0)  # BRAKE (or LAND)
    loop.set_mode(nm.GUIDED)
    loop.goto(0.0, 0.0, 10.0)  # back inside, then out again fast
    loop.run_until(lambda: math.hypot(*loop.position()[:2]) < 5.0, 30.0, "home")
    loop.set_mode(nm.LOITER)
    loop.sticks(pitch=-1.0)
    loop.run_until(lambda: v.mode != nm.LOITER, 30.0, "the fence")
    assert v.mode == nm.BRAKE
    loop.run_for(4.0)
    s = loop.sim.truth()
    assert math.hypot(s.vn_mps, s.ve_mps) < 0.5 and math.hypot(s.x_m, s.y_m) < 32.0


def test_without_a_position_a_ceiling_breach_lands() -> None:
    loop = _loop(FENCE_ALT_MAX=15.0, FENCE_TYPE=1.0)  # the ceiling needs no GPS
    loop.run_until(loop.position_ready, 10.0, "a position")
    loop.set_mode(nm.GUIDED)
    loop.arm()
    loop.guided_takeoff(8.0)
    loop.run_until(lambda: loop.true_alt_m() > 7.9, 30.0, "take-off")
    loop.set_mode(ALT_HOLD)
    loop.sim.gps.set_lost(True)
    loop.run_until(lambda: not loop.vehicle.pos.pos_ok, 10.0, "the position to go")
    loop.sticks(0.0, 0.0, 0.0, 1.0)
    loop.run_until(lambda: loop.vehicle.mode != ALT_HOLD, 20.0, "the ceiling")
    assert loop.vehicle.mode == nm.LAND  # RTL impossible without a position
    assert loop.true_alt_m() < 15.0 + 2.0


def test_arming_outside_an_inclusion_zone_fails_and_guided_targets_outside_are_refused() -> None:
    loop = _loop()
    loop.run_until(loop.position_ready, 10.0, "a position")
    v = loop.vehicle
    loop.upload(_square(20.0, 20.0, 30.0, C.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION),
                pm.FENCE)  # fmt: skip
    loop.set_mode(nm.GUIDED)
    fails = [f.message for f in v.prearm_failures()]
    assert "PreArm: Fence (vehicle outside the fence: outside an uploaded zone)" in fails
    big = _square(-50.0, -50.0, 100.0, C.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION)
    hole = [_fence_item(4, C.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, 20.0, 0.0, 5.0)]
    loop.upload(big + hole, pm.FENCE)
    assert not [f for f in v.prearm_failures() if "Fence" in f.message]
    loop.arm()
    loop.guided_takeoff(5.0)
    loop.run_until(lambda: loop.true_alt_m() > 4.9, 30.0, "take-off")
    with pytest.raises(ScenarioError, match="outside the fence"):
        loop.goto(20.0, 0.0, 5.0)  # in the exclusion circle
    with pytest.raises(ScenarioError, match="outside the fence"):
        loop.goto(60.0, 0.0, 5.0)  # past the polygon
    with pytest.raises(ScenarioError, match=r"outside the fence \(altitude"):
        loop.goto(0.0, 10.0, 130.0)  # over the ceiling
    loop.goto(10.0, 10.0, 5.0)  # inside: flown


def test_rtl_goes_to_the_nearest_rally_point_when_it_is_nearer_than_home() -> None:
    loop = _loop(FENCE_ENABLE=0.0)
    lat, lon = pm.offset_deg(LAT0, LON0, 40.0, 30.0)
    rally = [pm.nav_item(0, C.MAV_CMD_NAV_RALLY_POINT, lat, lon, 15.0, mission_type=pm.RALLY)]
    loop.upload(rally, pm.RALLY)
    _airborne(loop)
    loop.set_mode(nm.GUIDED)
    loop.goto(35.0, 20.0, 10.0)
    loop.run_until(lambda: math.hypot(loop.position()[0] - 35, loop.position()[1] - 20) < 1.0,
                   30.0, "out")  # fmt: skip
    loop.set_mode(nm.RTL)
    loop.run_until(lambda: not loop.armed(), 120.0, "RTL to land")
    s = loop.sim.truth()
    assert math.hypot(s.x_m - 40.0, s.y_m - 30.0) < 0.6, (s.x_m, s.y_m)


def test_the_ceiling_alone_needs_no_gps_to_arm_and_lands_without_one() -> None:
    loop = _loop(FENCE_TYPE=1.0, gps=GpsSpec(loss_at_s=0.0))  # never a fix
    v = loop.vehicle
    assert v.params["FENCE_ALT_MAX"] == 120.0  # the legal frame's ceiling, by default
    loop.run_for(3.0)
    assert not [f for f in v.prearm_failures() if "Fence" in f.message]
    loop.set_mode(ALT_HOLD)
    loop.arm()
    loop.sticks(0.0, 0.0, 0.0, 1.0)  # full climb, no GPS: at 120 m it lands
    loop.run_until(lambda: v.mode != ALT_HOLD, 120.0, "the ceiling")
    assert v.mode == nm.LAND and loop.true_alt_m() < 121.0
