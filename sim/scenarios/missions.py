"""Mission scenarios: an AUTO square in wind, and the geofence's ceiling and radius.

Figures come from the simulator's true state (GPS errors on unless ``--no-gps-errors``). The
waypoints are placed from the sim's home with the same flat-earth geometry the sim's GPS uses,
so a waypoint's true position is its offset from the sim's origin.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from autopilot.nav_modes import GUIDED, LOITER
from protocol import mission as pm
from sim.gps import DEFAULT_HOME
from sim.scenarios.runner import ClosedLoop, ScenarioConfig, ScenarioError, open_loop
from sim.world import SimConfig

if TYPE_CHECKING:
    from sim.scenarios.catalog import ScenarioResult

C = pm.mavlink
SQUARE_M = 20.0
MISSION_ALT_M = 10.0
CORNERS_NE = ((SQUARE_M, 0.0), (SQUARE_M, SQUARE_M), (0.0, SQUARE_M), (0.0, 0.0))
WIND_MPS = 5.0
GUST_MPS = 2.0


def square_mission(
    home: tuple[float, float, float] = DEFAULT_HOME, side_m: float = SQUARE_M,
    alt_m: float = MISSION_ALT_M,
) -> list[pm.MissionItem]:  # fmt: skip
    """Home, take-off to ``alt_m``, the square's corners north → north-east → east → home (at
    ``alt_m``, yaw NaN: WP_YAW_BEHAVIOR), land at home — what ``examples/square.*`` hold."""
    lat0, lon0, alt0 = home
    items = [pm.nav_item(0, C.MAV_CMD_NAV_WAYPOINT, lat0, lon0, alt0, frame=C.MAV_FRAME_GLOBAL)]
    items.append(pm.nav_item(1, C.MAV_CMD_NAV_TAKEOFF, 0.0, 0.0, alt_m))
    for n, e in ((side_m, 0.0), (side_m, side_m), (0.0, side_m), (0.0, 0.0)):
        lat, lon = pm.offset_deg(lat0, lon0, n, e)
        items.append(pm.nav_item(len(items), C.MAV_CMD_NAV_WAYPOINT, lat, lon, alt_m, p4=math.nan))
    items.append(pm.nav_item(len(items), C.MAV_CMD_NAV_LAND, lat0, lon0, 0.0))
    return items


def _result(
    name: str, figures: dict[str, float], loop: ClosedLoop, signals: tuple[str, ...]
) -> ScenarioResult:
    from sim.scenarios.catalog import ScenarioResult  # the catalog imports this module

    return ScenarioResult(name, figures, loop.trace, signals)


def _item_times(loop: ClosedLoop) -> dict[int, float]:
    """Sim time (s) each mission item started, from the vehicle's ``Mission: N …`` messages."""
    times: dict[int, float] = {}
    for e in loop.events:
        t_s, _, text = e.strip().partition(" ")
        if text.startswith("Mission: ") and text[9:].split(" ")[0].isdigit():
            times.setdefault(int(text[9:].split(" ")[0]), float(t_s))
    return times


