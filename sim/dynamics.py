"""6-DOF rigid-body dynamics of the quad, compiled with numba: the physics hot loop.

Model (paper Eq. 13, 15, full form — not the small-angle Eq. 21–25):

- State: position and velocity in NED (m, m/s), attitude as a unit quaternion ``(w, x, y, z)``
  rotating body FRD → NED, body rates ``(p, q, r)`` rad/s.
- Translation: ``m·v̇_ned = m·g·ẑ + R·(F_drag − T·ẑ_b) + F_push``. Integrating the NED velocity is
  Eq. 13 expressed in the inertial frame: its Coriolis terms ``−ω × v_b`` appear when the same
  motion is written in body axes (a test checks this against Eq. 13 directly).
- Rotation (Eq. 15 plus the rotors): ``J·ω̇ = τ − ω × (J·ω) − ω × h_r − ḣ_r``, ``h_r = J_r·Σ s_i·Ω_i·ẑ_b``
  with ``s_i = −1`` for a CCW prop (its angular momentum points up) and +1 for CW. The motor
  torque is ``τx = −Σ y_i·T_i``, ``τy = Σ x_i·T_i``, ``τz = −Σ s_i·Q_i`` (the props' aerodynamic
  drag), ``ḣ_r`` the spin-up reaction; drag acting at the centre of pressure adds
  ``r_cp × F_drag``; a push adds its body torque.
- Drag: quadratic on the air-relative velocity (wind + gust), ``−½ρ|v|·(CdA_h·u, CdA_h·v, CdA_v·w)``
  in body axes.
- Integration: classical RK4 on the 13 rigid-body states per substep; rotor speeds follow their
  first-order lag exactly and are evaluated at each RK4 stage time; the battery, rotor phases
  and gusts advance alongside.
- Ground at NED z = 0 (sea level): resting there the vehicle does not move until the net force
  points up (thrust > weight); touching down clamps z, kills the downward velocity, and while it
  rests the horizontal velocity and rates decay (τ = 0.05 s) and roll/pitch level out.

Everything the kernel needs lives in one float64 buffer ``[state S_* | params P_* | work |
normals]`` (:func:`make_buffer`; the parameters packed by :func:`sim.world.make_params` from the
airframe, motor, battery, sensor and environment modules), so Python crosses into numba once per
control period: :func:`step_kernel` runs the substeps and returns the sensor sample (the sensor
formulas of :mod:`sim.sensors`, compiled here). All compiled code lives in this one module on
purpose: numba's on-disk cache does not notice edits to *other* modules that a cached function
calls, so tables and constants from elsewhere arrive as runtime parameters, never as globals.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from sim import battery as bat
from sim import motors

GRAVITY_MPS2 = 9.80665
GROUND_Z_M = 0.0
#: Time constant of the slide/rotation decay and the levelling while resting on the ground, s.
GROUND_DAMPING_TIME_S = 0.05
NOISE_PER_CALL = 16  # normals per kernel call: gyro 3, accel 3, baro 1, mag 3, gust 3, spare 3


class _Layout:
    def __init__(self) -> None:
        self.n = 0

    def __call__(self, k: int = 1) -> int:
        i = self.n
        self.n += k
        return i


_s = _Layout()
S_POS, S_VEL, S_QUAT, S_RATE = _s(3), _s(3), _s(4), _s(3)
NX = _s.n  # rigid-body states integrated by RK4
S_RPM, S_ANGLE, S_GUST, S_CMD = _s(4), _s(4), _s(3), _s(4)
S_USED_AH, S_VOLT, S_CURR, S_GROUND = _s(), _s(), _s(), _s()
S_NOISE_OFF, S_REJECTED = _s(), _s()  # next normal to use; count of fixed-up commands
S_N = _s.n

_p = _Layout()
P_MASS, P_G, P_JX, P_JY, P_JZ, P_JR = _p(), _p(), _p(), _p(), _p(), _p()
P_MX, P_MY, P_SPIN = _p(4), _p(4), _p(4)
P_CDH, P_CDV, P_RHO, P_COP, P_CRD = _p(), _p(), _p(), _p(), _p()
P_DT, P_LAG_AF, P_LAG_AH, P_INV_TAU, P_ETA, P_VREF = _p(), _p(), _p(), _p(), _p(), _p()
N_MAP, N_TAB, N_OCV = len(motors.MAP_PWM_US), len(motors.TABLE_RPM), len(bat.OCV_SOC)
P_MAP_PWM, P_MAP_RPM, P_K_RPM, P_K, P_W = _p(N_MAP), _p(N_MAP), _p(N_TAB), _p(N_TAB), _p(N_TAB)
P_CAP_AH, P_RINT, P_AVI_A, P_CELLS, P_SOC, P_OCV = _p(), _p(), _p(), _p(), _p(N_OCV), _p(N_OCV)
P_WIND, P_GUST_SIG, P_GUST_A, P_GUST_B, P_PUSH_F, P_PUSH_T = _p(3), _p(), _p(), _p(), _p(3), _p(3)
P_SIG_G, P_SIG_A, P_SIG_B, P_SIG_M, P_BIAS_G, P_BIAS_A = _p(), _p(), _p(), _p(), _p(3), _p(3)
P_VIB_C, P_VIB_Z, P_MAG = _p(), _p(), _p(3)
P_ISA_P0, P_ISA_K, P_ISA_E, P_ISA_T0, P_ISA_L, P_H_START = _p(), _p(), _p(), _p(), _p(), _p()
P_GROUND_Z, P_REST_A, P_LEVEL_A, P_SUBSTEPS = _p(), _p(), _p(), _p()
P_N = _p.n

_w = _Layout()
W_K1, W_K2, W_K3, W_K4, W_XT = _w(NX), _w(NX), _w(NX), _w(NX), _w(NX)
W_RPM, W_RPMD, W_WR = _w(12), _w(12), _w(18)  # rotor speed, its rate, wrench at 3 stage times
W_N = _w.n


def initial_state(p: np.ndarray, position_ned_m: tuple, yaw_rad: float) -> np.ndarray:
    """State at rest: full pack, rotors stopped, on the ground if at (or below) ground level."""
    s = np.zeros(S_N, dtype=np.float64)
    s[S_POS : S_POS + 3] = position_ned_m
    s[S_QUAT], s[S_QUAT + 3] = math.cos(yaw_rad / 2), math.sin(yaw_rad / 2)
    s[S_VOLT] = p[P_CELLS] * p[P_OCV + N_OCV - 1]
    s[S_CURR] = p[P_AVI_A]
    if s[S_POS + 2] >= p[P_GROUND_Z]:
        s[S_POS + 2], s[S_GROUND] = p[P_GROUND_Z], 1.0
    return s


# ---------------------------------------------------------------- compiled code -------------
_jit = numba.njit(cache=True, fastmath=False, error_model="numpy")


@_jit
def _interp(x, p, ox, oy, n):
    if x <= p[ox]:
        return p[oy]
    for i in range(1, n):
        if x <= p[ox + i]:
            x0 = p[ox + i - 1]
            return p[oy + i - 1] + (x - x0) / (p[ox + i] - x0) * (p[oy + i] - p[oy + i - 1])
    return p[oy + n - 1]


@_jit
def rpm_target(u, voltage_v, p):
    """Steady rotor speed, rpm, for a sanitized command ``u`` at ``voltage_v``."""
    pwm = p[P_MAP_PWM] + u * (p[P_MAP_PWM + N_MAP - 1] - p[P_MAP_PWM])
    return _interp(pwm, p, P_MAP_PWM, P_MAP_RPM, N_MAP) * max(voltage_v, 0.0) / p[P_VREF]


@_jit
def thrust_power(rpm, p):
    """(thrust N, electrical power W) of one rotor at ``rpm``: k(rpm)·rpm², W(rpm)."""
    r = max(rpm, 0.0)
    n = N_TAB
    r0, r1 = p[P_K_RPM], p[P_K_RPM + n - 1]
    if r <= r0:
        x = r / r0
        return p[P_K] * r * r, p[P_W] * x * x * x
    if r >= r1:
        x = r / r1
        return p[P_K + n - 1] * r * r, p[P_W + n - 1] * x * x * x
    i = 1
    while r > p[P_K_RPM + i]:
        i += 1
    lo = p[P_K_RPM + i - 1]
    f = (r - lo) / (p[P_K_RPM + i] - lo)
    k = p[P_K + i - 1] + f * (p[P_K + i] - p[P_K + i - 1])
    return k * r * r, p[P_W + i - 1] + f * (p[P_W + i] - p[P_W + i - 1])


@_jit
def _wrench(p, w, j):
    """Total thrust, motor torques, rotor momentum and power at stage j → w[W_WR + 6j ...]."""
    k = 2.0 * math.pi / 60.0
    t_sum = tx = ty = tz = hz = pw = 0.0
    for i in range(4):
        r = w[W_RPM + 4 * j + i]
        t, e = thrust_power(r, p)
        om = r * k
        q = p[P_ETA] * e / om if om > 1e-6 else 0.0
        s = p[P_SPIN + i]
        t_sum += t
        tx -= p[P_MY + i] * t
        ty += p[P_MX + i] * t
        tz -= s * (q + p[P_JR] * w[W_RPMD + 4 * j + i] * k)
        hz += s * p[P_JR] * om
        pw += e
    o = W_WR + 6 * j
    w[o], w[o + 1], w[o + 2], w[o + 3], w[o + 4], w[o + 5] = t_sum, tx, ty, tz, hz, pw


@_jit
def _rot(x):
    qw, qx, qy, qz = x[S_QUAT], x[S_QUAT + 1], x[S_QUAT + 2], x[S_QUAT + 3]
    return (
        1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qw * qz), 2 * (qx * qz + qw * qy),
        2 * (qx * qy + qw * qz), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qw * qx),
        2 * (qx * qz - qw * qy), 2 * (qy * qz + qw * qx), 1 - 2 * (qx * qx + qy * qy),
    )  # fmt: skip


@_jit
def _drag_body(x, p, wn, we, wd, thrust):
    """Aerodynamic drag in body axes, N, on the velocity relative to the air (wind NED m/s)."""
    return _drag_rot(x, p, wn, we, wd, _rot(x), thrust)


@_jit
def _drag_rot(x, p, wn, we, wd, r, thrust):
    """Body drag (quadratic) plus rotor drag: linear in the in-plane air velocity, scaled by
    the rotor speed (∝ √thrust), ``P_CRD`` N per m/s at hover thrust."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = r
    vn, ve, vd = x[S_VEL] - wn, x[S_VEL + 1] - we, x[S_VEL + 2] - wd
    u = r00 * vn + r10 * ve + r20 * vd
    v = r01 * vn + r11 * ve + r21 * vd
    ww = r02 * vn + r12 * ve + r22 * vd
    c = -0.5 * p[P_RHO] * math.sqrt(u * u + v * v + ww * ww)
    crd = 0.0
    if p[P_CRD] > 0.0:
        crd = -p[P_CRD] * math.sqrt(max(thrust, 0.0) / (p[P_MASS] * p[P_G]))
    return c * p[P_CDH] * u + crd * u, c * p[P_CDH] * v + crd * v, c * p[P_CDV] * ww


