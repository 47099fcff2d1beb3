"""Position-flight scenarios: LOITER in wind, a GUIDED leg, RTL, GUIDED take-off and LAND.

Figures come from the simulator's true state with the GPS's errors on (``--no-gps-errors`` turns
them off). The GPS's absolute error (its slow walk) shifts where the vehicle believes it is; a
figure that compares the true path with itself (a hold, a straight leg) includes the part of
the walk that happens during the measurement, not the offset it started with.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from autopilot.nav_modes import GUIDED, LAND, LOITER, RTL
from sim.scenarios.runner import ClosedLoop, ScenarioConfig, ScenarioError, open_loop
from sim.world import SimConfig

if TYPE_CHECKING:
    from sim.scenarios.catalog import ScenarioResult

NAV_ALT_M = 10.0
SETTLE_S = 5.0
LOITER_S = 60.0
GOTO_M = 50.0
RTL_OUT_M = 40.0
RTL_ALT_M = 15.0


def _result(
    name: str, figures: dict[str, float], loop: ClosedLoop, signals: tuple[str, ...]
) -> ScenarioResult:
    from sim.scenarios.catalog import ScenarioResult  # the catalog imports this module

    return ScenarioResult(name, figures, loop.trace, signals)


def _guided_start(cfg: ScenarioConfig, sim_config: SimConfig | None, alt_m: float) -> ClosedLoop:
    """Wait for a position, arm in GUIDED, take off to ``alt_m`` and settle."""
    loop = open_loop(cfg, sim_config)
    loop.run_until(loop.position_ready, 30.0, "a position estimate (GPS)")
    loop.set_mode(GUIDED)
    loop.arm()
    loop.guided_takeoff(alt_m)
    loop.run_until(lambda: loop.true_alt_m() > alt_m - 0.2, 30.0, f"take-off to {alt_m:g} m")
    loop.run_for(SETTLE_S)
    return loop


def _truth_ne(loop: ClosedLoop) -> tuple[float, float]:
    s = loop.sim.truth()
    return s.x_m, s.y_m


def loiter(cfg: ScenarioConfig) -> ScenarioResult:
    """GUIDED take-off to 10 m in 5 m/s wind (from the west) with 2 m/s gusts, LOITER with the
    sticks centred for 60 s: horizontal RMS and worst error from where the hold began."""
    sc = SimConfig(wind_speed_mps=5.0, wind_from_deg=270.0, gust_mps=2.0)
    loop = _guided_start(cfg, sc, NAV_ALT_M)
    loop.set_mode(LOITER)
    loop.sticks(0.0, 0.0, 0.0, 0.5)
    loop.run_for(SETTLE_S)
    hn, he = _truth_ne(loop)
    t0 = loop.t_s
    loop.run_for(LOITER_S)
    tr = loop.trace
    i0, i1 = tr.window(t0, t0 + LOITER_S)
    d2 = [(tr.north_m[i] - hn) ** 2 + (tr.east_m[i] - he) ** 2 for i in range(i0, i1)]
    alt = tr.alt_m[i0:i1]
    alt_mean = sum(alt) / len(alt)
    figures = {
        "horizontal_rms_m": math.sqrt(sum(d2) / len(d2)),
        "horizontal_max_m": math.sqrt(max(d2)),
        "alt_rms_m": math.sqrt(sum((a - alt_mean) ** 2 for a in alt) / len(alt)),
        "wind_mps": 5.0,
        "gust_mps": 2.0,
    }
    return _result("loiter", figures, loop, ("north_m", "east_m", "alt_m"))


def goto(cfg: ScenarioConfig) -> ScenarioResult:
    """GUIDED, 10 m up: a 50 m leg north at WPNAV_SPEED (5 m/s). Cross-track RMS against the
    straight line from the true start to the true point it came to rest at; arrival overshoot
    past that point along the line; the time to arrive and the cruise speed."""
    loop = _guided_start(cfg, None, NAV_ALT_M)
    sn, se = _truth_ne(loop)
    n0, e0, _ = loop.position()
    t0 = loop.t_s
    loop.goto(n0 + GOTO_M, e0, NAV_ALT_M)

    def arrived() -> bool:
        n, e, _ = loop.position()
        return math.hypot(n - (n0 + GOTO_M), e - e0) < 0.2

    loop.run_until(arrived, 60.0, f"arrival {GOTO_M:g} m north")
    t_arrive = loop.t_s - t0
    loop.run_for(10.0)
    rn, re = _truth_ne(loop)
    tr = loop.trace
    i0, i1 = tr.window(t0, loop.t_s)
    dn, de = rn - sn, re - se
    length = math.hypot(dn, de)
    un, ue = dn / length, de / length
    along = [(tr.north_m[i] - sn) * un + (tr.east_m[i] - se) * ue for i in range(i0, i1)]
    cross = [-(tr.north_m[i] - sn) * ue + (tr.east_m[i] - se) * un for i in range(i0, i1)]
    mid = [
        math.hypot(tr.north_m[i + 1] - tr.north_m[i], tr.east_m[i + 1] - tr.east_m[i])
        / (tr.t_s[i + 1] - tr.t_s[i])
        for i in range(i0, i1 - 1)
        if 0.3 * GOTO_M < along[i - i0] < 0.6 * GOTO_M
    ]
    mid.sort()
    figures = {
        "cross_track_rms_m": math.sqrt(sum(c * c for c in cross) / len(cross)),
        "cross_track_max_m": max(abs(c) for c in cross),
        "arrival_overshoot_m": max(0.0, max(along) - length),
        "leg_length_m": length,
        "time_to_arrive_s": t_arrive,
        "cruise_speed_mps": mid[len(mid) // 2] if mid else math.nan,
    }
    return _result("goto", figures, loop, ("north_m", "east_m", "alt_m"))


def _touchdown_speed(loop: ClosedLoop, timeout_s: float) -> tuple[float, float]:
    """Fly until the sim's airframe first reaches the ground (its height 1 cm or less; the
    sim's on-ground flag follows later, once it rests): (its descent speed the step before,
    m/s; the time it took)."""
    t0 = loop.t_s
    n = round(timeout_s * loop.cfg.control_rate_hz)
    last_vd = 0.0
    for _ in range(n):
        s = loop.sim.truth()
        if s.on_ground or -s.z_m <= 0.01:
            return last_vd, loop.t_s - t0
        last_vd = s.vd_mps
        loop.step()
    raise ScenarioError(f"no touchdown within {timeout_s:g} s")


def _wait_disarmed(loop: ClosedLoop, timeout_s: float) -> float:
    return loop.run_until(lambda: not loop.armed(), timeout_s, "disarm after landing")


def rtl(cfg: ScenarioConfig) -> ScenarioResult:
    """GUIDED to 40 m north at 15 m (RTL_ALT), RTL: the true landing point's distance from the
    true point it armed at, the touchdown speed, the time home."""
    loop = _guided_start(cfg, None, RTL_ALT_M)
    hn, he = 0.0, 0.0  # the airframe starts (and arms) at the sim's origin
    n0, e0, _ = loop.position()
    loop.goto(n0 + RTL_OUT_M, e0, RTL_ALT_M)
    loop.run_until(
        lambda: math.hypot(loop.position()[0] - n0 - RTL_OUT_M, loop.position()[1] - e0) < 0.2,
        60.0,
        "the way out",
    )
    loop.run_for(SETTLE_S)
    t0 = loop.t_s
    loop.set_mode(RTL)
    vd, _ = _touchdown_speed(loop, 120.0)
    _wait_disarmed(loop, 10.0)
    ln, le = _truth_ne(loop)
    figures = {
        "landing_distance_m": math.hypot(ln - hn, le - he),
        "touchdown_speed_mps": vd,
        "rtl_time_s": loop.t_s - t0,
        "disarmed": 0.0 if loop.armed() else 1.0,
    }
    return _result("rtl", figures, loop, ("north_m", "east_m", "alt_m"))


def takeoff_land(cfg: ScenarioConfig) -> ScenarioResult:
    """GUIDED take-off to 10 m, hold 5 s, LAND: altitude overshoot over the target, the
    touchdown speed, the time to disarm."""
    loop = _guided_start(cfg, None, NAV_ALT_M)
    tr = loop.trace
    overshoot = max(tr.alt_m) - NAV_ALT_M
    i0, _ = tr.window(loop.t_s - SETTLE_S, loop.t_s)
    settled = tr.alt_m[i0:]
    t0 = loop.t_s
    loop.set_mode(LAND)
    vd, _ = _touchdown_speed(loop, 60.0)
    _wait_disarmed(loop, 10.0)
    figures = {
        "alt_overshoot_m": max(0.0, overshoot),
        "alt_error_settled_m": abs(sum(settled) / len(settled) - NAV_ALT_M),
        "touchdown_speed_mps": vd,
        "land_time_s": loop.t_s - t0,
        "disarmed": 0.0 if loop.armed() else 1.0,
    }
    return _result("takeoff-land", figures, loop, ("alt_m",))


SCENARIOS = {"loiter": loiter, "goto": goto, "rtl": rtl, "takeoff-land": takeoff_land}
