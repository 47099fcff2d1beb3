"""State estimator: attitude (Mahony filter) and altitude/climb (baro + accel complementary).

The paper (Sect. 10.1) takes orientation from a fusion of accelerometers (vibration-sensitive,
slow) and gyros (drift); this is that fusion, plus a vertical channel for ALT_HOLD.

* **Gyro bias.** For the first ``EST_CAL_S`` seconds of stillness the raw gyro is averaged; any
  motion restarts the window. When it completes, ``calibrated`` is set and roll/pitch are set
  again from the mean accel of the window.
* **Attitude.** The bias-corrected gyro is integrated on two rows of the body→NED matrix R, NED
  down (``v``) and north (``u``) in body axes: ~25 float operations (0.5 µs) fewer per step than
  a quaternion. Roll/pitch are pulled toward the accelerometer's gravity direction (Mahony P
  ``EST_ACC_KP``, I ``EST_ACC_KI``), weighted to zero as ``|accel|²/g²`` leaves 1 by
  ``EST_ACC_TOL``. Both gains are low by default: a multirotor's accelerometer reads the thrust
  direction until drag balances the tilt, so a strong correction drags the estimate toward level
  in every manoeuvre (sim, closed loop: kp 1 → 15-20° errors, kp 0.05 → ~1°); the calibrated
  gyro drifts little. Yaw turns about NED down toward the magnetometer heading (``EST_MAG_KP``,
  ``EST_MAG_KI``) when ``FIELD_MAG`` is flagged and ``EST_USE_MAG`` is 1, else gyro only. The
  first sample sets roll/pitch, the first usable mag sample yaw (magnetic, no declination).
* **Vertical.** A third-order complementary filter (alt, climb, accel bias; triple pole at
  ``1/EST_ALT_TC_S``) of ``pressure_alt_m`` and the NED vertical specific force + g. Altitude is
  relative to the mean baro over the calibration window; the filter runs once calibrated.
* **Speed.** The accel correction, the re-orthonormalisation, the baro correction (with the mean
  baro since the last one) and the mag check take turns, each every ``SLOW_N`` samples.
* **Bad samples.** Non-finite gyro/accel/baro fields, ``|gyro| > GYRO_MAX_RPS``, ``|accel| >
  ACC_MAX_MPS2``, ``|pressure_alt| > ALT_MAX_M``, ``dt`` outside (0, DT_MAX_S]: refused, counted,
  state untouched. A bad magnetometer only skips the mag correction (``rejected_mag``).
  ``healthy`` drops when no good sample came for ``HEALTH_TIMEOUT_US`` of sample time.

Frames: body FRD, world NED; SI units, radians. ``update`` is plain float math on locals.
"""

from __future__ import annotations

from collections.abc import Mapping
from math import asin, atan2, cos, pi, sin, sqrt

from autopilot.drag_observer import DragTiltObserver
from autopilot.params import ParamDecl
from protocol.hil import FIELD_MAG, FIELD_PRESSURE_ALT, SensorFrame

G_MPS2 = 9.80665
GYRO_MAX_RPS = 35.0  # |gyro| above this: sample refused
ACC_MAX_MPS2 = 160.0  # |accel| above this: sample refused
ALT_MAX_M = 1.0e5  # |pressure_alt| above this: sample refused
DT_MAX_S = 0.1  # dt above this (a gap): sample refused, integrating over it is meaningless
HEALTH_TIMEOUT_US = 200_000  # no good sample for this long (sample time): not healthy
CAL_BIAS_MAX_RPS = 0.35  # a gyro reading above this is motion (or a broken gyro), not bias
CAL_ACC_TOL_MPS2 = 1.5  # calibration needs | |accel| - g | below this
CAL_MIN_SAMPLES = 20
BIAS_MAX_RPS = 0.35  # clamp of the integrated bias estimate, per axis
INT_RATE_MAX_RPS = 0.175  # bias integration paused above this body rate
SLOW_N = 8  # slow tasks (accel, re-orthonormalisation, baro, mag) run every SLOW_N samples
MAG_PERIOD_S = 0.04  # magnetometer fused at most at 25 Hz (its gain scales with the period)
MAG_DT_MAX_S = 0.1
MAG_MIN_H_GAUSS = 0.02  # horizontal field weaker than this: no heading
MAG_MAX_GAUSS = 5.0  # field stronger than this: absurd
MAG_INT_ERR_MAX_RAD = 0.05  # heading error fed to the bias integral clamped to this