@_jit
def rigid_body_deriv(x, p, thrust, tx, ty, tz, hz, wn, we, wd, k):
    """d/dt of the 13 rigid-body states ``x`` → ``k``, given the motor wrench and the wind."""
    r = _rot(x)
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = r
    fx, fy, fz = _drag_rot(x, p, wn, we, wd, r, thrust)
    h = p[P_COP]
    mx, my, mz = tx + h * fy + p[P_PUSH_T], ty - h * fx + p[P_PUSH_T + 1], tz + p[P_PUSH_T + 2]
    fz -= thrust
    im = 1.0 / p[P_MASS]
    k[0], k[1], k[2] = x[S_VEL], x[S_VEL + 1], x[S_VEL + 2]
    k[3] = (r00 * fx + r01 * fy + r02 * fz + p[P_PUSH_F]) * im
    k[4] = (r10 * fx + r11 * fy + r12 * fz + p[P_PUSH_F + 1]) * im
    k[5] = (r20 * fx + r21 * fy + r22 * fz + p[P_PUSH_F + 2]) * im + p[P_G]
    qw, qx, qy, qz = x[S_QUAT], x[S_QUAT + 1], x[S_QUAT + 2], x[S_QUAT + 3]
    wp, wq, wr = x[S_RATE], x[S_RATE + 1], x[S_RATE + 2]
    k[6] = 0.5 * (-qx * wp - qy * wq - qz * wr)
    k[7] = 0.5 * (qw * wp + qy * wr - qz * wq)
    k[8] = 0.5 * (qw * wq - qx * wr + qz * wp)
    k[9] = 0.5 * (qw * wr + qx * wq - qy * wp)
    jx, jy, jz = p[P_JX], p[P_JY], p[P_JZ]
    k[10] = (mx + (jy - jz) * wq * wr - wq * hz) / jx
    k[11] = (my + (jz - jx) * wp * wr + wp * hz) / jy
    k[12] = (mz + (jx - jy) * wp * wq) / jz


