"""NaN and inf never reach a motor, in closed loop.

A hovering vehicle (ALT_HOLD, 2 m) is fed corrupted sensor frames — gyro, accel or baro fields
replaced by NaN/±inf/absurd values — for a short burst (under the estimator's health timeout)
and for a long one (the sensor failsafe trips): every motor PWM stays finite and inside
``MOT_PWM_MIN..MAX`` at every step, and once the data is clean again the vehicle recovers.
NaN parameters are refused with the old value kept; NaN motor commands into the simulator are
counted and go no further.
"""

from __future__ import annotations

import math

import pytest

from autopilot.failsafe import Failsafe
from autopilot.params import make_registry, write_parm
from autopilot.types import PilotInput
from quadpilot import cli
from sim.scenarios.runner import ClosedLoop, ScenarioConfig, ScenarioError
from sim.world import SimConfig, Simulation, hover_command

PWM_MIN, PWM_MAX = 1100.0, 1900.0
RATE_HZ = 400
HOVER_ALT_M = 2.0

GROUPS = {
    "gyro": ("gyro_x_rps", "gyro_y_rps", "gyro_z_rps"),
    "gyro_z": ("gyro_z_rps",),
    "accel": ("accel_x_mps2", "accel_y_mps2", "accel_z_mps2"),
    "accel_x": ("accel_x_mps2",),
    "baro": ("pressure_alt_m", "abs_pressure_hpa"),
    "baro_alt": ("pressure_alt_m",),
}
BAD = {"nan": math.nan, "inf": math.inf, "-inf": -math.inf, "huge": 1e300}
# short: shorter than the estimator's 0.2 s health timeout; long: the sensor failsafe trips
BURSTS = {"short": 0.1, "long": 1.0}


def _hovering(seed: int = 0) -> ClosedLoop:
    loop = ClosedLoop(ScenarioConfig(seed=seed))
    loop.arm()
    loop.takeoff(HOVER_ALT_M)
    assert loop.vehicle.armed and loop.vehicle.est.healthy
    return loop


def _check_pwm(loop: ClosedLoop, when: str) -> None:
    pwm = loop.vehicle.outputs.motor_pwm_us
    assert len(pwm) == 4
    for i, p in enumerate(pwm):
        assert math.isfinite(p), f"{when}: M{i + 1} = {p}"
        assert PWM_MIN <= p <= PWM_MAX, f"{when}: M{i + 1} = {p}"


@pytest.mark.parametrize("burst", BURSTS)
@pytest.mark.parametrize("bad", BAD)
@pytest.mark.parametrize("group", GROUPS)
def test_corrupt_sensor_frames_never_reach_the_motors(group: str, bad: str, burst: str) -> None:
    loop = _hovering()
    v = loop.vehicle
    alt0 = loop.true_alt_m()
    rejected0 = v.est.rejected_samples
    n = round(BURSTS[burst] * RATE_HZ)
    unhealthy_seen = False
    for i in range(n):
        for name in GROUPS[group]:
            setattr(loop.frame, name, BAD[bad])
        loop.step()
        _check_pwm(loop, f"corrupt step {i}")
        unhealthy_seen |= not v.est.healthy
        assert all(math.isfinite(x) for x in (v.est.roll_rad, v.est.pitch_rad, v.est.alt_m))
    assert v.est.rejected_samples - rejected0 == n, "every corrupt frame must be refused"
    assert v.armed, "a burst of bad data in the air must not stop the motors"
    if burst == "long":
        assert unhealthy_seen, "1 s without a usable sample must trip the sensor failsafe"
        assert v.failsafe.active & Failsafe.SENSORS
    else:
        assert not unhealthy_seen, "0.1 s of bad data is within the health timeout"
    # clean data again: the vehicle recovers its height hold
    for i in range(round(4.0 * RATE_HZ)):
        loop.step()
        _check_pwm(loop, f"recovery step {i}")
    assert v.est.healthy
    assert not v.failsafe.active & Failsafe.SENSORS
    assert v.armed
    assert abs(loop.true_alt_m() - alt0) < 1.0, (
        f"{alt0:.2f} m before, {loop.true_alt_m():.2f} after"
    )
    t = loop.sim.truth()
    assert max(abs(t.roll_rad), abs(t.pitch_rad)) < math.radians(5.0)


def test_corrupt_frames_on_the_ground_do_not_spin_the_motors() -> None:
    loop = ClosedLoop(ScenarioConfig(seed=0))
    for i in range(round(1.0 * RATE_HZ)):
        loop.frame.gyro_x_rps = math.nan
        loop.frame.accel_z_mps2 = math.inf
        loop.step()
        _check_pwm(loop, f"step {i}")
        assert loop.vehicle.outputs.motor_pwm_us == (PWM_MIN,) * 4
    assert not loop.vehicle.est.healthy
    assert not loop.vehicle.arm().ok, "no arming without valid sensor data"
    assert not loop.vehicle.arm(force=True).ok, "not even a forced one"


def test_nan_pilot_sticks_are_ignored_in_flight() -> None:
    loop = _hovering()
    v = loop.vehicle
    alt0 = loop.true_alt_m()
    rejected0 = v.rejected_pilot_inputs
    for i in range(round(0.5 * RATE_HZ)):
        loop.pilot = PilotInput(math.nan, math.inf, -math.inf, math.nan, 0, loop.sim.time_us, True)
        loop.step()
        _check_pwm(loop, f"step {i}")
    assert v.rejected_pilot_inputs - rejected0 == round(0.5 * RATE_HZ)
    assert v.armed
    assert abs(loop.true_alt_m() - alt0) < 0.5
    t = loop.sim.truth()
    assert max(abs(t.roll_rad), abs(t.pitch_rad)) < math.radians(5.0)


