"""The position modes in process (Vehicle + Simulation, the sim's GPS): what each flies, what it
refuses and why, and the fallbacks when what it needs goes away. Judged on the sim's truth and
on the vehicle's events (its STATUSTEXT), on the sim clock."""

from __future__ import annotations

import math

import pytest

from autopilot import nav_modes as nm
from sim.gps import GpsSpec
from sim.scenarios.runner import ClosedLoop, ScenarioConfig, ScenarioError
from sim.world import SimConfig


def _loop(gps: GpsSpec | None = None, **params: float) -> ClosedLoop:
    sc = SimConfig(gps=gps or GpsSpec())
    loop = ClosedLoop(ScenarioConfig(params=dict(params)), sc)
    loop.record_every = 0
    return loop


def _airborne(loop: ClosedLoop, alt_m: float = 10.0, mode: int = nm.GUIDED) -> ClosedLoop:
    loop.run_until(loop.position_ready, 10.0, "a position")
    loop.set_mode(nm.GUIDED)
    loop.arm()
    loop.guided_takeoff(alt_m)
    loop.run_until(lambda: loop.true_alt_m() > alt_m - 0.1, 30.0, "take-off")
    loop.run_for(3.0)
    if mode != nm.GUIDED:
        loop.set_mode(mode)
    loop.sticks(0.0, 0.0, 0.0, 0.5)
    return loop


def _texts(loop: ClosedLoop) -> str:
    return "\n".join(loop.events)


def _truth(loop: ClosedLoop) -> tuple[float, float, float, float]:
    s = loop.sim.truth()
    return s.x_m, s.y_m, s.vn_mps, s.ve_mps


def test_position_modes_are_refused_without_a_position_and_say_why() -> None:
    loop = _loop(GpsSpec(loss_at_s=0.0))  # never a fix
    loop.run_for(2.0)
    v = loop.vehicle
    assert not v.pos.pos_ok
    for mode in (nm.LOITER, nm.POSHOLD, nm.GUIDED, nm.BRAKE, nm.RTL):
        ok, text = v.set_mode(mode)
        assert not ok and text.endswith("refused: no position estimate (GPS)"), text
    assert v.set_mode(nm.LAND)[0]  # LAND needs no GPS
    fails = [f.message for f in v.prearm_failures()]
    assert "PreArm: Mode not armable (LAND)" in fails  # but it is not a mode to arm in


def test_losing_the_position_in_the_air_falls_back_to_land_and_lands() -> None:
    loop = _airborne(_loop(GpsSpec(loss_at_s=12.0)), mode=nm.LOITER)
    loop.run_until(lambda: loop.mode() == nm.LAND, 10.0, "the fallback to LAND")
    assert "Failsafe: GPS lost: LAND" in _texts(loop)  # FS_EKF_ACTION 1
    loop.run_until(lambda: not loop.armed(), 60.0, "landing and disarm")
    assert loop.true_alt_m() < 0.05 and "Disarming motors: landed" in _texts(loop)


def test_a_gps_glitch_is_refused_and_the_vehicle_stays_put() -> None:
    """A 10 m jump for 2 s: every glitched fix fails the innovation gate; LOITER holds."""
    loop = _airborne(_loop(GpsSpec(glitch_at_s=14.0, glitch_s=2.0, glitch_offset_ne_m=(10, 0))),
                     mode=nm.LOITER)  # fmt: skip
    n0, e0, _, _ = _truth(loop)
    pos = loop.vehicle.pos
    refused0 = pos.refused_fixes
    # The EKF origin is the first fix, the sim's NED origin the start: the estimate's offset
    # from the truth before the glitch is the GPS's own error (its walk), not the filter's.
    off_n, off_e = pos.pn_m - n0, pos.pe_m - e0
    worst = worst_est = 0.0
    for _ in range(round(8.0 * 400)):
        loop.step()
        n, e, _, _ = _truth(loop)
        worst = max(worst, math.hypot(n - n0, e - e0))
        worst_est = max(worst_est, math.hypot(pos.pn_m - off_n - n, pos.pe_m - off_e - e))
    assert pos.refused_fixes - refused0 >= 15  # ~20 glitched fixes
    assert pos.pos_ok and loop.mode() == nm.LOITER
    assert worst < 0.8, worst
    assert worst_est < 0.6, worst_est  # the 10 m jump never reached the estimate


