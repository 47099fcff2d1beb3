"""DJI 2212 920 KV motor + 9443 prop model, from the paper's Table 4 (Eagle Tree eLogger).

Command convention (sim link): ``u = (pwm_us - 1100) / 800`` in [0, 1]. The model chain is

1. **static speed map** PWM → RPM: piecewise-linear through Table 4 with (1100 µs, 0 rpm) added,
   scaled by ``battery_voltage_v / 16.3`` (the ESC sets a duty cycle; the table was measured at
   ≈16.3 V, so the rotor speed at a given PWM follows the pack voltage).
2. **first-order lag** on RPM, time constant :data:`MOTOR_TIME_CONSTANT_S`, integrated exactly
   (``exp``) per physics substep; it can be switched off (rotor speed follows the command).
3. **thrust** ``T = k(rpm) · rpm²`` with the thrust coefficient ``k = T/RPM²`` interpolated
   piecewise-linearly in RPM between the table points and held constant outside. ``T`` is never
   negative (the paper's linear fit goes negative below ≈3700 rpm; it is not used).
4. **electrical power** ``W(rpm)`` interpolated from the table, ∝ RPM³ below the first point and
   above the last one; motor current ``W / battery_voltage_v``.
5. **reaction torque** ``Q = η · W / ω`` with η = :data:`SHAFT_EFFICIENCY` = 0.7 (electrical to
   shaft power). That gives Q/T ≈ 0.016 m around hover, typical of 9–10" props.

The functions here are plain Python scalar reference implementations (for tests and docs). The
compiled kernel in :mod:`sim.dynamics` implements the same formulas on the tables packed into its
parameter array by :func:`sim.dynamics.make_params`; a test cross-checks the two.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from sim.airframe import Airframe
    from sim.battery import BatterySpec

# ---- Table 4 (throttle 25/50/75/100 %) -------------------------------------------------------
TABLE_PWM_US: tuple[float, ...] = (1300.0, 1500.0, 1700.0, 1900.0)
TABLE_VOLTAGE_V: tuple[float, ...] = (16.34, 16.34, 16.16, 15.88)
TABLE_CURRENT_A: tuple[float, ...] = (1.20, 2.97, 7.07, 13.58)
TABLE_POWER_W: tuple[float, ...] = (20.0, 49.0, 114.0, 216.0)
TABLE_RPM: tuple[float, ...] = (4202.0, 6162.0, 8175.0, 9596.0)
TABLE_THRUST_G: tuple[float, ...] = (139.0, 357.0, 705.0, 1034.0)
TABLE_THRUST_N: tuple[float, ...] = (1.36359, 3.50217, 6.91605, 10.14354)

#: Thrust coefficient k = T / RPM² at each table point, N/rpm².
TABLE_THRUST_COEFF_N_PER_RPM2: tuple[float, ...] = tuple(
    t / (r * r) for t, r in zip(TABLE_THRUST_N, TABLE_RPM, strict=True)
)

#: Static PWM → RPM map: the table plus (1100 µs, 0 rpm).
MAP_PWM_US: tuple[float, ...] = (1100.0, *TABLE_PWM_US)
MAP_RPM: tuple[float, ...] = (0.0, *TABLE_RPM)

PWM_MIN_US = 1100.0
PWM_MAX_US = 1900.0
PWM_RANGE_US = PWM_MAX_US - PWM_MIN_US
#: Pack voltage at which Table 4 was measured, V.
TABLE_REFERENCE_VOLTAGE_V = 16.3
#: Electrical → shaft power efficiency used for the reaction torque.
SHAFT_EFFICIENCY = 0.7
#: Rotor speed lag (motor + ESC + prop), s. Typical for 9–10" props on 2212 motors.
MOTOR_TIME_CONSTANT_S = 0.03

RPM_TO_RAD_S = 2.0 * math.pi / 60.0

# Numpy copies for vectorised use (analysis, plots) and for packing into the kernel parameters.
MAP_PWM_US_ARRAY = np.array(MAP_PWM_US, dtype=np.float64)
MAP_RPM_ARRAY = np.array(MAP_RPM, dtype=np.float64)
TABLE_RPM_ARRAY = np.array(TABLE_RPM, dtype=np.float64)
TABLE_THRUST_COEFF_ARRAY = np.array(TABLE_THRUST_COEFF_N_PER_RPM2, dtype=np.float64)
TABLE_POWER_W_ARRAY = np.array(TABLE_POWER_W, dtype=np.float64)
for _a in (MAP_PWM_US_ARRAY, MAP_RPM_ARRAY, TABLE_RPM_ARRAY, TABLE_THRUST_COEFF_ARRAY):
    _a.setflags(write=False)
TABLE_POWER_W_ARRAY.setflags(write=False)


@dataclass(frozen=True)
class MotorParams:
    """Motor model options: lag time constant (s), lag on/off, shaft efficiency, table voltage."""

    time_constant_s: float = MOTOR_TIME_CONSTANT_S
    lag: bool = True
    shaft_efficiency: float = SHAFT_EFFICIENCY
    reference_voltage_v: float = TABLE_REFERENCE_VOLTAGE_V


def _interp(x: float, xs: tuple[float, ...], ys: tuple[float, ...]) -> float:
    """Piecewise-linear interpolation, held constant outside ``xs`` (ascending)."""
    if x <= xs[0]:
        return ys[0]
    for i in range(1, len(xs)):
        if x <= xs[i]:
            f = (x - xs[i - 1]) / (xs[i] - xs[i - 1])
            return ys[i - 1] + f * (ys[i] - ys[i - 1])
    return ys[-1]


def sanitize_command(u: float) -> tuple[float, bool]:
    """Return ``(u in [0, 1], rejected)``. NaN/inf → 0, out of range → clamped; both rejected."""
    try:
        u = float(u)
    except (TypeError, ValueError):
        return 0.0, True
    if not math.isfinite(u):
        return 0.0, True
    if u < 0.0:
        return 0.0, True
    if u > 1.0:
        return 1.0, True
    return u, False


def pwm_us_from_command(u: float) -> float:
    """Normalized command [0, 1] → PWM pulse width, µs (1100..1900)."""
    return PWM_MIN_US + PWM_RANGE_US * sanitize_command(u)[0]


def command_from_pwm_us(pwm_us: float) -> float:
    """PWM pulse width, µs → normalized command, clamped to [0, 1]."""
    return sanitize_command((pwm_us - PWM_MIN_US) / PWM_RANGE_US)[0]


def rpm_target_from_command(
    u: float, battery_voltage_v: float = TABLE_REFERENCE_VOLTAGE_V
) -> float:
    """Steady-state rotor speed, rpm, for command ``u`` at pack voltage ``battery_voltage_v``."""
    rpm = _interp(pwm_us_from_command(u), MAP_PWM_US, MAP_RPM)
    return rpm * max(battery_voltage_v, 0.0) / TABLE_REFERENCE_VOLTAGE_V


def thrust_coeff_n_per_rpm2(rpm: float) -> float:
    """Thrust coefficient k(rpm) = T/RPM², N/rpm², interpolated in RPM between table points."""
    return _interp(rpm, TABLE_RPM, TABLE_THRUST_COEFF_N_PER_RPM2)


def thrust_n_from_rpm(rpm: float) -> float:
    """Static thrust of one rotor, N (≥ 0)."""
    rpm = max(rpm, 0.0)
    return thrust_coeff_n_per_rpm2(rpm) * rpm * rpm


def power_w_from_rpm(rpm: float) -> float:
    """Electrical power of one motor, W: table interpolation, ∝ RPM³ outside the table."""
    rpm = max(rpm, 0.0)
    r0, r1 = TABLE_RPM[0], TABLE_RPM[-1]
    if rpm <= r0:
        return TABLE_POWER_W[0] * (rpm / r0) ** 3
    if rpm >= r1:
        return TABLE_POWER_W[-1] * (rpm / r1) ** 3
    return _interp(rpm, TABLE_RPM, TABLE_POWER_W)


def current_a_from_rpm(rpm: float, battery_voltage_v: float) -> float:
    """Battery current drawn by one motor, A."""
    return power_w_from_rpm(rpm) / max(battery_voltage_v, 1e-3)


def reaction_torque_nm_from_rpm(rpm: float, shaft_efficiency: float = SHAFT_EFFICIENCY) -> float:
    """Aerodynamic drag torque of one prop, N·m (magnitude): η·W/ω."""
    omega = max(rpm, 0.0) * RPM_TO_RAD_S
    if omega < 1e-6:
        return 0.0
    return shaft_efficiency * power_w_from_rpm(rpm) / omega


def lag_step_rpm(rpm: float, target_rpm: float, dt_s: float, time_constant_s: float) -> float:
    """Exact first-order lag update over ``dt_s``; ``time_constant_s <= 0`` means no lag."""
    if time_constant_s <= 0.0:
        return target_rpm
    return target_rpm + (rpm - target_rpm) * math.exp(-dt_s / time_constant_s)


def hover_command(
    weight_n_per_motor: float, battery_voltage_v: float = TABLE_REFERENCE_VOLTAGE_V
) -> float:
    """Command giving ``weight_n_per_motor`` thrust at ``battery_voltage_v`` (bisection)."""
    lo, hi = 0.0, 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if thrust_n_from_rpm(rpm_target_from_command(mid, battery_voltage_v)) < weight_n_per_motor:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def hover_point(airframe: Airframe, pack: BatterySpec) -> tuple[float, float, float]:
    """(command, rpm, terminal voltage V) of an open-loop hover with a full pack: thrust =
    weight/4 per rotor, including the pack's sag under the hover current (fixed-point iteration).
    """
    volt = full = pack.full_voltage_v
    u = rpm = 0.0
    for _ in range(30):
        u = hover_command(airframe.weight_n / 4.0, volt)
        rpm = rpm_target_from_command(u, volt)
        amps = 4.0 * current_a_from_rpm(rpm, volt) + pack.avionics_current_a
        volt = full - amps * pack.internal_resistance_ohm
    return u, rpm, volt


def axis_torque_per_us_nm(airframe: Airframe, pack: BatterySpec) -> tuple[float, float, float]:
    """(roll, pitch, yaw) torque, N·m, per µs of mixer differential around hover.

    With the mixer's unit factors (each motor ±1 µs per µs of axis command, ArduCopter X) roll
    and pitch give ``4·(l/√2)·dT/dpwm`` and yaw ``4·dQ/dpwm`` (steady state, without the rotors'
    spin-up transient); local slopes by a ±1 µs central difference at the hover point.
    """
    u, _, volt = hover_point(airframe, pack)
    du = 1.0 / PWM_RANGE_US
    r_hi, r_lo = rpm_target_from_command(u + du, volt), rpm_target_from_command(u - du, volt)
    dt_dus = (thrust_n_from_rpm(r_hi) - thrust_n_from_rpm(r_lo)) / 2.0
    dq_dus = (reaction_torque_nm_from_rpm(r_hi) - reaction_torque_nm_from_rpm(r_lo)) / 2.0
    arm = airframe.arm_length_m / math.sqrt(2.0)
    return 4.0 * arm * dt_dus, 4.0 * arm * dt_dus, 4.0 * dq_dus
