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

from collections.abc import Mapping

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

    def configure(self, values: Mapping[str, float]) -> None:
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
        """Mix in flight. ``throttle_us`` is absolute PWM; the axis commands are differentials.

        Written for speed (it runs every control step): inline clamps and comparisons.
        """
        lo = self.pwm_spin_min_us
        hi = self.pwm_max_us
        # x − x is 0 for every finite x, NaN for NaN and ±inf.
        if (throttle_us - throttle_us) + (roll_us - roll_us) + (pitch_us - pitch_us) + (
            yaw_us - yaw_us
        ) != 0.0:
            # Never let garbage reach a motor: level, gentle, equal outputs.
            return self.all_at(lo)
        width = hi - lo
        # Commands beyond the whole range saturate anyway; clamping them first keeps the
        # arithmetic finite for absurd inputs (1e308 + 1e308 would overflow to inf).
        if roll_us > width:
            roll_us = width
        elif roll_us < -width:
            roll_us = -width
        if pitch_us > width:
            pitch_us = width
        elif pitch_us < -width:
            pitch_us = -width
        # Roll and pitch first. Each motor's r_i·roll + p_i·pitch with r, p ∈ {±1}.
        a1 = pitch_us - roll_us  # M1 front-right
        a2 = -a1  # M2 rear-left
        a3 = roll_us + pitch_us  # M3 front-left
        a4 = -a3  # M4 rear-right
        ar = roll_us if roll_us > 0.0 else -roll_us
        ap = pitch_us if pitch_us > 0.0 else -pitch_us
        spread = 2.0 * (ar + ap)  # max(a) − min(a)
        lrp = lrn = lpp = lpn = False
        if spread > width:
            k = width / spread
            a1 *= k
            a2 *= k
            a3 *= k
            a4 *= k
            lrp = roll_us > 0.0
            lrn = roll_us < 0.0
            lpp = pitch_us > 0.0
            lpn = pitch_us < 0.0
        self.limit_roll_pos = lrp
        self.limit_roll_neg = lrn
        self.limit_pitch_pos = lpp
        self.limit_pitch_neg = lpn
        # Yaw gets the headroom left: CCW pair (M1, M2) +yaw, CW pair (M3, M4) −yaw.
        # a2 = −a1 and a4 = −a3, so each pair spans ±|a|.
        c = a1 if a1 > 0.0 else -a1  # CCW pair: max c, min −c
        w = a3 if a3 > 0.0 else -a3  # CW pair: max w, min −w
        room = 0.5 * (width - c - w)  # same room both ways: the pairs are symmetric
        if room < 0.0:
            room = 0.0
        lyp = lyn = False
        if yaw_us > room:
            yaw_us = room
            lyp = True
        elif yaw_us < -room:
            yaw_us = -room
            lyn = True
        self.limit_yaw_pos = lyp
        self.limit_yaw_neg = lyn
        a1 += yaw_us
        a2 += yaw_us
        a3 -= yaw_us
        a4 -= yaw_us
        # Throttle shifts last so that every motor fits in [lo, hi].
        a_max = max(a1, a2, a3, a4)
        a_min = min(a1, a2, a3, a4)
        thr = throttle_us
        ltl = lth = False
        if thr < lo - a_min:
            thr = lo - a_min
            ltl = True
        if thr > hi - a_max:
            thr = hi - a_max
            lth = True
        self.limit_thr_low = ltl
        self.limit_thr_high = lth
        self.throttle_out_us = thr
        # Rounding can put an output a hair outside the range.
        return (
            _clamp(thr + a1, lo, hi),
            _clamp(thr + a2, lo, hi),
            _clamp(thr + a3, lo, hi),
            _clamp(thr + a4, lo, hi),
        )


def _clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x