def test_a_long_glitch_is_believed_after_a_while() -> None:
    """GPS that stays 8 m off is taken as right after 2.5 s (a reset, as an EKF does): the
    position is never lost, LOITER goes on where the GPS now says it is."""
    spec = GpsSpec(glitch_at_s=14.0, glitch_s=30.0, glitch_offset_ne_m=(8, 0))
    loop = _airborne(_loop(spec), mode=nm.LOITER)
    loop.run_for(10.0)
    assert loop.vehicle.pos.glitch_resets == 1 and loop.mode() == nm.LOITER


def test_loiter_sticks_fly_a_velocity_and_released_it_brakes_and_holds() -> None:
    loop = _airborne(_loop(), mode=nm.LOITER)
    loop.sticks(pitch=-0.5)  # forward: nose north (yaw 0)
    loop.run_for(4.0)
    _, _, vn, ve = _truth(loop)
    assert 2.2 < vn < 2.8 and abs(ve) < 0.3, (vn, ve)  # half of LOIT_SPEED 5 m/s
    loop.sticks(pitch=0.0)
    loop.run_for(4.0)
    n0, e0, vn, ve = _truth(loop)
    assert math.hypot(vn, ve) < 0.4  # stopped (gusts of GPS noise aside)
    loop.run_for(5.0)
    n1, e1, _, _ = _truth(loop)
    assert math.hypot(n1 - n0, e1 - e0) < 0.5


def test_poshold_sticks_lean_it_released_it_brakes() -> None:
    loop = _airborne(_loop(), mode=nm.POSHOLD)
    loop.sticks(roll=0.3)
    loop.run_for(2.0)
    assert loop.vehicle.roll_target_deg == pytest.approx(0.3 * 30.0)  # ANGLE_MAX: a lean
    _, _, _, ve = _truth(loop)
    assert ve > 1.5
    loop.sticks(roll=0.0)
    loop.run_for(5.0)
    speeds = []
    for _ in range(20):  # the mean over 2 s: a hold on GPS wanders ±0.3 m/s at times
        loop.run_for(0.1)
        _, _, vn, ve = _truth(loop)
        speeds.append(math.hypot(vn, ve))
    assert sum(speeds) / len(speeds) < 0.2, speeds


def test_brake_stops_a_fast_vehicle_quickly() -> None:
    loop = _airborne(_loop())
    n0, e0, _ = loop.position()
    loop.goto(n0 + 100.0, e0, 10.0)
    loop.run_for(6.0)
    _, _, vn, _ = _truth(loop)
    assert vn > 4.5
    loop.set_mode(nm.BRAKE)
    start, _, _, _ = _truth(loop)
    loop.run_until(lambda: abs(_truth(loop)[2]) < 0.1, 5.0, "a stop")
    stop, _, _, _ = _truth(loop)
    assert stop - start < 5.0  # v²/2a = 1.7 m at BRAKE_ACCEL plus the lean-in


def test_guided_velocity_lasts_three_seconds() -> None:
    loop = _airborne(_loop())
    ok, _ = loop.vehicle.guided_velocity(0.0, 2.0, 0.0)
    assert ok
    loop.run_for(2.5)
    assert 1.7 < _truth(loop)[3] < 2.3
    loop.run_for(4.0)  # no repeat: stopped after 3 s
    assert abs(_truth(loop)[3]) < 0.2


