"""State estimator: attitude (Mahony filter on a quaternion) and altitude/climb (baro + accel).

The paper (Sect. 10.1) takes orientation from a fusion of accelerometers (vibration-sensitive,
slow) and gyros (drift); this is that fusion, plus a vertical channel for ALT_HOLD.

* **Gyro bias.** For the first ``EST_CAL_S`` seconds of stillness the raw gyro is averaged; any
  motion restarts the window. ``calibrated`` is set when the window completes.
* **Attitude.** The bias-corrected gyro is integrated on a body→NED quaternion. Roll and pitch are
  pulled toward the accelerometer's gravity direction with gain ``EST_ACC_KP`` (weighted down as
  ``|accel|`` leaves g, to zero at ``EST_ACC_TOL``·g off); ``EST_ACC_KI`` integrates the residual
  gyro bias. Yaw is corrected by a rotation about NED down toward the magnetometer's heading
  (``EST_MAG_KP``, fused at most every ``MAG_PERIOD_S``), only when ``FIELD_MAG`` is flagged and
  ``EST_USE_MAG`` is 1. The first sample sets roll/pitch from the accel; the first usable mag
  sample sets yaw. Yaw is magnetic (no declination).
* **Vertical.** A third-order complementary filter (alt, climb, accel bias; triple pole at
  ``1/EST_ALT_TC_S``) of ``pressure_alt_m`` and the NED vertical specific force + g. Altitude is
  relative to the mean baro over the calibration window; the filter runs once calibrated.
* **Bad samples.** Non-finite gyro/accel/baro fields, ``|gyro| > GYRO_MAX_RPS``,
  ``|accel| > ACC_MAX_MPS2``, ``|pressure_alt| > ALT_MAX_M`` or ``dt`` outside (0, DT_MAX_S] are
  refused: counted, state untouched. A non-finite or absurd magnetometer only skips the mag
  correction (``rejected_mag``). ``healthy`` drops when no good sample came for
  ``HEALTH_TIMEOUT_US`` of sample time.

Frames: body FRD, world NED, SI units, radians. ``update`` is plain float math (~2 µs).
"""

from __future__ import annotations

from collections.abc import Mapping
from math import asin, atan2, cos, pi, sin, sqrt

from autopilot.params import ParamDecl
from protocol.hil import FIELD_MAG, FIELD_PRESSURE_ALT, SensorFrame

G_MPS2 = 9.80665
GYRO_MAX_RPS = 35.0  # |gyro| above this: sample refused
ACC_MAX_MPS2 = 160.0  # |accel| above this: sample refused
ALT_MAX_M = 1.0e5  # |pressure_alt| above this: sample refused
DT_MAX_S = 0.1  # dt above this (a gap): sample refused, integration would be meaningless
HEALTH_TIMEOUT_US = 200_000  # no good sample for this long (sample time): not healthy
CAL_BIAS_MAX_RPS = 0.35  # a gyro reading above this is motion (or a broken gyro), not bias
CAL_ACC_TOL_MPS2 = 1.5  # calibration needs | |accel| - g | below this
CAL_MIN_SAMPLES = 20
BIAS_MAX_RPS = 0.35  # clamp of the integrated bias estimate, per axis
INT_RATE_MAX_RPS = 0.175  # bias integration paused above this body rate
SLOW_PERIOD_S = 0.01  # bias integral, still flag and baro correction run at 100 Hz
MAG_PERIOD_S = 0.02  # magnetometer fused at most at 50 Hz (its gain scales with the period)
MAG_DT_MAX_S = 0.1
MAG_MIN_H_GAUSS = 0.02  # horizontal field weaker than this: no heading
MAG_MAX_GAUSS = 5.0  # field stronger than this: absurd

_GYRO_MAX2 = GYRO_MAX_RPS * GYRO_MAX_RPS
_ACC_MAX2 = ACC_MAX_MPS2 * ACC_MAX_MPS2
_TWO_PI = 2.0 * pi
_BM = BIAS_MAX_RPS
_NBM = -BIAS_MAX_RPS
_G2 = G_MPS2 * G_MPS2
_INT_RATE_MAX2 = INT_RATE_MAX_RPS * INT_RATE_MAX_RPS