# --- parameters -------------------------------------------------------------------------------


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_registry_refuses_non_finite_values_keeping_the_old_one(value: float) -> None:
    reg = make_registry()
    old = reg["RAT_RLL_P"]
    r = reg.set("RAT_RLL_P", value)
    assert not r.ok
    assert r.value == old and reg["RAT_RLL_P"] == old
    assert "RAT_RLL_P" in r.reason
    errors = reg.set_many({"RAT_RLL_P": value, "ANG_RLL_P": 5.0})
    assert len(errors) == 1 and "RAT_RLL_P" in errors[0]
    assert reg["RAT_RLL_P"] == old and reg["ANG_RLL_P"] == 5.0  # the good one is applied


def test_nan_parameter_set_in_flight_changes_nothing() -> None:
    loop = _hovering()
    v = loop.vehicle
    kp = v.att.rate_roll.kp
    for name in ("RAT_RLL_P", "ANG_PIT_P", "MOT_PWM_MAX", "ALT_POS_P"):
        old = v.params[name]
        assert not v.params.set(name, math.nan).ok
        assert v.params[name] == old
    assert v.att.rate_roll.kp == kp
    for i in range(round(1.0 * RATE_HZ)):
        loop.step()
        _check_pwm(loop, f"step {i}")
    assert v.armed and abs(loop.true_alt_m() - HOVER_ALT_M) < 0.5


def test_nan_parameter_in_a_parm_file_is_refused(tmp_path) -> None:
    path = tmp_path / "bad.parm"
    path.write_text("RAT_RLL_P nan\nRAT_PIT_P inf\nANG_RLL_P 5\n", encoding="ascii")
    reg = make_registry()
    old_r, old_p = reg["RAT_RLL_P"], reg["RAT_PIT_P"]
    errors = reg.load_parm(path)
    assert len(errors) == 2 and any("RAT_RLL_P" in e for e in errors)
    assert reg["RAT_RLL_P"] == old_r and reg["RAT_PIT_P"] == old_p
    assert reg["ANG_RLL_P"] == 5.0
    # and a good file still round-trips
    write_parm(tmp_path / "good.parm", {"RAT_RLL_P": 2.5})
    assert not reg.load_parm(tmp_path / "good.parm") and reg["RAT_RLL_P"] == 2.5


def test_nan_scenario_param_is_refused_before_flying() -> None:
    with pytest.raises(ScenarioError, match="RAT_RLL_P"):
        ClosedLoop(ScenarioConfig(params={"RAT_RLL_P": math.nan}))


@pytest.mark.parametrize("text", ["RAT_RLL_P=nan", "RAT_RLL_P=inf", "rat_rll_p=-inf"])
def test_cli_param_nan_exits_2_with_the_reason(text: str, capsys) -> None:
    assert cli.main(["scenario", "hover", "--param", text]) == 2
    err = capsys.readouterr().err
    assert "RAT_RLL_P" in err and ("NaN" in err or "infinite" in err), err


# --- the simulator's motor inputs -------------------------------------------------------------


def _airborne_sim() -> tuple[Simulation, float]:
    cfg = SimConfig(noise=False, initial_position_ned_m=(0.0, 0.0, -30.0))
    sim = Simulation(cfg)
    u = hover_command(cfg)
    for _ in range(200):
        sim.step([u] * 4)
    return sim, u


def _truth_finite(sim: Simulation) -> bool:
    t = sim.truth()
    values = [t.x_m, t.y_m, t.z_m, t.vn_mps, t.ve_mps, t.vd_mps, t.qw, t.qx, t.qy, t.qz]
    values += [t.p_rps, t.q_rps, t.r_rps, *t.motor_rpm, t.battery_voltage_v]
    return all(math.isfinite(x) for x in values)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("which", [(0,), (2,), (0, 1, 2, 3)], ids=["M1", "M3", "all"])
def test_non_finite_motor_commands_are_counted_and_stop_there(
    bad: float, which: tuple[int, ...]
) -> None:
    sim, u = _airborne_sim()
    assert sim.rejected_commands == 0
    cmd = [bad if i in which else u for i in range(4)]
    for k in range(1, 41):
        frame = sim.step(cmd)
        assert sim.rejected_commands == k * len(which)
        sensors = [getattr(frame, f) for f in frame.__slots__ if f != "fields_updated"]
        assert all(math.isfinite(x) for x in sensors), frame
        assert _truth_finite(sim)
    # good commands again: nothing more is counted, the state stays finite
    n = sim.rejected_commands
    for _ in range(40):
        sim.step([u] * 4)
    assert sim.rejected_commands == n
    assert _truth_finite(sim)


def test_nan_motor_command_from_the_loop_is_impossible() -> None:
    """The loop hands the sim (pwm − 1100)/800: with the vehicle's outputs always finite and
    in range, the sim never sees a rejected command in a whole corrupted flight."""
    loop = _hovering()
    for _ in range(round(0.5 * RATE_HZ)):
        loop.frame.gyro_y_rps = math.nan
        loop.frame.pressure_alt_m = math.inf
        loop.step()
    for _ in range(round(1.0 * RATE_HZ)):
        loop.step()
    assert loop.sim.rejected_commands == 0
