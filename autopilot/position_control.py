"""The outer loops of the cascade: position P → velocity PID → acceleration → lean angles.

ArduCopter's structure and names (``PSC_*``, ``WPNAV_*``, ``LOIT_*``), so a MAVProxy or QGC user
finds them; speeds and distances in the units ArduCopter uses for them (cm/s, cm/s/s, cm), so
values copied from an ArduCopter parameter file mean the same here.

* Horizontal: the position error becomes a velocity demand through a square-root controller
  (linear near the target with gain ``PSC_POSXY_P``, √(2·a·e) far from it, so the demanded speed
  can always be braked at ``WPNAV_ACCEL``), limited to the mode's speed, plus the target's own
  velocity (feed-forward). The velocity error goes through a PID (``PSC_VELXY_P/I/D``, the I term
  carries the wind) to a NED acceleration, limited to what ``ANGLE_MAX`` allows, rotated into
  the heading frame and turned into roll and pitch (the accel → lean of a thrust-vectoring quad).
* Vertical: an altitude target becomes a climb rate through the same square-root shape
  (``PSC_POSZ_P``, ``PILOT_ACCEL_Z``), limited to the climb/descent speeds; the height hold of
  :mod:`autopilot.altitude` flies that climb rate.

:class:`Track` moves a target point along a straight leg at the leg's speed and acceleration,
stopping exactly at its end — what GUIDED, RTL and LAND fly.
"""

from __future__ import annotations

from collections.abc import Mapping
from math import atan, cos, sin, sqrt, tan

from autopilot.params import ParamDecl

G_MPS2 = 9.80665
RAD2DEG = 57.29577951308232
DEG2RAD = 0.017453292519943295
_ACC_FILT_HZ = 5.0  # velocity-error derivative filter

PARAMS = (
    ParamDecl("PSC_POSXY_P", 2.5, 0.1, 5.0, "1/s", "horizontal position error → velocity gain"),
    ParamDecl("PSC_VELXY_P", 6.0, 0.1, 10.0, "1/s", "horizontal velocity error → accel, P"),
    ParamDecl("PSC_VELXY_I", 4.0, 0.0, 10.0, "1/s/s", "horizontal velocity error → accel, I"),
    ParamDecl("PSC_VELXY_D", 0.0, 0.0, 2.0, "", "horizontal velocity error → accel, D"),
    ParamDecl("PSC_VELXY_IMAX", 500.0, 0.0, 1000.0, "cm/s/s", "velocity I term limit"),
    ParamDecl("PSC_POSZ_P", 1.0, 0.1, 5.0, "1/s", "altitude error → climb rate gain"),
    ParamDecl("WPNAV_SPEED", 500.0, 20.0, 2000.0, "cm/s", "horizontal speed of GUIDED legs"),
    ParamDecl("WPNAV_ACCEL", 250.0, 50.0, 500.0, "cm/s/s", "horizontal acceleration of legs"),
    ParamDecl("WPNAV_SPEED_UP", 250.0, 10.0, 1000.0, "cm/s", "climb speed of GUIDED/RTL"),
    ParamDecl("WPNAV_SPEED_DN", 150.0, 10.0, 500.0, "cm/s", "descent speed of GUIDED/RTL"),
    ParamDecl("WPNAV_RADIUS", 200.0, 5.0, 1000.0, "cm", "a target counts as reached within this"),
    ParamDecl("LOIT_SPEED", 500.0, 20.0, 2000.0, "cm/s", "LOITER speed at full stick"),
    ParamDecl("LOIT_ACC_MAX", 500.0, 100.0, 981.0, "cm/s/s", "LOITER acceleration from sticks"),
    ParamDecl("LOIT_BRK_ACCEL", 250.0, 25.0, 981.0, "cm/s/s", "LOITER braking, sticks released"),
    ParamDecl("BRAKE_ACCEL", 750.0, 100.0, 981.0, "cm/s/s", "BRAKE mode deceleration"),
)