PARAMS: tuple[ParamDecl, ...] = (
    ParamDecl("EST_ACC_KP", 1.0, 0.0, 20.0, "1/s", "Attitude: accel (gravity) correction gain"),
    ParamDecl("EST_ACC_KI", 0.05, 0.0, 5.0, "1/s^2", "Attitude: gyro bias integral gain"),
    ParamDecl("EST_ACC_TOL", 0.4, 0.02, 0.9, "", "Accel weight 0 when |accel|^2/g^2 is off 1 by this"),
    ParamDecl("EST_MAG_KP", 0.3, 0.0, 10.0, "1/s", "Attitude: magnetometer yaw correction gain"),
    ParamDecl("EST_USE_MAG", 1, 0, 1, "", "Use the magnetometer for yaw (0: gyro only)", True),
    ParamDecl("EST_ALT_TC_S", 0.5, 0.1, 10.0, "s", "Baro/accel complementary filter time const"),
    ParamDecl("EST_CAL_S", 0.5, 0.1, 10.0, "s", "Gyro bias calibration time (still) at start"),
    ParamDecl("EST_GYRO_STILL", 0.1, 0.01, 1.0, "rad/s", "Body rate below which vehicle is still"),
)
_DECLS = {d.name: d for d in PARAMS}


class Estimator:
    """Attitude, body rates, altitude and climb from one :class:`SensorFrame` per control step."""

    __slots__ = (
        "_baro_dt_max_s",
        "_baro_dt_s",
        "_baro_n",
        "_baro_off_m",
        "_baro_sum_m",
        "_cal_n",
        "_cal_s",
        "_cal_sbaro",
        "_cal_sx",
        "_cal_sy",
        "_cal_sz",
        "_cal_t_s",
        "_inited",
        "_k1",
        "_k2",
        "_k3",
        "_ki_g",
        "_kp_g",
        "_mag_dt_s",
        "_mag_fused",
        "_mag_kp",
        "_q0",
        "_q1",
        "_q2",
        "_q3",
        "_slow_t_s",
        "_still2",
        "_tol_k",
        "_use_mag",
        "_values",
        "_vx",
        "_vy",
        "_vz",
        "acc_bias_mps2",
        "alt_m",
        "bias_x_rps",
        "bias_y_rps",
        "bias_z_rps",
        "calibrated",
        "climb_mps",
        "gyro_still",
        "healthy",
        "last_good_us",
        "pitch_rad",
        "pitch_rate_rps",
        "rejected_mag",
        "rejected_samples",
        "roll_rad",
        "roll_rate_rps",
        "yaw_rad",
        "yaw_rate_rps",
    )

    def __init__(self) -> None:
        self._values: dict[str, float] = {d.name: float(d.default) for d in PARAMS}
        self._use_mag = True
        self.configure({})
        self.reset()

    def configure(self, values: Mapping[str, float]) -> None:
        """Take the ``EST_*`` values present in ``values`` (others ignored, missing ones kept).

        Raises ValueError for a value its declaration refuses (the registry refuses it first).
        """
        v = dict(self._values)
        for name, decl in _DECLS.items():
            if name in values:
                why = decl.check(values[name])
                if why is not None:
                    raise ValueError(why)
                v[name] = float(values[name])
        self._values = v
        self._kp_g = v["EST_ACC_KP"] / G_MPS2  # the accel error is scaled by |a| ~ g
        self._ki_g = v["EST_ACC_KI"] / G_MPS2
        self._tol_k = 1.0 / (v["EST_ACC_TOL"] * G_MPS2 * G_MPS2)
        self._mag_kp = v["EST_MAG_KP"]
        use_mag = v["EST_USE_MAG"] >= 0.5
        if use_mag and not self._use_mag:
            self._mag_fused = False  # snap yaw to the first mag sample after enabling
        self._use_mag = use_mag
        tau = v["EST_ALT_TC_S"]
        self._k1, self._k2, self._k3 = 3.0 / tau, 3.0 / (tau * tau), 1.0 / (tau * tau * tau)
        self._baro_dt_max_s = tau / 3.0  # keeps k1·dt ≤ 1 after a baro gap
        self._cal_s = v["EST_CAL_S"]
        self._still2 = v["EST_GYRO_STILL"] ** 2

    def reset(self) -> None:
        """Forget everything: uncalibrated, attitude re-initialised from the next sample."""
        self._inited = False
        self._q0, self._q1, self._q2, self._q3 = 1.0, 0.0, 0.0, 0.0
        self._vx, self._vy, self._vz = 0.0, 0.0, 1.0
        self._slow_t_s = 0.0
        self._restart_calibration()
        self.bias_x_rps = self.bias_y_rps = self.bias_z_rps = 0.0
        self.acc_bias_mps2 = 0.0
        self._baro_off_m = self._baro_sum_m = self._baro_dt_s = 0.0
        self._baro_n = 0
        self._mag_dt_s = MAG_DT_MAX_S
        self._mag_fused = False
        self.roll_rad = self.pitch_rad = self.yaw_rad = 0.0
        self.roll_rate_rps = self.pitch_rate_rps = self.yaw_rate_rps = 0.0
        self.alt_m = self.climb_mps = 0.0
        self.healthy = self.calibrated = self.gyro_still = False
        self.rejected_samples = self.rejected_mag = 0
        self.last_good_us = 0

    def update(self, s: SensorFrame, dt_s: float) -> bool:
        """Fuse one sample taken ``dt_s`` after the previous one; False if it was refused."""
        gx = s.gyro_x_rps
        gy = s.gyro_y_rps
        gz = s.gyro_z_rps
        ax = s.accel_x_mps2
        ay = s.accel_y_mps2
        az = s.accel_z_mps2
        baro_m = s.pressure_alt_m
        a2 = ax * ax + ay * ay + az * az
        ap = s.abs_pressure_hpa
        # `not x <= lim` is also True for NaN; squares of inf (or of huge values) are inf.
        if (
            not gx * gx + gy * gy + gz * gz <= _GYRO_MAX2
            or not a2 <= _ACC_MAX2
            or not -ALT_MAX_M < baro_m < ALT_MAX_M
            or not 0.0 < dt_s <= DT_MAX_S
            or ap - ap != 0.0
        ):
            self.rejected_samples += 1
            if s.time_us - self.last_good_us > HEALTH_TIMEOUT_US:
                self.healthy = False
            return False
        fields = s.fields_updated
        calibrated = self.calibrated
        if not calibrated:
            if not self._inited:
                self._init_tilt(ax, ay, az)
            self._calibrate(gx, gy, gz, a2, baro_m, dt_s)
        if fields & FIELD_MAG and self._use_mag:
            self._mag_dt_s += dt_s
            if self._mag_dt_s >= MAG_PERIOD_S or not self._mag_fused:
                self._fuse_mag(s.mag_x_gauss, s.mag_y_gauss, s.mag_z_gauss)
        # Slow work (bias integral, still flag, baro correction) every SLOW_PERIOD_S.
        slow_t = self._slow_t_s + dt_s
        slow = slow_t >= SLOW_PERIOD_S
        self._slow_t_s = 0.0 if slow else slow_t

        bx = self.bias_x_rps
        by = self.bias_y_rps
        bz = self.bias_z_rps
        p = gx - bx
        q = gy - by
        r = gz - bz
        h = 0.5 * dt_s
        wx = p * h
        wy = q * h
        wz = r * h
        # Estimated "down" in body axes (third row of R body→NED), kept from the last step.
        vx = self._vx
        vy = self._vy
        vz = self._vz
        dev = a2 - _G2
        wacc = 1.0 - (dev if dev > 0.0 else -dev) * self._tol_k
        if wacc > 0.0:
            # error = (measured down -a/|a|) × (estimated down), |a| taken as g: v × a / g
            ex = az * vy - ay * vz
            ey = ax * vz - az * vx
            ez = ay * vx - ax * vy
            c = wacc * self._kp_g * h
            wx += ex * c
            wy += ey * c
            wz += ez * c
        else:
            ex = ey = ez = 0.0
        q0 = self._q0
        q1 = self._q1
        q2 = self._q2
        q3 = self._q3
        n0 = q0 - q1 * wx - q2 * wy - q3 * wz
        n1 = q1 + q0 * wx + q2 * wz - q3 * wy
        n2 = q2 + q0 * wy - q1 * wz + q3 * wx
        n3 = q3 + q0 * wz + q1 * wy - q2 * wx
        s0 = n0 * n0
        s1 = n1 * n1
        s2 = n2 * n2
        s3 = n3 * n3
        nn = s0 + s1 + s2 + s3
        # 1/|n|: one Newton step from 1 leaves |q|² off 1 by ~(nn-1)², nn-1 ≈ (|w|dt/2)².
        inv = 1.5 - 0.5 * nn if nn < 1.01 else 1.0 / sqrt(nn)
        self._q0 = n0 * inv
        self._q1 = n1 * inv
        self._q2 = n2 * inv
        self._q3 = n3 * inv
        inv *= inv
        vx = 2.0 * (n1 * n3 - n0 * n2) * inv
        vy = 2.0 * (n2 * n3 + n0 * n1) * inv
        vz = (s0 - s1 - s2 + s3) * inv
        self._vx = vx
        self._vy = vy
        self._vz = vz
        self.roll_rad = atan2(vy, vz)
        self.pitch_rad = asin(1.0 if vx < -1.0 else -1.0 if vx > 1.0 else -vx)
        yaw = atan2(n0 * n3 + n1 * n2, 0.5 * (s0 + s1 - s2 - s3))
        self.yaw_rad = yaw + _TWO_PI if yaw <= -pi else yaw
        self.roll_rate_rps = p
        self.pitch_rate_rps = q
        self.yaw_rate_rps = r
        if slow:
            w2 = p * p + q * q + r * r
            self.gyro_still = w2 < self._still2
            if calibrated and w2 < _INT_RATE_MAX2 and wacc > 0.0:
                ck = wacc * self._ki_g * slow_t
                bx -= ex * ck
                by -= ey * ck
                bz -= ez * ck
                self.bias_x_rps = _BM if bx > _BM else _NBM if bx < _NBM else bx
                self.bias_y_rps = _BM if by > _BM else _NBM if by < _NBM else by
                self.bias_z_rps = _BM if bz > _BM else _NBM if bz < _NBM else bz

        if calibrated:
            # Vertical channel: up acceleration = -(down specific force + g) + estimated bias.
            climb = self.climb_mps
            alt = self.alt_m + climb * dt_s
            climb += (self.acc_bias_mps2 - (vx * ax + vy * ay + vz * az + G_MPS2)) * dt_s
            if fields & FIELD_PRESSURE_ALT:
                self._baro_sum_m += baro_m
                self._baro_n += 1
            if slow:
                dtb = self._baro_dt_s + slow_t
                n = self._baro_n
                if n:
                    if dtb > self._baro_dt_max_s:
                        dtb = self._baro_dt_max_s
                    e = (self._baro_sum_m / n - self._baro_off_m - alt) * dtb
                    alt += self._k1 * e
                    climb += self._k2 * e
                    self.acc_bias_mps2 += self._k3 * e
                    self._baro_sum_m = 0.0
                    self._baro_n = 0
                    self._baro_dt_s = 0.0
                else:
                    self._baro_dt_s = dtb
            self.alt_m = alt
            self.climb_mps = climb
        self.last_good_us = s.time_us
        self.healthy = calibrated
        return True

    # --- rarely run ---------------------------------------------------------------------------
    def _init_tilt(self, ax: float, ay: float, az: float) -> None:
        """Roll and pitch from the gravity direction (yaw 0 until a mag sample comes)."""
        roll = atan2(-ay, -az)
        pitch = atan2(ax, sqrt(ay * ay + az * az))
        cr, sr = cos(0.5 * roll), sin(0.5 * roll)
        cp, sp = cos(0.5 * pitch), sin(0.5 * pitch)
        self._q0, self._q1, self._q2, self._q3 = cr * cp, sr * cp, cr * sp, -sr * sp
        cp = cos(pitch)
        self._vx, self._vy, self._vz = -sin(pitch), sin(roll) * cp, cos(roll) * cp
        self._inited = True

    def _restart_calibration(self) -> None:
        self._cal_n = 0
        self._cal_t_s = 0.0
        self._cal_sx = self._cal_sy = self._cal_sz = self._cal_sbaro = 0.0

    def _calibrate(
        self, gx: float, gy: float, gz: float, a2: float, baro_m: float, dt_s: float
    ) -> None:
        """Average the raw gyro (and baro) while still; restart the window on motion."""
        if self._cal_n == 0:
            ref_x = ref_y = ref_z = 0.0
            lim2 = CAL_BIAS_MAX_RPS * CAL_BIAS_MAX_RPS
        else:
            ref_x, ref_y, ref_z = self.bias_x_rps, self.bias_y_rps, self.bias_z_rps
            lim2 = self._still2
        dx, dy, dz = gx - ref_x, gy - ref_y, gz - ref_z
        still = dx * dx + dy * dy + dz * dz < lim2 and abs(sqrt(a2) - G_MPS2) < CAL_ACC_TOL_MPS2
        if not still:
            self._restart_calibration()  # the bias estimate so far stays in use meanwhile
            return
        n = self._cal_n = self._cal_n + 1
        self._cal_sx += gx
        self._cal_sy += gy
        self._cal_sz += gz
        self._cal_sbaro += baro_m
        self.bias_x_rps = self._cal_sx / n
        self.bias_y_rps = self._cal_sy / n
        self.bias_z_rps = self._cal_sz / n
        self._cal_t_s += dt_s
        if self._cal_t_s >= self._cal_s and n >= CAL_MIN_SAMPLES:
            self._baro_off_m = self._cal_sbaro / n
            self.alt_m = self.climb_mps = self.acc_bias_mps2 = 0.0
            self._baro_sum_m = self._baro_dt_s = 0.0
            self._baro_n = 0
            self.calibrated = True

    def _fuse_mag(self, mx: float, my: float, mz: float) -> None:
        """Rotate the estimate about NED down toward the magnetometer heading."""
        chk = mx + my + mz
        if chk - chk != 0.0 or mx * mx + my * my + mz * mz > MAG_MAX_GAUSS * MAG_MAX_GAUSS:
            self.rejected_mag += 1
            return
        q0, q1, q2, q3 = self._q0, self._q1, self._q2, self._q3
        # Field in NED (rows 0 and 1 of R); its azimuth is the heading error.
        ex = (
            (q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3) * mx
            + 2.0 * (q1 * q2 - q0 * q3) * my
            + 2.0 * (q1 * q3 + q0 * q2) * mz
        )
        ey = (
            2.0 * (q1 * q2 + q0 * q3) * mx
            + (q0 * q0 - q1 * q1 + q2 * q2 - q3 * q3) * my
            + 2.0 * (q2 * q3 - q0 * q1) * mz
        )
        if ex * ex + ey * ey < MAG_MIN_H_GAUSS * MAG_MIN_H_GAUSS:
            self.rejected_mag += 1
            return
        err = atan2(ey, ex)  # field azimuth in NED = estimated yaw − magnetic yaw
        dtm = min(self._mag_dt_s, MAG_DT_MAX_S)
        self._mag_dt_s = 0.0
        if self._mag_fused:
            gain = min(self._mag_kp * dtm, 1.0)
            if self.calibrated:
                # Residual gyro bias about NED down, i.e. along body "down" (third row of R).
                kb = self._ki_g * G_MPS2 * err * dtm
                self.bias_x_rps = _clamp_bias(self.bias_x_rps + kb * self._vx)
                self.bias_y_rps = _clamp_bias(self.bias_y_rps + kb * self._vy)
                self.bias_z_rps = _clamp_bias(self.bias_z_rps + kb * self._vz)
        else:
            gain = 1.0  # first heading: snap
            self._mag_fused = True
        half = -0.5 * gain * err
        c, s = cos(half), sin(half)
        # q ← q_z(-gain·err) ⊗ q : a rotation about NED down, tilt untouched.
        self._q0, self._q1, self._q2, self._q3 = (
            c * q0 - s * q3,
            c * q1 - s * q2,
            c * q2 + s * q1,
            c * q3 + s * q0,
        )


def _clamp_bias(b: float) -> float:
    return _BM if b > _BM else _NBM if b < _NBM else b