def mission(cfg: ScenarioConfig) -> ScenarioResult:
    """AUTO: a 20 m square at 10 m in 5 m/s wind from the west with 2 m/s gusts — take-off,
    four corners, land at home. For each corner, the closest true pass (3-D) while it was the
    current item, against WPNAV_RADIUS; the true landing point's distance from home."""
    sc = SimConfig(wind_speed_mps=WIND_MPS, wind_from_deg=270.0, gust_mps=GUST_MPS)
    loop = open_loop(cfg, sc)
    loop.run_until(loop.position_ready, 30.0, "a position estimate (GPS)")
    items = square_mission()
    loop.upload(items)
    loop.set_mode(GUIDED)
    loop.arm()
    t0 = loop.t_s
    loop.mission_start()
    loop.run_until(lambda: not loop.armed(), 180.0, "the mission to end (landed, disarmed)")
    t_end = loop.t_s
    times = _item_times(loop)
    tr = loop.trace
    radius_m = loop.param("WPNAV_RADIUS") * 0.01
    passes: list[float] = []
    for k, (n, e) in enumerate(CORNERS_NE):
        seq = 2 + k
        if seq not in times or seq + 1 not in times:
            raise ScenarioError(f"item {seq} was never flown: {times}")
        i0, i1 = tr.window(times[seq], times[seq + 1] + 0.05)
        d = [
            math.sqrt((tr.north_m[i] - n) ** 2 + (tr.east_m[i] - e) ** 2
                      + (tr.alt_m[i] - MISSION_ALT_M) ** 2)
            for i in range(i0, i1)
        ]  # fmt: skip
        passes.append(min(d))
    s = loop.sim.truth()
    figures = {
        "waypoints": float(len(passes)),
        "waypoints_passed": float(sum(1 for p in passes if p <= radius_m)),
        "worst_pass_m": max(passes),
        **{f"wp{k + 1}_pass_m": p for k, p in enumerate(passes)},
        "wpnav_radius_m": radius_m,
        "landing_distance_m": math.hypot(s.x_m, s.y_m),
        "mission_time_s": t_end - t0,
        "disarmed": 0.0 if loop.armed() else 1.0,
    }
    return _result("mission", figures, loop, ("north_m", "east_m", "alt_m"))


def fence(cfg: ScenarioConfig) -> ScenarioResult:
    """The geofence on with its ceiling and circle (FENCE_ENABLE 1, FENCE_TYPE |= 3, FENCE_ACTION
    RTL, FENCE_ALT_MAX and FENCE_RADIUS as set): LOITER with the throttle full up until the fence turns the
    vehicle back, then (at that height) full forward stick north until it turns it back again,
    then RTL home. How far past the ceiling and past the radius it got (true state; negative:
    it stopped short)."""
    loop = open_loop(cfg, None)
    if loop.param("FENCE_ENABLE") < 0.5:
        loop.set_param("FENCE_ENABLE", 1.0)
    if int(loop.param("FENCE_TYPE")) & 3 != 3:  # the ceiling and the circle at least
        loop.set_param("FENCE_TYPE", float(int(loop.param("FENCE_TYPE")) | 3))
    ceiling_m = loop.param("FENCE_ALT_MAX")
    radius_m = loop.param("FENCE_RADIUS")
    loop.run_until(loop.position_ready, 30.0, "a position estimate (GPS)")
    loop.set_mode(GUIDED)
    loop.arm()
    loop.guided_takeoff(MISSION_ALT_M)
    loop.run_until(lambda: loop.true_alt_m() > MISSION_ALT_M - 0.2, 30.0, "take-off")
    loop.set_mode(LOITER)
    loop.sticks(0.0, 0.0, 0.0, 1.0)  # climb as fast as LOITER climbs
    loop.run_until(lambda: loop.mode() != LOITER, 2.0 * ceiling_m, "the ceiling to act")
    top = loop.t_s
    loop.sticks(0.0, 0.0, 0.0, 0.5)
    loop.run_for(10.0)
    loop.set_mode(LOITER)
    loop.sticks(0.0, -1.0, 0.0, 0.5)  # full forward: north at LOIT_SPEED
    loop.run_until(lambda: loop.mode() != LOITER, radius_m, "the radius to act")
    far = loop.t_s - top
    loop.sticks(0.0, 0.0, 0.0, 0.5)
    loop.run_until(lambda: not loop.armed(), 2.0 * radius_m + 2.0 * ceiling_m, "RTL to land")
    tr = loop.trace
    s = loop.sim.truth()
    figures = {
        "ceiling_overshoot_m": max(tr.alt_m) - ceiling_m,
        "radius_overshoot_m": max(map(math.hypot, tr.north_m, tr.east_m)) - radius_m,
        "fence_alt_max_m": ceiling_m,
        "fence_radius_m": radius_m,
        "breaches": float(sum(1 for e in loop.events if "Fence breach" in e)),
        "ceiling_act_time_s": top,
        "radius_act_time_s": far,
        "landing_distance_m": math.hypot(s.x_m, s.y_m),
        "disarmed": 0.0 if loop.armed() else 1.0,
    }
    return _result("fence", figures, loop, ("north_m", "east_m", "alt_m"))


SCENARIOS = {"mission": mission, "fence": fence}