def sqrt_controller(error: float, p: float, accel: float) -> float:
    """Demand from an error: ``p·error`` near zero, ``√(2·accel·|error|)`` far away (ArduPilot's
    shape: the demand can always be stopped at ``accel``)."""
    if accel <= 0.0:
        return p * error
    linear = accel / (p * p)  # where the two branches meet with equal slope
    if error > linear:
        return sqrt(2.0 * accel * (error - 0.5 * linear))
    if error < -linear:
        return -sqrt(2.0 * accel * (-error - 0.5 * linear))
    return p * error


class PositionController:
    """Horizontal position/velocity → lean angles; altitude → climb rate. One per vehicle."""

    def __init__(self) -> None:
        self.pos_p = 1.0
        self.vel_p = 2.0
        self.vel_i = 1.0
        self.vel_d = 0.25
        self.i_max = 5.0
        self.posz_p = 1.0
        self.accel_xy = 2.5
        self.angle_max_deg = 30.0
        self.reset()

    def configure(self, v: Mapping[str, float]) -> None:
        self.pos_p = v["PSC_POSXY_P"]
        self.vel_p = v["PSC_VELXY_P"]
        self.vel_i = v["PSC_VELXY_I"]
        self.vel_d = v["PSC_VELXY_D"]
        self.i_max = v["PSC_VELXY_IMAX"] * 0.01
        self.posz_p = v["PSC_POSZ_P"]
        self.accel_xy = v["WPNAV_ACCEL"] * 0.01
        self.angle_max_deg = v["ANGLE_MAX"]

    def reset(self) -> None:
        """Forget the integrator and the derivative (entering a position mode)."""
        self.i_n = self.i_e = 0.0
        self._ev_n = self._ev_e = 0.0
        self._d_n = self._d_e = 0.0
        self._have_prev = False
        self.vel_target_n = self.vel_target_e = 0.0
        self.accel_target_n = self.accel_target_e = 0.0

    def seed_integrator(self, roll_deg: float, pitch_deg: float, yaw_rad: float) -> None:
        """Start the I term at the lean the vehicle flies now (no kick on entering a mode)."""
        af = -tan(pitch_deg * DEG2RAD) * G_MPS2
        ar = tan(roll_deg * DEG2RAD) * G_MPS2 / max(cos(pitch_deg * DEG2RAD), 0.5)
        c, s = cos(yaw_rad), sin(yaw_rad)
        self.i_n = _clamp(af * c - ar * s, self.i_max)
        self.i_e = _clamp(af * s + ar * c, self.i_max)

    def velocity_demand(
        self, pn: float, pe: float, tn: float, te: float, speed: float
    ) -> tuple[float, float]:
        """The velocity (NED m/s) that closes the position error, at most ``speed``."""
        en = tn - pn
        ee = te - pe
        dist = sqrt(en * en + ee * ee)
        if dist < 1e-9:
            return 0.0, 0.0
        v = sqrt_controller(dist, self.pos_p, self.accel_xy)
        if v > speed:
            v = speed
        return en / dist * v, ee / dist * v

    def lean_angles(
        self, vn_cmd: float, ve_cmd: float, vn: float, ve: float, an_ff: float, ae_ff: float,
        yaw_rad: float, dt: float,
    ) -> tuple[float, float]:  # fmt: skip
        """(roll, pitch) degrees that fly the velocity demand (NED m/s) from velocity ``vn, ve``."""
        self.vel_target_n = vn_cmd
        self.vel_target_e = ve_cmd
        evn = vn_cmd - vn
        eve = ve_cmd - ve
        if self._have_prev and dt > 0.0:
            k = dt * _ACC_FILT_HZ * 6.283185307179586
            k = k / (1.0 + k)
            self._d_n += ((evn - self._ev_n) / dt - self._d_n) * k
            self._d_e += ((eve - self._ev_e) / dt - self._d_e) * k
        self._have_prev = True
        self._ev_n = evn
        self._ev_e = eve
        a_lim = tan(self.angle_max_deg * DEG2RAD) * G_MPS2
        an = self.vel_p * evn + self.i_n + self.vel_d * self._d_n + an_ff
        ae = self.vel_p * eve + self.i_e + self.vel_d * self._d_e + ae_ff
        a = sqrt(an * an + ae * ae)
        if a > a_lim:  # saturated: limit the vector, do not wind the integrator up
            an *= a_lim / a
            ae *= a_lim / a
        else:
            self.i_n = _clamp(self.i_n + self.vel_i * evn * dt, self.i_max)
            self.i_e = _clamp(self.i_e + self.vel_i * eve * dt, self.i_max)
        self.accel_target_n = an
        self.accel_target_e = ae
        c = cos(yaw_rad)
        s = sin(yaw_rad)
        a_fwd = an * c + ae * s
        a_right = -an * s + ae * c
        pitch = -atan(a_fwd / G_MPS2)
        roll = atan(a_right * cos(pitch) / G_MPS2)
        return roll * RAD2DEG, pitch * RAD2DEG

    def climb_demand(
        self, alt_m: float, target_m: float, up_mps: float, down_mps: float, accel: float
    ) -> float:
        """Climb rate (m/s, up positive) that reaches ``target_m`` without overshoot."""
        c = sqrt_controller(target_m - alt_m, self.posz_p, accel)
        return up_mps if c > up_mps else -down_mps if c < -down_mps else c


