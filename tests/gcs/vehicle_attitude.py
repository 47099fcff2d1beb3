"""An ArduCopter-like attitude response for the test vehicle (:class:`tests.gcs.vehicles.TestVehicle`
with ``attitude_model=True``), so the tuning screen's step tests meet what ArduCopter does:

* the roll/pitch stick goes through ArduCopter's RC dead zone (``RCn_DZ`` 20 µs around the
  1500 µs trim, 1000–2000 µs range: ``RC_Channel::pwm_to_angle_dz_trim``) before it is scaled by
  ``ANGLE_MAX``, so a 1/3 stick (1667 µs) asks 9.19°, not 10°, at ANGLE_MAX 30°;
* the commanded angle is shaped (first order, ``ATC_INPUT_TC`` 0.15 s) into the attitude target
  the vehicle reports in ATTITUDE_TARGET, and the attitude follows the target (second order);
* ``MAV_CMD_CONDITION_YAW`` is ACKed in every mode but turns the vehicle only in GUIDED and
  AUTO (ArduCopter's ``do_yaw`` is a GUIDED/AUTO command);
* RC_CHANNELS_OVERRIDE lapses after ``RC_OVERRIDE_TIME`` (3 s); 0 releases a channel,
  UINT16_MAX leaves it alone.

Pure: :meth:`CopterAttitude.step` advances it by a given time; the vehicle's thread calls it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

DZ_US = 20  # RC1_DZ / RC2_DZ default
TRIM_US = 1500
MAX_US = 2000
OVERRIDE_S = 3.0  # RC_OVERRIDE_TIME
INPUT_TC_S = 0.15  # ATC_INPUT_TC
WN_RPS = 14.0  # the attitude loop, as a second-order response
ZETA = 0.75
YAW_SLEW_DPS = 90.0  # a CONDITION_YAW at speed 0 turns at this rate
YAW_MODES = frozenset({"GUIDED", "AUTO"})
KICK_DPS_PER_NMS = 1000.0  # a push of 1 N·m for 0.1 s: 100 °/s (an accepted push, accept_push)
SUBSTEP_S = 0.001
MAX_STEP_S = 0.1  # a longer gap (a loaded machine) is flown as this


def stick_angle_deg(pwm_us: int, angle_max_deg: float) -> float:
    """ArduCopter's lean angle for a roll/pitch channel at ``pwm_us``, dead zone applied."""
    if pwm_us > TRIM_US + DZ_US:
        frac = (pwm_us - TRIM_US - DZ_US) / (MAX_US - TRIM_US - DZ_US)
    elif pwm_us < TRIM_US - DZ_US:
        frac = (pwm_us - TRIM_US + DZ_US) / (MAX_US - TRIM_US - DZ_US)
    else:
        frac = 0.0
    return max(-1.0, min(1.0, frac)) * angle_max_deg


def _wrap(a_deg: float) -> float:
    return (a_deg + 180.0) % 360.0 - 180.0


@dataclass
class CopterAttitude:
    """Attitude (deg) and body rates (°/s), the reported target and its rates, the sticks."""

    att_deg: list[float] = field(default_factory=lambda: [0.0, 0.0, 57.0])
    rate_dps: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    target_deg: list[float] = field(default_factory=lambda: [0.0, 0.0, 57.0])
    target_rate_dps: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    rc_us: list[int] = field(default_factory=lambda: [TRIM_US, TRIM_US])  # roll, pitch
    rc_at_s: float = -math.inf
    heading_goal_deg: float | None = None  # a CONDITION_YAW being flown
    yaw_commands_ignored: int = 0

    def on_rc_override(self, chans: tuple[int, ...], now_s: float) -> None:
        for i in (0, 1):
            c = chans[i]
            if c == 0:
                self.rc_us[i] = TRIM_US
            elif c != 65535:
                self.rc_us[i] = int(c)
        self.rc_at_s = now_s

    def on_condition_yaw(self, p: tuple[float, ...], mode: str) -> None:
        """CONDITION_YAW (p1 angle, p2 speed, p3 direction, p4 relative): flown only in GUIDED
        and AUTO; the caller ACKs it ACCEPTED in every mode, as ArduCopter does."""
        if mode not in YAW_MODES:
            self.yaw_commands_ignored += 1
            return
        angle = p[0]
        if p[3]:
            angle = self.target_deg[2] + (angle if p[2] >= 0 else -angle)
        self.heading_goal_deg = _wrap(angle)

    def kick(self, torque_nm: tuple[float, float, float], duration_s: float) -> None:
        """A push (the sim's MAV_CMD_USER_1 where a vehicle accepts it): a body-rate impulse."""
        for i in (0, 1, 2):
            self.rate_dps[i] += KICK_DPS_PER_NMS * torque_nm[i] * duration_s

    def step(self, dt_s: float, now_s: float, angle_max_deg: float, armed: bool) -> None:
        dt_s = min(max(0.0, dt_s), MAX_STEP_S)
        if now_s - self.rc_at_s > OVERRIDE_S:
            self.rc_us = [TRIM_US, TRIM_US]
        asked = [stick_angle_deg(u, angle_max_deg) if armed else 0.0 for u in self.rc_us]
        n = max(1, round(dt_s / SUBSTEP_S))
        h = dt_s / n
        for _ in range(n):
            for i in (0, 1):  # shaped target, then the attitude follows it
                rate = (asked[i] - self.target_deg[i]) / INPUT_TC_S
                self.target_rate_dps[i] = rate
                self.target_deg[i] += rate * h
            self._slew_heading(h)
            for i in (0, 1, 2):
                err = self.target_deg[i] - self.att_deg[i]
                if i == 2:
                    err = _wrap(err)
                acc = WN_RPS * WN_RPS * err - 2 * ZETA * WN_RPS * self.rate_dps[i]
                self.rate_dps[i] += acc * h
                self.att_deg[i] += self.rate_dps[i] * h
            self.att_deg[2] = _wrap(self.att_deg[2])

    def _slew_heading(self, h: float) -> None:
        goal = self.heading_goal_deg
        if goal is None:
            self.target_rate_dps[2] = 0.0
            return
        err = _wrap(goal - self.target_deg[2])
        move = max(-YAW_SLEW_DPS * h, min(YAW_SLEW_DPS * h, err))
        self.target_deg[2] = _wrap(self.target_deg[2] + move)
        self.target_rate_dps[2] = move / h if h > 0 else 0.0
        if abs(err) < 1e-6:
            self.heading_goal_deg = None

    def quaternion(self) -> list[float]:
        """The target attitude as ATTITUDE_TARGET's q (w, x, y, z; ZYX Euler)."""
        r, p, y = (math.radians(a) / 2 for a in self.target_deg)
        cr, sr, cp, sp, cy, sy = (math.cos(r), math.sin(r), math.cos(p), math.sin(p),
                                  math.cos(y), math.sin(y))  # fmt: skip
        return [cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy]  # fmt: skip