def test_guided_refuses_bad_targets_and_keeps_flying_what_it_had() -> None:
    loop = _airborne(_loop())
    v = loop.vehicle
    n0, e0, _ = loop.position()
    loop.goto(n0 + 20.0, e0, 10.0)
    loop.run_for(1.0)
    g = v.modes[nm.GUIDED]
    end = v.nav.track.end
    for call, reason in (
        (lambda: v.guided_goto(math.nan, 0.0, 10.0), "target not finite"),
        (lambda: v.guided_goto(1e6, 0.0, 10.0), "km from home"),
        (lambda: v.guided_velocity(0.0, math.inf, 0.0), "finite values"),
        (lambda: v.guided_velocity(50.0, 0.0, 0.0), "within ±20"),
        (lambda: v.guided_takeoff(5.0), "already flying"),
        (lambda: v.set_speed(-3.0), "not in 0.2..20"),
    ):
        ok, text = call()
        assert not ok and reason in text, text
        assert text in _texts(loop) or any(e.text == text for e in v.events)
    assert g.state == nm.G_GOTO and v.nav.track.end == end  # the leg it was flying
    loop.run_until(lambda: abs(loop.position()[0] - n0 - 20.0) < 0.3, 20.0, "the leg's end")


def test_guided_commands_outside_guided_or_on_the_ground_are_refused() -> None:
    loop = _loop()
    loop.run_until(loop.position_ready, 10.0, "a position")
    v = loop.vehicle
    ok, text = v.guided_takeoff(10.0)
    assert not ok and "mode STABILIZE is not GUIDED" in text
    loop.set_mode(nm.GUIDED)
    ok, text = v.guided_takeoff(10.0)
    assert not ok and "not armed" in text
    loop.arm()
    ok, text = v.guided_goto(10.0, 0.0, 5.0)
    assert not ok and "on the ground (take off first)" in text
    for alt in (math.nan, 0.0, 5000.0):
        assert not v.guided_takeoff(alt)[0]
    with pytest.raises(ScenarioError):
        loop.goto(10.0, 0.0, 5.0)


def test_rc_loss_in_loiter_returns_home_and_lands() -> None:
    loop = _airborne(_loop(), mode=nm.LOITER)
    n0, e0, _ = loop.position()
    loop.set_mode(nm.GUIDED)
    loop.goto(n0 + 15.0, e0, 10.0)
    loop.run_for(6.0)
    loop.set_mode(nm.LOITER)
    loop.pilot.present = False  # the transmitter is gone
    loop.run_until(lambda: loop.mode() == nm.RTL, 10.0, "RTL on RC loss")
    assert "LOITER: RC lost, switching to RTL" in _texts(loop)
    loop.run_until(lambda: not loop.armed(), 90.0, "the landing at home")
    n, e, _, _ = _truth(loop)
    assert math.hypot(n, e) < 1.0


def test_rtl_climbs_to_rtl_alt_first() -> None:
    loop = _airborne(_loop(RTL_ALT=2000.0), alt_m=5.0)
    loop.set_mode(nm.RTL)
    top = 0.0
    for _ in range(round(20.0 * 400)):
        loop.step()
        top = max(top, loop.true_alt_m())
    assert 19.5 < top < 20.4


def test_land_and_rtl_and_brake_are_not_armable() -> None:
    loop = _loop()
    loop.run_until(loop.position_ready, 10.0, "a position")
    v = loop.vehicle
    for mode in (nm.LAND, nm.RTL, nm.BRAKE):
        assert v.set_mode(mode)[0]
        assert not v.arm().ok
    v.set_mode(nm.LOITER)
    loop.run_until(v.prearm_ok, 10.0, "pre-arm")
    assert v.arm().ok  # LOITER is