@_jit
def _normalize_quat(s):
    n = math.sqrt(s[6] * s[6] + s[7] * s[7] + s[8] * s[8] + s[9] * s[9])
    for i in range(6, 10):
        s[i] /= n


@_jit
def _rest(s, p):
    """One substep resting on the ground: no sinking, decaying slide and rates, levelling."""
    a, dt = p[P_REST_A], p[P_DT]
    s[3] *= a
    s[4] *= a
    s[5] = 0.0
    s[0] += s[3] * dt
    s[1] += s[4] * dt
    s[2] = p[P_GROUND_Z]
    for i in range(10, 13):
        s[i] *= a
    qw, qx, qy, qz = s[6], s[7], s[8], s[9]
    yaw = math.atan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
    lw, lz = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    if lw * qw + lz * qz < 0.0:
        lw, lz = -lw, -lz
    b = p[P_LEVEL_A]
    s[6], s[7], s[8], s[9] = qw + b * (lw - qw), qx * (1 - b), qy * (1 - b), qz + b * (lz - qz)
    _normalize_quat(s)


@_jit
def rk4_substep(s, p, w, k1, k2, k3, k4, xt):
    """Advance the state ``s`` by one physics substep ``p[P_DT]`` (motors, body, battery)."""
    dt, volt = p[P_DT], s[S_VOLT]
    af, ah, it = p[P_LAG_AF], p[P_LAG_AH], p[P_INV_TAU]
    for i in range(4):
        tgt = rpm_target(s[S_CMD + i], volt, p)
        r0 = s[S_RPM + i] if it > 0.0 else tgt
        for j, r in enumerate((r0, tgt + (r0 - tgt) * ah, tgt + (r0 - tgt) * af)):
            w[W_RPM + 4 * j + i] = r
            w[W_RPMD + 4 * j + i] = (tgt - r) * it
    for j in range(3):
        _wrench(p, w, j)
    wn, we, wd = p[P_WIND] + s[S_GUST], p[P_WIND + 1] + s[S_GUST + 1], p[P_WIND + 2] + s[S_GUST + 2]
    o0, o1, o2 = W_WR, W_WR + 6, W_WR + 12
    rigid_body_deriv(s, p, w[o0], w[o0 + 1], w[o0 + 2], w[o0 + 3], w[o0 + 4], wn, we, wd, k1)
    if s[S_GROUND] > 0.5 and k1[5] < 0.0:
        s[S_GROUND] = 0.0  # net force points up: lift off
    if s[S_GROUND] > 0.5:
        _rest(s, p)
    else:
        for i in range(NX):
            xt[i] = s[i] + 0.5 * dt * k1[i]
        rigid_body_deriv(xt, p, w[o1], w[o1 + 1], w[o1 + 2], w[o1 + 3], w[o1 + 4], wn, we, wd, k2)
        for i in range(NX):
            xt[i] = s[i] + 0.5 * dt * k2[i]
        rigid_body_deriv(xt, p, w[o1], w[o1 + 1], w[o1 + 2], w[o1 + 3], w[o1 + 4], wn, we, wd, k3)
        for i in range(NX):
            xt[i] = s[i] + dt * k3[i]
        rigid_body_deriv(xt, p, w[o2], w[o2 + 1], w[o2 + 2], w[o2 + 3], w[o2 + 4], wn, we, wd, k4)
        for i in range(NX):
            s[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        _normalize_quat(s)
        if s[2] >= p[P_GROUND_Z]:  # touchdown: stop at the ground, no bounce
            s[2] = p[P_GROUND_Z]
            if s[5] >= 0.0:
                s[5] = 0.0
                s[S_GROUND] = 1.0
    k = 2.0 * math.pi / 60.0
    for i in range(4):
        r0, rh, r1 = w[W_RPM + i], w[W_RPM + 4 + i], w[W_RPM + 8 + i]
        s[S_RPM + i] = r1
        ang = s[S_ANGLE + i] + dt * k * (r0 + 4 * rh + r1) / 6.0
        s[S_ANGLE + i] = ang - 2 * math.pi if ang >= 2 * math.pi else ang
    current = (w[o0 + 5] + 4 * w[o1 + 5] + w[o2 + 5]) / 6.0 / max(volt, 0.1) + p[P_AVI_A]
    s[S_USED_AH] += current * dt / 3600.0
    soc = min(max(1.0 - s[S_USED_AH] / p[P_CAP_AH], 0.0), 1.0)
    ocv = p[P_CELLS] * _interp(soc, p, P_SOC, P_OCV, N_OCV)
    s[S_CURR], s[S_VOLT] = current, max(ocv - current * p[P_RINT], 0.0)


@_jit
def sample_sensors(s, p, noise, off):
    """Sensor readings at the current state: the SensorFrame fields accel_x … battery_current."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = _rot(s)
    g = p[P_G]
    if s[S_GROUND] > 0.5:  # the ground holds the vehicle: specific force = −gravity
        fx, fy, fz = -g * r20, -g * r21, -g * r22
    else:
        wn, we = p[P_WIND] + s[S_GUST], p[P_WIND + 1] + s[S_GUST + 1]
        t = 0.0
        for i in range(4):
            t += thrust_power(s[S_RPM + i], p)[0]
        dx, dy, dz = _drag_body(s, p, wn, we, p[P_WIND + 2] + s[S_GUST + 2], t)
        pn, pe, pd = p[P_PUSH_F], p[P_PUSH_F + 1], p[P_PUSH_F + 2]
        im = 1.0 / p[P_MASS]
        fx = (dx + r00 * pn + r10 * pe + r20 * pd) * im
        fy = (dy + r01 * pn + r11 * pe + r21 * pd) * im
        fz = (dz - t + r02 * pn + r12 * pe + r22 * pd) * im
    vc, vz = p[P_VIB_C], p[P_VIB_Z]
    for i in range(4):
        a, th = vc * s[S_RPM + i] ** 2, s[S_ANGLE + i]
        fx += a * math.cos(th)
        fy += a * math.sin(th)
        fz += vz * a * math.sin(th)
    sg, sa, sm = p[P_SIG_G], p[P_SIG_A], p[P_SIG_M]
    mn, me, md = p[P_MAG], p[P_MAG + 1], p[P_MAG + 2]
    alt = -s[S_POS + 2]
    alt_meas = alt + p[P_SIG_B] * noise[off + 6]
    return (
        fx + p[P_BIAS_A] + sa * noise[off + 3],
        fy + p[P_BIAS_A + 1] + sa * noise[off + 4],
        fz + p[P_BIAS_A + 2] + sa * noise[off + 5],
        s[S_RATE] + p[P_BIAS_G] + sg * noise[off],
        s[S_RATE + 1] + p[P_BIAS_G + 1] + sg * noise[off + 1],
        s[S_RATE + 2] + p[P_BIAS_G + 2] + sg * noise[off + 2],
        r00 * mn + r10 * me + r20 * md + sm * noise[off + 7],
        r01 * mn + r11 * me + r21 * md + sm * noise[off + 8],
        r02 * mn + r12 * me + r22 * md + sm * noise[off + 9],
        p[P_ISA_P0] * (1.0 - p[P_ISA_K] * alt_meas) ** p[P_ISA_E],
        alt_meas - p[P_H_START],
        p[P_ISA_T0] - p[P_ISA_L] * alt,
        s[S_VOLT],
        s[S_CURR],
    )


@_jit
def _set_command(s, i, c):
    """Store a sanitized command; return 1 if it had to be fixed (NaN/inf → 0, clamp)."""
    if not (c >= 0.0 and c <= 1.0):
        s[S_CMD + i] = 1.0 if (c > 1.0 and c < math.inf) else 0.0
        return 1
    s[S_CMD + i] = c
    return 0


def make_buffer(s: np.ndarray, p: np.ndarray, noise_n: int) -> np.ndarray:
    """One contiguous kernel buffer ``[state | params | work | noise]`` (fewer arguments to
    cross into numba = a faster call). Use :func:`split_buffer` for views of the parts."""
    buf = np.zeros(S_N + P_N + W_N + noise_n, dtype=np.float64)
    buf[:S_N], buf[S_N : S_N + P_N] = s, p
    return buf


def split_buffer(buf: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Views (state, params, noise) into a buffer from :func:`make_buffer`."""
    return buf[:S_N], buf[S_N : S_N + P_N], buf[S_N + P_N + W_N :]


@_jit
def _advance(s, p, w, noise, off, c0, c1, c2, c3):
    rejected = _set_command(s, 0, c0) + _set_command(s, 1, c1)
    s[S_REJECTED] += rejected + _set_command(s, 2, c2) + _set_command(s, 3, c3)
    a, b, sig = p[P_GUST_A], p[P_GUST_B], p[P_GUST_SIG]
    for i in range(3):
        s[S_GUST + i] = a * s[S_GUST + i] + b * sig * noise[off + 10 + i]
    k1, k2, k3 = w[W_K1 : W_K1 + NX], w[W_K2 : W_K2 + NX], w[W_K3 : W_K3 + NX]
    k4, xt = w[W_K4 : W_K4 + NX], w[W_XT : W_XT + NX]
    for _ in range(int(p[P_SUBSTEPS])):
        rk4_substep(s, p, w, k1, k2, k3, k4, xt)


@_jit
def _noise_offset(s, noise):
    off = int(s[S_NOISE_OFF])
    if off + NOISE_PER_CALL > noise.shape[0]:
        off = 0
    s[S_NOISE_OFF] = off + NOISE_PER_CALL
    return off


@_jit
def step_kernel(buf, c0, c1, c2, c3):
    """Hold commands c0..c3 for ``p[P_SUBSTEPS]`` substeps, then sample the sensors.

    ``buf`` comes from :func:`make_buffer`. Returns the SensorFrame fields ``accel_x_mps2`` …
    ``battery_current_a``. Consumes :data:`NOISE_PER_CALL` normals at ``s[S_NOISE_OFF]`` (the
    caller refills the block and resets the offset in time). Commands that are NaN/inf/out of
    range are fixed up and counted in ``s[S_REJECTED]``.
    """
    s, p = buf[:S_N], buf[S_N : S_N + P_N]
    w, noise = buf[S_N + P_N : S_N + P_N + W_N], buf[S_N + P_N + W_N :]
    off = _noise_offset(s, noise)
    _advance(s, p, w, noise, off, c0, c1, c2, c3)
    return sample_sensors(s, p, noise, off)


@_jit
def sample_kernel(buf):
    """Sample the sensors at the current state (no time passes); see :func:`step_kernel`."""
    s, p, noise = buf[:S_N], buf[S_N : S_N + P_N], buf[S_N + P_N + W_N :]
    return sample_sensors(s, p, noise, _noise_offset(s, noise))


_SIGS = (
    (step_kernel, "UniTuple(float64, 14)(float64[::1], float64, float64, float64, float64)"),
    (sample_kernel, "UniTuple(float64, 14)(float64[::1])"),
)


def warm_up() -> None:
    """Compile (or load from numba's cache) the kernels for their one float64 signature, then
    freeze them: other numeric argument types are converted, never compiled mid-flight."""
    for fn, sig in _SIGS:
        if not fn.signatures:
            fn.compile(sig)
            fn.disable_compile()
