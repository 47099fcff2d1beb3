"""X-frame mixer (paper Eq. 29) with ArduCopter motor order and the saturation policy.

Motors (body FRD: x forward, y right): M1 front-right CCW, M2 rear-left CCW, M3 front-left CW,
M4 rear-right CW. ``pwm_i = throttle + roll·r_i + pitch·p_i + yaw·y_i`` in µs, where a positive
roll command rolls right (left motors faster), positive pitch raises the nose (front motors
faster) and positive yaw turns the nose right (the CCW pair faster: its reaction torque is +z).

The scanned Eq. 29 has doubtful signs; these follow from τ = r × F with thrust along −z and are
checked in the simulator (tests/test_signs.py).

Saturation policy: roll and pitch first (scaled down together if they alone exceed the range),
yaw gets the headroom left, throttle shifts last to fit everything inside
``[spin_min, MOT_PWM_MAX]``. The limit flags go back to the rate integrators.
"""

from __future__ import annotations

import math

from autopilot.params import ParamDecl

PARAMS = (
    ParamDecl("MOT_PWM_MIN", 1100, 900, 1500, "us", "ESC PWM when stopped (paper: 1.1 ms)", True),
    ParamDecl(
        "MOT_PWM_MAX", 1900, 1500, 2200, "us", "ESC PWM at full thrust (paper: 1.9 ms)", True
    ),
    ParamDecl("MOT_SPIN_ARM", 0.10, 0.0, 0.3, "", "Motor output when armed on the ground (0..1)"),
    ParamDecl("MOT_SPIN_MIN", 0.15, 0.0, 0.4, "", "Lowest motor output in flight (0..1)"),
)

# (roll, pitch, yaw) factors per motor, ArduCopter order M1..M4.
ROLL_FACTORS = (-1.0, 1.0, 1.0, -1.0)
PITCH_FACTORS = (1.0, -1.0, 1.0, -1.0)
YAW_FACTORS = (1.0, 1.0, -1.0, -1.0)


class Mixer:
    """Turns throttle and axis commands (µs) into four PWM outputs (µs) plus limit flags.

    After :meth:`mix`, the attributes ``limit_roll_pos`` … ``limit_thr_high`` say which way each
    command was cut, so the integrators do not wind up against a wall.
    """

    __slots__ = (
        "limit_pitch_neg",
        "limit_pitch_pos",
        "limit_roll_neg",
        "limit_roll_pos",
        "limit_thr_high",
        "limit_thr_low",
        "limit_yaw_neg",
        "limit_yaw_pos",
        "pwm_max_us",
        "pwm_min_us",
        "pwm_spin_arm_us",
        "pwm_spin_min_us",
        "throttle_out_us",
    )

    def __init__(self) -> None:
        self.pwm_min_us = 1100.0
        self.pwm_max_us = 1900.0
        self.pwm_spin_arm_us = 1180.0
        self.pwm_spin_min_us = 1220.0
        self.throttle_out_us = 1100.0
        self.clear_limits()

    def configure(self, values: dict[str, float]) -> None:
        lo = float(values["MOT_PWM_MIN"])
        hi = float(values["MOT_PWM_MAX"])
        self.pwm_min_us = lo
        self.pwm_max_us = hi
        self.pwm_spin_arm_us = lo + values["MOT_SPIN_ARM"] * (hi - lo)
        self.pwm_spin_min_us = lo + values["MOT_SPIN_MIN"] * (hi - lo)

    def clear_limits(self) -> None:
        self.limit_roll_pos = self.limit_roll_neg = False
        self.limit_pitch_pos = self.limit_pitch_neg = False
        self.limit_yaw_pos = self.limit_yaw_neg = False
        self.limit_thr_low = self.limit_thr_high = False

    def all_at(self, pwm_us: float) -> tuple[float, float, float, float]:
        """Every motor at one value (disarmed, spin-up, ground idle); limits set: no authority."""
        self.limit_roll_pos = self.limit_roll_neg = True
        self.limit_pitch_pos = self.limit_pitch_neg = True
        self.limit_yaw_pos = self.limit_yaw_neg = True
        self.limit_thr_low = True
        self.limit_thr_high = False
        self.throttle_out_us = pwm_us
        return (pwm_us, pwm_us, pwm_us, pwm_us)

    def mix(
        self, throttle_us: float, roll_us: float, pitch_us: float, yaw_us: float
    ) -> tuple[float, float, float, float]:
        """Mix in flight. ``throttle_us`` is absolute PWM; the axis commands are differentials."""
        lo = self.pwm_spin_min_us
        hi = self.pwm_max_us
        if not (
            math.isfinite(throttle_us)
            and math.isfinite(roll_us)
            and math.isfinite(pitch_us)
            and math.isfinite(yaw_us)
        ):
            # Never let garbage reach a motor: level, gentle, equal outputs.
            return self.all_at(lo)
        width = hi - lo
        # Roll and pitch first. Each motor's r_i·roll + p_i·pitch with r, p ∈ {±1}.
        a1 = -roll_us + pitch_us  # M1 front-right
        a2 = roll_us - pitch_us  # M2 rear-left
        a3 = roll_us + pitch_us  # M3 front-left
        a4 = -roll_us - pitch_us  # M4 rear-right
        spread = 2.0 * (abs(roll_us) + abs(pitch_us))  # max(a) − min(a)
        self.limit_roll_pos = self.limit_roll_neg = False
        self.limit_pitch_pos = self.limit_pitch_neg = False
        if spread > width:
            k = width / spread
            a1 *= k
            a2 *= k
            a3 *= k
            a4 *= k
            if roll_us > 0.0:
                self.limit_roll_pos = True
            elif roll_us < 0.0:
                self.limit_roll_neg = True
            if pitch_us > 0.0:
                self.limit_pitch_pos = True
            elif pitch_us < 0.0:
                self.limit_pitch_neg = True
            spread = width
        # Yaw gets the headroom left: CCW pair (M1, M2) +yaw, CW pair (M3, M4) −yaw.
        ccw_max = a1 if a1 > a2 else a2
        ccw_min = a2 if a1 > a2 else a1
        cw_max = a3 if a3 > a4 else a4
        cw_min = a4 if a3 > a4 else a3
        self.limit_yaw_pos = self.limit_yaw_neg = False
        if yaw_us > 0.0:
            room = 0.5 * (width - (ccw_max - cw_min))
            if room < 0.0:
                room = 0.0
            if yaw_us > room:
                yaw_us = room
                self.limit_yaw_pos = True
        elif yaw_us < 0.0:
            room = 0.5 * (width - (cw_max - ccw_min))
            if room < 0.0:
                room = 0.0
            if -yaw_us > room:
                yaw_us = -room
                self.limit_yaw_neg = True
        a1 += yaw_us
        a2 += yaw_us
        a3 -= yaw_us
        a4 -= yaw_us
        # Throttle shifts last so that every motor fits in [lo, hi].
        a_max = max(a1, a2, a3, a4)
        a_min = min(a1, a2, a3, a4)
        t_lo = lo - a_min
        t_hi = hi - a_max
        self.limit_thr_low = self.limit_thr_high = False
        thr = throttle_us
        if thr < t_lo:
            thr = t_lo
            self.limit_thr_low = True
        if thr > t_hi:
            thr = t_hi
            self.limit_thr_high = True
        self.throttle_out_us = thr
        return (
            _clamp(thr + a1, lo, hi),
            _clamp(thr + a2, lo, hi),
            _clamp(thr + a3, lo, hi),
            _clamp(thr + a4, lo, hi),
        )


def _clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x