def test_the_throttle_check_follows_the_modes_stick() -> None:
    """ArduCopter's rule: too high is above idle where the stick is the throttle, above the
    dead band (it would climb) where the stick is a climb rate."""
    loop = _loop()
    loop.run_until(loop.position_ready, 10.0, "a position")
    v = loop.vehicle

    def too_high(throttle: float) -> bool:
        loop.sticks(throttle=throttle)
        loop.run_for(0.1)
        return any("Throttle too high" in f.message for f in v.prearm_failures())

    assert too_high(0.5) and not too_high(0.0)  # STABILIZE
    loop.set_mode(nm.LOITER)
    assert not too_high(0.5) and not too_high(0.0) and too_high(0.7)


def test_an_arm_command_in_guided_skips_the_throttle_check_the_sticks_do_not() -> None:
    """ArduCopter's arm_checks: a GCS's or script's arm (MAV_CMD_COMPONENT_ARM_DISARM, here
    through the service's command handler) in GUIDED is not refused for the throttle stick; in
    the pilot-flown modes it is, and so is any arm not by command."""
    from autopilot.service import scheduler as sch
    from autopilot.service.command_server import ACCEPTED, FAILED, CommandServer

    loop = _loop()
    loop.run_until(loop.position_ready, 10.0, "a position")
    v = loop.vehicle
    cs = CommandServer(v, sch.Scheduler(), lambda msgid: None, lambda: True, lambda c, p: None)
    arm_command = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]  # param1 1: arm, no force
    loop.sticks(throttle=0.9)  # far above the dead band
    loop.run_for(0.1)
    for mode in (nm.LOITER, nm.GUIDED):
        loop.set_mode(mode)
        assert not v.arm().ok  # not by command: checked
    loop.set_mode(nm.LOITER)
    assert cs.handle((255, 190), 400, arm_command)[0] == FAILED and not v.armed
    assert any("Throttle too high" in e.text for e in v.pop_events())
    loop.set_mode(nm.GUIDED)
    assert [f.text for f in v.prearm_failures(by_command=True)] == []
    assert cs.handle((255, 190), 400, arm_command)[0] == ACCEPTED and v.armed


def test_a_critical_battery_lands_now_even_in_rtl() -> None:
    from autopilot.failsafe import Failsafe
    from autopilot.failsafe_actions import respond

    loop = _airborne(_loop())
    v = loop.vehicle
    loop.set_mode(nm.RTL)
    assert v._position_failsafe(int(Failsafe.RC)) == 0 and v.mode == nm.RTL  # RTL carries on
    assert respond(v, int(Failsafe.BATTERY_CRITICAL)) == "LAND" and v.mode == nm.LAND
    assert respond(v, int(Failsafe.GCS)) == "LAND" and v.mode == nm.LAND  # RTL never lifts it
    loop.sim.battery_fault(v._battery_v - 12.0)
    loop.run_until(lambda: "Failsafe: battery critical: LAND" in _texts(loop), 5.0, "the text")


def test_the_estimate_follows_the_truth_along_a_leg() -> None:
    """50 m at 5 m/s: the estimate against the sim's truth (the GPS's own walk removed as the
    offset at the start of the leg) stays within 0.3 m RMS, the velocity within 0.15 m/s."""
    loop = _airborne(_loop())
    pos = loop.vehicle.pos
    n0, e0, _, _ = _truth(loop)
    off_n, off_e = pos.pn_m - n0, pos.pe_m - e0
    loop.goto(pos.pn_m + 50.0, pos.pe_m, 10.0)
    err2 = vel2 = 0.0
    n_samples = 0
    for k in range(round(15.0 * 400)):
        loop.step()
        if k % 20 == 0:
            s = loop.sim.truth()
            err2 += (pos.pn_m - off_n - s.x_m) ** 2 + (pos.pe_m - off_e - s.y_m) ** 2
            vel2 += (pos.vn_mps - s.vn_mps) ** 2 + (pos.ve_mps - s.ve_mps) ** 2
            n_samples += 1
    assert math.sqrt(err2 / n_samples) < 0.3 and math.sqrt(vel2 / n_samples) < 0.15
