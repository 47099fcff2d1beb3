"""Vehicle.step on synthetic sensor data: arming, pre-arm checks, modes, failsafes, bad input."""

import math

import pytest

from autopilot.arming import PreArm
from autopilot.modes import ACRO, ALT_HOLD, STABILIZE
from autopilot.types import PilotInput
from autopilot.vehicle import Vehicle
from protocol.hil import SensorFrame

DT_US = 2500


class Bench:
    """A vehicle resting level on a bench, fed still sensor data at 400 Hz."""

    def __init__(self, **params: float) -> None:
        self.v = Vehicle()
        for k, val in params.items():
            assert self.v.params.set(k, val).ok
        self.t_us = 0
        self.frame = SensorFrame(battery_voltage_v=16.4)
        self.pilot = PilotInput(throttle=0.0, present=True)
        self.out = None

    def run(self, seconds: float) -> None:
        for _ in range(round(seconds * 1e6 / DT_US)):
            self.step()

    def step(self) -> None:
        self.t_us += DT_US
        self.frame.time_us = self.t_us
        self.pilot.time_us = self.t_us
        self.out = self.v.step(self.frame, self.pilot, self.t_us)

    def texts(self) -> list[str]:
        return [e.text for e in self.v.pop_events()]


def test_boots_disarmed_in_stabilize_with_motors_at_min():
    b = Bench()
    b.run(0.1)
    assert b.v.mode == STABILIZE and not b.v.armed
    assert b.out.motor_pwm_us == (1100.0, 1100.0, 1100.0, 1100.0)


def test_stick_combo_arms_after_two_seconds_of_vehicle_clock():
    b = Bench()
    b.run(1.0)  # calibrate
    b.pilot.yaw = 1.0
    b.run(1.9)
    assert not b.v.armed
    b.run(0.2)
    assert b.v.armed
    assert "Arming motors" in b.texts()


def test_spin_up_delay_then_idle():
    b = Bench()
    b.run(1.0)
    assert b.v.arm().ok
    b.step()
    assert b.out.motor_pwm_us == (1100.0,) * 4  # still stopped during ARMING_DELAY_S
    b.run(1.1)
    idle = b.v.mixer.pwm_spin_arm_us
    assert b.out.motor_pwm_us == (idle,) * 4 and idle > 1100.0


def test_disarm_combo_and_auto_disarm():
    b = Bench()
    b.run(1.0)
    b.v.arm()
    b.run(2.0)
    b.pilot.yaw = -1.0
    b.run(2.1)
    assert not b.v.armed
    b.pilot.yaw = 0.0
    b.v.arm()
    b.run(9.0)
    assert b.v.armed
    b.run(3.0)  # 10 s landed with the throttle low (after the 1 s spin-up delay)
    assert not b.v.armed
    assert any("auto-disarm" in t for t in b.texts())


def test_prearm_refusals_have_codes_and_texts():
    b = Bench()
    b.step()
    res = b.v.arm()
    assert not res.ok
    assert PreArm.SENSORS in {f.code for f in res.reasons}  # still calibrating
    b.run(1.0)
    b.pilot.throttle = 0.6
    b.step()
    res = b.v.arm()
    assert not res.ok and {f.code for f in res.reasons} == {PreArm.THROTTLE}
    assert any(t.startswith("PreArm: Throttle") for t in b.texts())
    assert b.v.arm(force=True).ok  # forcing skips the checks


def test_prearm_tilt_battery_and_mask():
    b = Bench()
    b.frame.accel_y_mps2 = -9.80665 * math.sin(math.radians(40))
    b.frame.accel_z_mps2 = -9.80665 * math.cos(math.radians(40))
    b.frame.battery_voltage_v = 13.0
    b.run(1.5)
    codes = {f.code for f in b.v.prearm_failures()}
    assert {PreArm.ATTITUDE, PreArm.BATTERY} <= codes
    b.v.params.set("ARMING_CHECK", 0)
    assert b.v.prearm_ok()


def test_no_pilot_input_refuses_arming_when_rc_failsafe_on():
    b = Bench()
    b.pilot.present = False
    b.run(1.0)
    assert PreArm.RC in {f.code for f in b.v.prearm_failures()}


def test_modes_by_command_and_by_ch5():
    b = Bench()
    b.run(0.5)
    assert b.v.set_mode(ACRO)[0] and b.v.mode == ACRO
    ok, text = b.v.set_mode(6)  # RTL: not implemented yet
    assert not ok and "RTL" in text and b.v.mode == ACRO
    b.pilot.mode_pwm_us = 1300  # FLTMODE2 = ALT_HOLD
    b.step()
    assert b.v.mode == ALT_HOLD
    b.pilot.mode_pwm_us = 1100  # FLTMODE1 = STABILIZE
    b.step()
    assert b.v.mode == STABILIZE


@pytest.mark.parametrize("field", ["gyro_x_rps", "accel_z_mps2", "pressure_alt_m"])
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_garbage_sensors_never_reach_the_motors(field, bad):
    b = Bench()
    b.run(1.0)
    b.v.arm()
    b.pilot.throttle = 0.6
    b.run(1.5)  # spinning, in the air as far as the core knows
    setattr(b.frame, field, bad)
    for _ in range(400):
        b.step()
        assert all(math.isfinite(p) and 1100.0 <= p <= 1900.0 for p in b.out.motor_pwm_us)
    assert b.v.est.rejected_samples >= 400
    assert not b.v.est.healthy


def test_garbage_sticks_are_ignored_and_counted():
    b = Bench()
    b.run(1.0)
    b.pilot.throttle = math.nan
    b.pilot.yaw = 1.0
    b.run(0.1)
    assert b.v.rejected_pilot_inputs > 0
    assert b.v.stick_throttle == 0.0 and not b.v.armed


def test_param_set_takes_effect_next_step():
    b = Bench()
    assert b.v.params.set("RAT_RLL_P", 0.77).ok
    assert b.v.att.rate_roll.kp == 0.77
    assert not b.v.params.set("RAT_RLL_P", math.nan).ok
    assert b.v.att.rate_roll.kp == 0.77


def test_rc_loss_on_the_ground_disarms():
    b = Bench()
    b.run(1.0)
    b.v.arm()
    b.run(1.5)
    b.pilot.present = True
    b.pilot.time_us = b.t_us
    # Stop refreshing the pilot input: freeze its timestamp.
    t_frozen = b.t_us
    for _ in range(round(3.5e6 / DT_US)):  # FS_RC_TIMEOUT (3 s) and a margin
        b.t_us += DT_US
        b.frame.time_us = b.t_us
        b.out = b.v.step(b.frame, b.pilot, b.t_us)
        b.pilot.time_us = t_frozen
    assert not b.v.armed
    assert any("RC lost" in t for t in b.texts())