class Track:
    """A target point moving along a straight leg, speed-limited, stopping at the end."""

    def __init__(self) -> None:
        self.active = False
        self.n = self.e = 0.0  # the target point now
        self.vn = self.ve = 0.0  # its velocity (the controller's feed-forward)
        self.an = self.ae = 0.0
        self._sn = self._se = self._dn = self._de = 0.0
        self._un = self._ue = 0.0
        self._len = 0.0
        self._s = 0.0
        self._v = 0.0

    def start(self, from_n: float, from_e: float, to_n: float, to_e: float, v0: float) -> None:
        """A leg from a point to a point; ``v0`` is the vehicle's speed along it now."""
        dn = to_n - from_n
        de = to_e - from_e
        length = sqrt(dn * dn + de * de)
        self._sn, self._se, self._dn, self._de = from_n, from_e, to_n, to_e
        self._len = length
        if length > 1e-6:
            self._un, self._ue = dn / length, de / length
        else:
            self._un, self._ue = 1.0, 0.0
        self._s = 0.0
        self._v = max(v0, 0.0)
        self.n, self.e = from_n, from_e
        self.active = True

    @property
    def end(self) -> tuple[float, float]:
        return self._dn, self._de

    @property
    def remaining_m(self) -> float:
        return self._len - self._s

    def advance(self, dt: float, speed: float, accel: float) -> None:
        """Move the target point by ``dt``: accelerate to ``speed``, brake to stop at the end."""
        rem = self._len - self._s
        v_stop = sqrt(2.0 * accel * rem) if rem > 0.0 else 0.0
        want = speed if speed < v_stop else v_stop
        v = self._v
        dv = accel * dt
        v_new = v + dv if want > v + dv else v - dv if want < v - dv else want
        if v_new < 0.0:
            v_new = 0.0
        a = (v_new - v) / dt if dt > 0.0 else 0.0
        self._v = v_new
        s = self._s + v_new * dt
        if s >= self._len:
            s = self._len
            self._v = v_new = 0.0
            a = 0.0
        self._s = s
        self.n = self._sn + self._un * s
        self.e = self._se + self._ue * s
        self.vn = self._un * v_new
        self.ve = self._ue * v_new
        self.an = self._un * a
        self.ae = self._ue * a

    def done(self) -> bool:
        return self._s >= self._len


def _clamp(x: float, lim: float) -> float:
    return lim if x > lim else -lim if x < -lim else x
