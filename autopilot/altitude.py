"""Height hold (the paper's Hold-Z, extended so that ALT_HOLD really holds).

The paper's height P (m of error → m/s of climb-rate target, Table 6: 0.65) feeds a climb-rate
PID (m/s error → µs of throttle) on top of the hover throttle. The hover throttle starts at
``MOT_THST_HOVER`` and is learned in flight, as ArduCopter does: while the vehicle is steady, what
the climb integrator has learned moves slowly into it. The output is compensated for tilt
(1 / cos roll · cos pitch).
"""

from __future__ import annotations

from collections.abc import Mapping

from autopilot.params import ParamDecl
from autopilot.pid import PID

PARAMS = (
    ParamDecl("ALT_POS_P", 2.0, 0.0, 10.0, "1/s", "height P: m/s of climb target per m of error"),
    ParamDecl("ALT_VEL_P", 200.0, 0.0, 500.0, "us/(m/s)", "climb-rate P: µs of throttle per m/s"),
    ParamDecl("ALT_VEL_I", 200.0, 0.0, 500.0, "us/m", "climb-rate I: µs of throttle per m"),
    ParamDecl("ALT_VEL_D", 0.0, 0.0, 100.0, "us/(m/s2)", "climb-rate D: µs per m/s²"),
    ParamDecl("ALT_VEL_IMAX", 250.0, 0.0, 800.0, "us", "climb-rate integrator limit"),
    ParamDecl("ALT_VEL_MAX", 2.5, 0.1, 10.0, "m/s", "max climb/descent rate from the height P"),
    ParamDecl("MOT_THST_HOVER", 0.44, 0.1, 0.8, "", "hover throttle (0..1), learned in flight"),
    ParamDecl(
        "MOT_HOVER_LEARN", 1, 0, 1, "", "learn the hover throttle in flight (0 off, 1 on)", True
    ),
)

HOVER_LEARN_TC_S = 2.0
TILT_COS_MIN = 0.5


class AltitudeController:
    """Altitude target (m, up) and climb feed-forward → throttle PWM (µs)."""

    __slots__ = (
        "climb_target_mps",
        "hover_learn",
        "hover_us",
        "pos_p",
        "pwm_max_us",
        "pwm_min_us",
        "vel",
        "vel_max_mps",
    )

    def __init__(self) -> None:
        self.vel = PID("ALT_VEL")
        self.pos_p = 1.0
        self.vel_max_mps = 2.5
        self.hover_us = 1450.0
        self.hover_learn = True
        self.pwm_min_us = 1100.0
        self.pwm_max_us = 1900.0
        self.climb_target_mps = 0.0

    def configure(self, v: Mapping[str, float]) -> None:
        self.pos_p = v["ALT_POS_P"]
        self.vel.kp = v["ALT_VEL_P"]
        self.vel.ki = v["ALT_VEL_I"]
        self.vel.kd = v["ALT_VEL_D"]
        self.vel.i_max = v["ALT_VEL_IMAX"]
        self.vel.set_d_cutoff(5.0)
        self.vel_max_mps = v["ALT_VEL_MAX"]
        self.pwm_min_us = v["MOT_PWM_MIN"]
        self.pwm_max_us = v["MOT_PWM_MAX"]
        self.vel.out_max = self.pwm_max_us - self.pwm_min_us
        self.hover_learn = bool(v["MOT_HOVER_LEARN"])
        self.set_hover_throttle(v["MOT_THST_HOVER"])

    def set_hover_throttle(self, hover: float) -> None:
        """Hover throttle as a 0..1 fraction of the PWM range."""
        self.hover_us = self.pwm_min_us + hover * (self.pwm_max_us - self.pwm_min_us)

    @property
    def hover_throttle(self) -> float:
        return (self.hover_us - self.pwm_min_us) / (self.pwm_max_us - self.pwm_min_us)

    def reset(self) -> None:
        self.vel.reset()
        self.climb_target_mps = 0.0

    def update(
        self,
        alt_target_m: float,
        climb_ff_mps: float,
        alt_m: float,
        climb_mps: float,
        tilt_cos: float,
        dt_s: float,
        limit_low: bool,
        limit_high: bool,
        accel_ff_mps2: float = 0.0,
    ) -> float:
        """One step of height hold; returns the throttle PWM in µs (before the mixer)."""
        vt = self.pos_p * (alt_target_m - alt_m) + climb_ff_mps
        vmax = self.vel_max_mps
        vt = vmax if vt > vmax else -vmax if vt < -vmax else vt
        self.climb_target_mps = vt
        # Positive climb error wants more throttle: limit flags map directly.
        out = self.vel.update(vt - climb_mps, climb_mps, dt_s, 0.0, limit_high, limit_low)
        if tilt_cos < TILT_COS_MIN:
            tilt_cos = TILT_COS_MIN
        # Acceleration feed-forward: thrust ∝ throttle² near hover, so Δthr/thr = a / 2g.
        hover = self.hover_us - self.pwm_min_us
        out += hover * accel_ff_mps2 * (0.5 / 9.80665)
        thr = self.pwm_min_us + (hover + out) / tilt_cos
        if self.hover_learn and -0.3 < climb_mps < 0.3 and -0.3 < vt < 0.3:
            # Move what the integrator has learned into the hover estimate (no double count).
            moved = self.vel.integrator * (dt_s / HOVER_LEARN_TC_S)
            self.vel.integrator -= moved
            self.hover_us += moved
        return thr
