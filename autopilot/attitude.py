"""Cascade attitude control (paper Fig. 15–18): per axis, angle P → rate PID.

The outer P turns an angle error (deg) into a rate setpoint (deg/s) clamped to a maximum rate;
the inner PID, fed back by the gyro in deg/s, turns the rate error into µs of PWM differential
for the mixer. At the target angle the outer output is zero, so no rotation is commanded. The
mixer's limit flags come back into the rate integrators (anti-windup).
"""

from __future__ import annotations

from collections.abc import Mapping

from autopilot.mixer import Mixer
from autopilot.params import ParamDecl
from autopilot.pid import PID


def _rate_params(axis: str, p: float, i: float, d: float, imax: float, fltd: float) -> tuple:
    name = {"RLL": "roll", "PIT": "pitch", "YAW": "yaw"}[axis]
    return (
        ParamDecl(f"RAT_{axis}_P", p, 0.0, 20.0, "us/(deg/s)", f"{name} rate P: µs per deg/s"),
        ParamDecl(f"RAT_{axis}_I", i, 0.0, 50.0, "us/deg", f"{name} rate I: µs per deg/s·s"),
        ParamDecl(
            f"RAT_{axis}_D", d, 0.0, 2.0, "us/(deg/s2)", f"{name} rate D on gyro: µs per deg/s²"
        ),
        ParamDecl(f"RAT_{axis}_FF", 0.0, 0.0, 5.0, "us/(deg/s)", f"{name} rate feed-forward"),
        ParamDecl(f"RAT_{axis}_IMAX", imax, 0.0, 500.0, "us", f"{name} rate integrator limit"),
        ParamDecl(
            f"RAT_{axis}_FLTD", fltd, 0.0, 200.0, "Hz", f"{name} rate D low-pass cut-off (0 off)"
        ),
    )


PARAMS = (
    ParamDecl("ANG_RLL_P", 18.0, 0.0, 40.0, "1/s", "roll angle P: deg/s of rate target per deg"),
    ParamDecl("ANG_PIT_P", 18.0, 0.0, 40.0, "1/s", "pitch angle P: deg/s of rate target per deg"),
    ParamDecl("ANG_YAW_P", 8.0, 0.0, 40.0, "1/s", "yaw angle P: deg/s of rate target per deg"),
    ParamDecl("ANG_RP_RATE_MAX", 360.0, 10.0, 1080.0, "deg/s", "max roll/pitch rate from angle P"),
    ParamDecl("ANG_Y_RATE_MAX", 120.0, 10.0, 720.0, "deg/s", "max yaw rate from the yaw angle P"),
    ParamDecl("RAT_RP_OUT_MAX", 400.0, 50.0, 800.0, "us", "roll/pitch rate PID output limit"),
    ParamDecl("RAT_Y_OUT_MAX", 250.0, 20.0, 800.0, "us", "yaw rate PID output limit"),
    *_rate_params("RLL", 3.0, 2.0, 0.04, 100.0, 40.0),
    *_rate_params("PIT", 3.0, 2.0, 0.04, 100.0, 40.0),
    *_rate_params("YAW", 10.0, 3.0, 0.0, 100.0, 20.0),
)


class AttitudeController:
    """Seven-loop cascade minus height: three angle P and three rate PID controllers.

    Angles and rates are in degrees and deg/s here (the paper's units); outputs in µs.
    """

    __slots__ = (
        "ang_pitch",
        "ang_roll",
        "ang_yaw",
        "out_pitch_us",
        "out_roll_us",
        "out_yaw_us",
        "rate_pitch",
        "rate_roll",
        "rate_target_pitch_dps",
        "rate_target_roll_dps",
        "rate_target_yaw_dps",
        "rate_yaw",
    )

    def __init__(self) -> None:
        self.ang_roll = PID("ANG_RLL")
        self.ang_pitch = PID("ANG_PIT")
        self.ang_yaw = PID("ANG_YAW")
        self.rate_roll = PID("RAT_RLL")
        self.rate_pitch = PID("RAT_PIT")
        self.rate_yaw = PID("RAT_YAW")
        self.rate_target_roll_dps = 0.0
        self.rate_target_pitch_dps = 0.0
        self.rate_target_yaw_dps = 0.0
        self.out_roll_us = 0.0
        self.out_pitch_us = 0.0
        self.out_yaw_us = 0.0

    def configure(self, v: Mapping[str, float]) -> None:
        rp_max = v["ANG_RP_RATE_MAX"]
        for pid, axis, max_rate in (
            (self.ang_roll, "RLL", rp_max),
            (self.ang_pitch, "PIT", rp_max),
            (self.ang_yaw, "YAW", v["ANG_Y_RATE_MAX"]),
        ):
            pid.kp = v[f"ANG_{axis}_P"]
            pid.out_max = max_rate
        for pid, axis, out_max in (
            (self.rate_roll, "RLL", v["RAT_RP_OUT_MAX"]),
            (self.rate_pitch, "PIT", v["RAT_RP_OUT_MAX"]),
            (self.rate_yaw, "YAW", v["RAT_Y_OUT_MAX"]),
        ):
            pid.kp = v[f"RAT_{axis}_P"]
            pid.ki = v[f"RAT_{axis}_I"]
            pid.kd = v[f"RAT_{axis}_D"]
            pid.kff = v[f"RAT_{axis}_FF"]
            pid.i_max = v[f"RAT_{axis}_IMAX"]
            pid.out_max = out_max
            pid.set_d_cutoff(v[f"RAT_{axis}_FLTD"])

    def reset(self) -> None:
        for pid in (
            self.ang_roll,
            self.ang_pitch,
            self.ang_yaw,
            self.rate_roll,
            self.rate_pitch,
            self.rate_yaw,
        ):
            pid.reset()
        self.out_roll_us = self.out_pitch_us = self.out_yaw_us = 0.0

    def angle_to_rate(
        self,
        roll_error_deg: float,
        pitch_error_deg: float,
        yaw_error_deg: float,
        yaw_rate_ff_dps: float,
        dt_s: float,
    ) -> None:
        """Outer loops: angle errors (deg; yaw already wrapped) → rate targets (deg/s)."""
        self.rate_target_roll_dps = self.ang_roll.update(roll_error_deg, 0.0, dt_s)
        yaw_rate = self.ang_yaw.update(yaw_error_deg, 0.0, dt_s) + yaw_rate_ff_dps
        max_y = self.ang_yaw.out_max
        self.rate_target_yaw_dps = (
            max_y if yaw_rate > max_y else -max_y if yaw_rate < -max_y else yaw_rate
        )
        self.rate_target_pitch_dps = self.ang_pitch.update(pitch_error_deg, 0.0, dt_s)

    def rate_to_output(
        self, p_dps: float, q_dps: float, r_dps: float, dt_s: float, mixer: Mixer
    ) -> None:
        """Inner loops: rate targets vs gyro (deg/s) → µs of differential, anti-windup from mixer."""
        t = self.rate_target_roll_dps
        self.out_roll_us = self.rate_roll.update(
            t - p_dps, p_dps, dt_s, t, mixer.limit_roll_pos, mixer.limit_roll_neg
        )
        t = self.rate_target_pitch_dps
        self.out_pitch_us = self.rate_pitch.update(
            t - q_dps, q_dps, dt_s, t, mixer.limit_pitch_pos, mixer.limit_pitch_neg
        )
        t = self.rate_target_yaw_dps
        self.out_yaw_us = self.rate_yaw.update(
            t - r_dps, r_dps, dt_s, t, mixer.limit_yaw_pos, mixer.limit_yaw_neg
        )