_GYRO_MAX2 = GYRO_MAX_RPS * GYRO_MAX_RPS
_ACC_MAX2 = ACC_MAX_MPS2 * ACC_MAX_MPS2
_G2 = G_MPS2 * G_MPS2
_INT_RATE_MAX2 = INT_RATE_MAX_RPS * INT_RATE_MAX_RPS
_KP_DT_MAX = 0.5 / G_MPS2  # accel correction per step at most half the error

PARAMS: tuple[ParamDecl, ...] = (
    ParamDecl("EST_ACC_KP", 0.05, 0.0, 20.0, "1/s", "Attitude: accel (gravity) correction gain"),
    ParamDecl("EST_ACC_KI", 0.0, 0.0, 5.0, "1/s^2", "Attitude: gyro bias integral gain, accel"),
    ParamDecl("EST_ACC_TOL", 0.15, 0.02, 0.9, "", "Accel weight 0 at |a|^2/g^2 off 1 by this"),
    ParamDecl("EST_MAG_KP", 0.3, 0.0, 10.0, "1/s", "Attitude: magnetometer yaw correction gain"),
    ParamDecl("EST_MAG_KI", 0.02, 0.0, 5.0, "1/s^2", "Attitude: gyro bias integral gain, mag"),
    ParamDecl("EST_USE_MAG", 1, 0, 1, "", "Use the magnetometer for yaw (0: gyro only)", True),
    ParamDecl("EST_ALT_TC_S", 0.5, 0.1, 10.0, "s", "Baro/accel complementary filter time const"),
    ParamDecl("EST_CAL_S", 0.5, 0.1, 10.0, "s", "Gyro bias calibration time (still) at start"),
    ParamDecl("EST_GYRO_STILL", 0.1, 0.01, 1.0, "rad/s", "Body rate below which vehicle is still"),
)
_DECLS = {d.name: d for d in PARAMS}


# Plain attributes: the outputs (see the module doc), then the private state and gains.
_ATTRIBUTES = """
roll_rad pitch_rad yaw_rad roll_rate_rps pitch_rate_rps yaw_rate_rps alt_m climb_mps
healthy calibrated gyro_still rejected_samples rejected_mag last_good_us
bias_x_rps bias_y_rps bias_z_rps _acc_off_mps2
_ux _uy _uz _vx _vy _vz _tick _inited _mag_dt_s _mag_due _mag_fused
_cal_n _cal_t_s _cal_sx _cal_sy _cal_sz _cal_sax _cal_say _cal_saz _cal_sbaro
_baro_off_m _baro_sum_m _baro_n _baro_dt_s
flying tilt_cos drag _sax _say
_values _kp_g _ki_g _tol_k _mag_kp _mag_ki _use_mag _cal_s _still2 _k1 _k2 _k3 _baro_dt_max_s
"""


STATE_FIELDS: tuple[str, ...] = tuple(_ATTRIBUTES.split())  # every attribute of an Estimator


class Estimator:
    """Attitude, body rates, altitude and climb from one :class:`SensorFrame` per control step."""

    __slots__ = STATE_FIELDS

    def __init__(self) -> None:
        self.drag = DragTiltObserver()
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
        self._kp_g = v["EST_ACC_KP"] / G_MPS2  # the accel error is v × a, with |a| ≈ g
        self._ki_g = v["EST_ACC_KI"] / G_MPS2
        self._tol_k = 1.0 / (v["EST_ACC_TOL"] * _G2)
        self._mag_kp = v["EST_MAG_KP"]
        self._mag_ki = v["EST_MAG_KI"]
        use_mag = v["EST_USE_MAG"] >= 0.5
        if use_mag and not self._use_mag:
            self._mag_fused = False  # snap yaw to the first mag sample after enabling
        self._mag_due = use_mag
        self._use_mag = use_mag
        tau = v["EST_ALT_TC_S"]
        self._k1, self._k2, self._k3 = 3.0 / tau, 3.0 / (tau * tau), 1.0 / (tau * tau * tau)
        self._baro_dt_max_s = tau / 3.0  # keeps k1·dt ≤ 1 after a baro gap
        self._cal_s = v["EST_CAL_S"]
        self._still2 = v["EST_GYRO_STILL"] ** 2
        self.drag.configure(values)

    def reset(self) -> None:
        """Forget everything: uncalibrated, attitude re-initialised from the next sample."""
        self._inited = False
        self._ux, self._uy, self._uz = 1.0, 0.0, 0.0
        self._vx, self._vy, self._vz = 0.0, 0.0, 1.0
        self._tick = 0
        self._restart_calibration()
        self.bias_x_rps = self.bias_y_rps = self.bias_z_rps = 0.0
        self._acc_off_mps2 = G_MPS2  # g minus the vertical (up) accel bias estimate
        self._baro_off_m = self._baro_sum_m = self._baro_dt_s = 0.0
        self._baro_n = 0
        self._mag_dt_s = 0.0
        self._mag_due = self._use_mag  # the first mag sample is used at once
        self._mag_fused = False
        self.flying = False
        self.tilt_cos = 1.0
        self.drag.reset()
        self._sax = self._say = 0.0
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
            self._calibrate(gx, gy, gz, ax, ay, az, baro_m, dt_s)
        # Slow tasks take turns, one per sample, each every SLOW_N samples: tick 0 accel, 1
        # re-orthonormalisation, 2 baro, 3 magnetometer (when due: on the next mag sample).
        tick = self._tick + 1
        if tick == SLOW_N:
            tick = 0
        self._tick = tick
        if tick == 3:
            dtm = self._mag_dt_s + SLOW_N * dt_s
            self._mag_dt_s = dtm
            if dtm >= MAG_PERIOD_S:
                self._mag_due = self._use_mag
        if fields & FIELD_MAG and self._mag_due:
            self._fuse_mag(s.mag_x_gauss, s.mag_y_gauss, s.mag_z_gauss)

        p = gx - self.bias_x_rps
        q = gy - self.bias_y_rps
        r = gz - self.bias_z_rps
        wx = p * dt_s
        wy = q * dt_s
        wz = r * dt_s
        vx = self._vx
        vy = self._vy
        vz = self._vz
        sax = self._sax + ax
        say = self._say + ay
        if tick == 0:
            # Mahony P and I terms from the accelerometer, for the last SLOW_N samples.
            w2 = p * p + q * q + r * r
            self.gyro_still = w2 < self._still2
            dev = a2 - _G2
            wacc = 1.0 - (dev if dev > 0.0 else -dev) * self._tol_k
            if self.flying and self.drag.enabled and calibrated:
                dwx, dwy = self.drag.update(sax, say, az, vx, vy, r, SLOW_N, SLOW_N * dt_s)
                wx += dwx
                wy += dwy
            elif wacc > 0.0:
                # Error = measured down (-a/|a|) × estimated down v = (v × a)/|a|, |a| ≈ g.
                ex = az * vy - ay * vz
                ey = ax * vz - az * vx
                ez = ay * vx - ax * vy
                period_s = SLOW_N * dt_s
                if calibrated and w2 < _INT_RATE_MAX2:
                    k = wacc * self._ki_g * period_s
                    self.bias_x_rps = _clamp_bias(self.bias_x_rps - ex * k)
                    self.bias_y_rps = _clamp_bias(self.bias_y_rps - ey * k)
                    self.bias_z_rps = _clamp_bias(self.bias_z_rps - ez * k)
                k = self._kp_g * period_s
                k = wacc * (k if k < _KP_DT_MAX else _KP_DT_MAX)
                wx += ex * k
                wy += ey * k
                wz += ez * k
            if not self.flying:
                self.drag.reset()
            sax = say = 0.0
        self._sax = sax
        self._say = say
        # Body axes of NED down (v) and north (u) rotate as x' = x + x × (ω dt).
        ux = self._ux
        uy = self._uy
        uz = self._uz
        nvx = vx + vy * wz - vz * wy
        nvy = vy + vz * wx - vx * wz
        nvz = vz + vx * wy - vy * wx
        ux, uy, uz = ux + uy * wz - uz * wy, uy + uz * wx - ux * wz, uz + ux * wy - uy * wx
        if tick == 1:
            # Re-orthonormalise: unit v, u made orthogonal to v (v carries roll/pitch) and unit.
            k = 1.0 / sqrt(nvx * nvx + nvy * nvy + nvz * nvz)
            nvx *= k
            nvy *= k
            nvz *= k
            k = ux * nvx + uy * nvy + uz * nvz
            ux -= k * nvx
            uy -= k * nvy
            uz -= k * nvz
            k = ux * ux + uy * uy + uz * uz
            if k < 1e-6:  # u collapsed onto v (only after absurd rates): any horizontal axis
                if nvx * nvx < 0.5:  # body x minus its v component
                    ux, uy, uz = 1.0 - nvx * nvx, -nvx * nvy, -nvx * nvz
                else:  # body y minus its v component
                    ux, uy, uz = -nvy * nvx, 1.0 - nvy * nvy, -nvy * nvz
                k = ux * ux + uy * uy + uz * uz
            k = 1.0 / sqrt(k)
            ux *= k
            uy *= k
            uz *= k
        self._vx = nvx
        self._vy = nvy
        self._vz = nvz
        self._ux = ux
        self._uy = uy
        self._uz = uz
        self.tilt_cos = nvz  # cos(roll)·cos(pitch): NED down's body z component
        self.roll_rad = atan2(nvy, nvz)
        try:
            self.pitch_rad = asin(-nvx)
        except ValueError:  # |v| is 1 only up to the re-orthonormalisation
            self.pitch_rad = -0.5 * pi if nvx > 0.0 else 0.5 * pi
        # yaw = atan2(R10, R00), row 1 of R (NED east in body) being v × u; + 0.0 turns a -0.0
        # into 0.0 so that yaw is never -pi.
        self.yaw_rad = atan2(nvy * uz - nvz * uy + 0.0, ux)
        self.roll_rate_rps = p
        self.pitch_rate_rps = q
        self.yaw_rate_rps = r

        if calibrated:
            # Vertical: up acceleration = -(down specific force + g) + accel bias = -(f + off).
            climb = self.climb_mps
            alt = self.alt_m + climb * dt_s
            climb -= (vx * ax + vy * ay + vz * az + self._acc_off_mps2) * dt_s
            if fields & FIELD_PRESSURE_ALT:
                self._baro_sum_m += baro_m
                self._baro_n += 1
            if tick == 2:
                # Pull alt, climb and accel bias toward the mean baro of the last samples.
                dtb = self._baro_dt_s + SLOW_N * dt_s
                n = self._baro_n
                if n:
                    if dtb > self._baro_dt_max_s:
                        dtb = self._baro_dt_max_s
                    # The mean baro is (n-1)/2 samples old: compare it with alt back then.
                    e = self._baro_sum_m / n - self._baro_off_m - alt
                    e = (e + climb * (0.5 * (n - 1) * dt_s)) * dtb
                    alt += self._k1 * e
                    climb += self._k2 * e
                    self._acc_off_mps2 -= self._k3 * e
                    self._baro_sum_m = self._baro_dt_s = 0.0
                    self._baro_n = 0
                else:
                    self._baro_dt_s = dtb  # no baro sample: a longer step next time
            self.alt_m = alt
            self.climb_mps = climb
        self.last_good_us = s.time_us
        self.healthy = calibrated
        return True

    # --- rarely run --------------------------------------------------------------------------
    def _init_tilt(self, ax: float, ay: float, az: float) -> None:
        """Roll and pitch from the gravity direction (yaw 0 until a mag sample comes)."""
        roll = atan2(-ay, -az)
        pitch = atan2(ax, sqrt(ay * ay + az * az))
        cr, sr, cp, sp = cos(roll), sin(roll), cos(pitch), sin(pitch)
        self._vx, self._vy, self._vz = -sp, sr * cp, cr * cp  # row 2 of R
        self._ux, self._uy, self._uz = cp, sr * sp, cr * sp  # row 0 of R, yaw 0
        self._inited = True

    def _restart_calibration(self) -> None:
        self._cal_n = 0
        self._cal_t_s = 0.0
        self._cal_sx = self._cal_sy = self._cal_sz = self._cal_sbaro = 0.0
        self._cal_sax = self._cal_say = self._cal_saz = 0.0

    def _calibrate(
        self, gx: float, gy: float, gz: float, ax: float, ay: float, az: float, baro_m: float,
        dt_s: float,
    ) -> None:  # fmt: skip
        """Average the raw gyro (and accel, baro) while still; restart the window on motion.

        At the end roll and pitch are set from the mean accel (yaw kept), the altitude
        reference from the mean baro.
        """
        if self._cal_n == 0:
            ref_x = ref_y = ref_z = 0.0
            lim2 = CAL_BIAS_MAX_RPS * CAL_BIAS_MAX_RPS
        else:
            ref_x, ref_y, ref_z = self.bias_x_rps, self.bias_y_rps, self.bias_z_rps
            lim2 = self._still2
        dx, dy, dz = gx - ref_x, gy - ref_y, gz - ref_z
        a_n = sqrt(ax * ax + ay * ay + az * az)
        still = dx * dx + dy * dy + dz * dz < lim2 and abs(a_n - G_MPS2) < CAL_ACC_TOL_MPS2
        if not still:
            self._restart_calibration()  # the bias estimate so far stays in use meanwhile
            return
        n = self._cal_n = self._cal_n + 1
        bx, by, bz = self._cal_sx + gx, self._cal_sy + gy, self._cal_sz + gz
        self._cal_sx, self._cal_sy, self._cal_sz = bx, by, bz
        self.bias_x_rps, self.bias_y_rps, self.bias_z_rps = bx / n, by / n, bz / n
        sx, sy, sz = self._cal_sax + ax, self._cal_say + ay, self._cal_saz + az
        self._cal_sax, self._cal_say, self._cal_saz = sx, sy, sz
        self._cal_sbaro += baro_m
        self._cal_t_s += dt_s
        if self._cal_t_s >= self._cal_s and n >= CAL_MIN_SAMPLES:
            self._baro_off_m = self._cal_sbaro / n
            k = -1.0 / sqrt(sx * sx + sy * sy + sz * sz)  # mean accel: |a| ≈ g here
            vx, vy, vz = sx * k, sy * k, sz * k
            ux, uy, uz = self._ux, self._uy, self._uz
            d = ux * vx + uy * vy + uz * vz
            ux, uy, uz = ux - d * vx, uy - d * vy, uz - d * vz
            k = ux * ux + uy * uy + uz * uz
            if k > 1e-6:
                k = 1.0 / sqrt(k)
                self._vx, self._vy, self._vz = vx, vy, vz
                self._ux, self._uy, self._uz = ux * k, uy * k, uz * k
            self.alt_m = self.climb_mps = 0.0
            self._acc_off_mps2 = G_MPS2
            self._baro_sum_m = self._baro_dt_s = 0.0
            self._baro_n = 0
            self.calibrated = True

    def ned_horizontal_accel(self, ax: float, ay: float, az: float) -> tuple[float, float]:
        """North and east acceleration (m/s²) of a body specific force: the estimated attitude's
        body→NED rotation (gravity has no horizontal part)."""
        ux, uy, uz, vx, vy, vz = self._ux, self._uy, self._uz, self._vx, self._vy, self._vz
        east = (vy * uz - vz * uy) * ax + (vz * ux - vx * uz) * ay + (vx * uy - vy * ux) * az
        return ux * ax + uy * ay + uz * az, east

    def _fuse_mag(self, mx: float, my: float, mz: float) -> None:
        """Turn the estimate about NED down toward the magnetometer heading."""
        dtm = self._mag_dt_s
        if dtm > MAG_DT_MAX_S:
            dtm = MAG_DT_MAX_S
        self._mag_dt_s = 0.0  # next attempt in MAG_PERIOD_S, whether this one is used or not
        self._mag_due = False
        chk = mx + my + mz
        if chk - chk != 0.0 or mx * mx + my * my + mz * mz > MAG_MAX_GAUSS * MAG_MAX_GAUSS:
            self.rejected_mag += 1
            return
        ux, uy, uz, vx, vy, vz = self._ux, self._uy, self._uz, self._vx, self._vy, self._vz
        ex, ey, ez = vy * uz - vz * uy, vz * ux - vx * uz, vx * uy - vy * ux  # NED east in body
        north = ux * mx + uy * my + uz * mz  # field in NED, horizontal part
        east = ex * mx + ey * my + ez * mz
        if north * north + east * east < MAG_MIN_H_GAUSS * MAG_MIN_H_GAUSS:
            self.rejected_mag += 1
            return
        err = atan2(east, north)  # field azimuth = estimated yaw − magnetic yaw
        # Yaw += d turns north in body into cos(d)·north − sin(d)·east.
        if self._mag_fused:
            d = self._mag_kp * dtm
            d = -err * (d if d < 1.0 else 1.0)
            c, s = (1.0 - 0.5 * d * d, d) if -0.1 < d < 0.1 else (cos(d), sin(d))
            if self.calibrated:
                # Residual gyro bias about NED down, i.e. along body v. A large error is a
                # disturbance or a re-alignment more than bias: integrate it clamped.
                e = MAG_INT_ERR_MAX_RAD
                e = e if err > e else -e if err < -e else err
                kb = self._mag_ki * e * dtm
                self.bias_x_rps = _clamp_bias(self.bias_x_rps + kb * vx)
                self.bias_y_rps = _clamp_bias(self.bias_y_rps + kb * vy)
                self.bias_z_rps = _clamp_bias(self.bias_z_rps + kb * vz)
        else:  # first heading: snap
            c, s = cos(err), -sin(err)
            self._mag_fused = True
        self._ux, self._uy, self._uz = c * ux - s * ex, c * uy - s * ey, c * uz - s * ez


def _clamp_bias(b: float) -> float:
    return BIAS_MAX_RPS if b > BIAS_MAX_RPS else -BIAS_MAX_RPS if b < -BIAS_MAX_RPS else b
