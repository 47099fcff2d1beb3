"""The sim link's data, in SI units: what HIL_SENSOR and friends carry.

The simulator produces a :class:`SensorFrame` every control period; the autopilot's
``Vehicle.step`` consumes it. In-process the frame is handed over directly; over UDP it is packed
into ``HIL_SENSOR`` (body FRD, accel m/s² specific force, gyro rad/s, ``abs_pressure`` hPa,
``pressure_alt`` m). Battery voltage and current travel with it (over UDP in a separate message).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

# HIL_SENSOR.fields_updated bits (MAVLink HIL_SENSOR_UPDATED_FLAGS).
FIELD_ACCEL = 0b111
FIELD_GYRO = 0b111 << 3
FIELD_MAG = 0b111 << 6
FIELD_ABS_PRESSURE = 1 << 9
FIELD_PRESSURE_ALT = 1 << 11
FIELD_TEMPERATURE = 1 << 12
FIELDS_IMU_BARO = FIELD_ACCEL | FIELD_GYRO | FIELD_ABS_PRESSURE | FIELD_PRESSURE_ALT
FIELDS_ALL = FIELDS_IMU_BARO | FIELD_MAG | FIELD_TEMPERATURE


@dataclass(slots=True)
class SensorFrame:
    """One sensor sample at ``time_us`` (sim clock, µs).

    Body frame is FRD. ``accel_*_mps2`` is specific force (at rest, level: z = -9.81).
    ``gyro_*_rps`` is body rate in rad/s. ``mag_*_gauss`` is the body-frame magnetic field
    (only meaningful when ``fields_updated & FIELD_MAG``). ``pressure_alt_m`` is the barometric
    altitude above the take-off point, up positive. ``battery_*`` is the pack at its terminals.
    """

    time_us: int = 0
    accel_x_mps2: float = 0.0
    accel_y_mps2: float = 0.0
    accel_z_mps2: float = -9.80665
    gyro_x_rps: float = 0.0
    gyro_y_rps: float = 0.0
    gyro_z_rps: float = 0.0
    mag_x_gauss: float = 0.0
    mag_y_gauss: float = 0.0
    mag_z_gauss: float = 0.0
    abs_pressure_hpa: float = 1013.25
    pressure_alt_m: float = 0.0
    temperature_c: float = 20.0
    battery_voltage_v: float = 16.8
    battery_current_a: float = 0.0
    fields_updated: int = FIELDS_IMU_BARO


# --- the sim link on the wire (MAVLink 2, ArduPilot dialect) --------------------------------
# HIL_ACTUATOR_CONTROLS.flags bit 0: the sim runs in lockstep (MAVLink HIL_ACTUATOR_CONTROLS_FLAGS).
ACTUATOR_FLAG_LOCKSTEP = 1
# HIL_ACTUATOR_CONTROLS.mode carries MAV_MODE_FLAG bits; this one is "armed".
MODE_FLAG_SAFETY_ARMED = 128
# The sim's battery travels in a BATTERY_STATUS message with this id.
SIM_BATTERY_ID = 0
# Disturbances the autopilot relays from the ground to the sim (docs/architecture.md §3).
CMD_SIM_PUSH = 31010  # MAV_CMD_USER_1: p1..3 force N (NED), p4 duration s, p5..7 torque N·m (body)
CMD_SIM_WIND = 31011  # MAV_CMD_USER_2: p1 speed m/s, p2 direction (deg, from), p3 gust m/s
# MAV_CMD_USER_3: the pilot's transmitter: p1..p5 ch1..ch5 µs (0 or NaN: unchanged), p6 1 = off
CMD_SIM_RC = 31012
CMD_SIM_GPS = 31013  # MAV_CMD_USER_4: the GPS: p1 1 = lost (no fix), 0 = back
# MAV_CMD_USER_5: a battery fault: p1 volts the pack reads low by (0 = no fault; the motors keep
# the true voltage: a sensing fault, so a test can trigger the battery failsafe at will)
CMD_SIM_BATTERY = 31014
SIM_COMMANDS = (CMD_SIM_PUSH, CMD_SIM_WIND, CMD_SIM_RC, CMD_SIM_GPS, CMD_SIM_BATTERY)


def sensor_frame_to_hil_sensor(mav: Any, f: SensorFrame) -> Any:
    """The ``HIL_SENSOR`` message for a frame (``mav`` is a pymavlink ``MAVLink`` object)."""
    return mav.hil_sensor_encode(
        f.time_us,
        f.accel_x_mps2,
        f.accel_y_mps2,
        f.accel_z_mps2,
        f.gyro_x_rps,
        f.gyro_y_rps,
        f.gyro_z_rps,
        f.mag_x_gauss,
        f.mag_y_gauss,
        f.mag_z_gauss,
        f.abs_pressure_hpa,
        0.0,
        f.pressure_alt_m,
        f.temperature_c,
        f.fields_updated,
        0,
    )


def hil_sensor_to_sensor_frame(
    m: Any, battery_voltage_v: float, battery_current_a: float
) -> SensorFrame:
    """A frame from a received ``HIL_SENSOR`` plus the last battery reading."""
    return SensorFrame(
        m.time_usec,
        m.xacc,
        m.yacc,
        m.zacc,
        m.xgyro,
        m.ygyro,
        m.zgyro,
        m.xmag,
        m.ymag,
        m.zmag,
        m.abs_pressure,
        m.pressure_alt,
        m.temperature,
        battery_voltage_v,
        battery_current_a,
        m.fields_updated,
    )


ESC_PWM_MIN_US = 1100.0  # the ESCs' calibration (the actuator contract), not a parameter
ESC_PWM_SPAN_US = 800.0


def motor_commands_from_pwm(pwm_us: tuple[float, ...]) -> list[float]:
    """HIL_ACTUATOR_CONTROLS.controls[0..3] = (pwm − 1100)/800 ∈ [0, 1] (docs/architecture.md §3), 16 long."""
    controls = [(p - ESC_PWM_MIN_US) / ESC_PWM_SPAN_US for p in pwm_us]
    return controls + [0.0] * (16 - len(controls))


# --- GPS -------------------------------------------------------------------------------------
EARTH_RADIUS_M = 6_378_137.0  # flat earth around a reference point (both ends use this)
GPS_FIX_NONE = 1  # HIL_GPS / GPS_RAW_INT fix_type: 0-1 no fix, 2 2D, 3 3D
GPS_FIX_3D = 3


@dataclass(slots=True)
class GpsFix:
    """One GPS solution as the receiver reports it at ``time_us`` (its arrival, sim clock).

    Position WGS84 degrees and metres AMSL, velocity NED m/s, ``hdop``/``vdop`` unitless,
    ``fix_type`` as MAVLink's GPS_FIX_TYPE. What it describes is ``lag`` old (the receiver's
    latency: the vehicle compensates with ``EST_GPS_DELAY``)."""

    time_us: int = 0
    fix_type: int = GPS_FIX_NONE
    lat_deg: float = 0.0
    lon_deg: float = 0.0
    alt_m: float = 0.0
    vn_mps: float = 0.0
    ve_mps: float = 0.0
    vd_mps: float = 0.0
    hdop: float = 99.99
    vdop: float = 99.99
    satellites: int = 0


def _clamp_i16(v: float) -> int:
    return 0 if v != v else max(-32767, min(32767, round(v)))


def gps_fix_wire(g: GpsFix) -> tuple[int, int, int, int, int, int, int, int, int, int]:
    """A fix in MAVLink's GPS units: lat, lon (degE7), alt (mm), eph, epv (DOP·100), ground
    speed, vn, ve, vd (cm/s), course over ground (cdeg; 0 below 5 cm/s)."""
    ground = math.hypot(g.vn_mps, g.ve_mps)
    cog = (
        round(math.degrees(math.atan2(g.ve_mps, g.vn_mps)) * 100.0) % 36000 if ground > 0.05 else 0
    )
    return (
        round(g.lat_deg * 1e7), round(g.lon_deg * 1e7), round(g.alt_m * 1000.0),
        min(round(g.hdop * 100), 65535), min(round(g.vdop * 100), 65535),
        min(round(ground * 100.0), 65534), _clamp_i16(g.vn_mps * 100.0),
        _clamp_i16(g.ve_mps * 100.0), _clamp_i16(g.vd_mps * 100.0), cog,
    )  # fmt: skip


def gps_fix_to_hil_gps(mav: Any, g: GpsFix) -> Any:
    """``HIL_GPS`` for a fix (units: :func:`gps_fix_wire`)."""
    return mav.hil_gps_encode(g.time_us, g.fix_type, *gps_fix_wire(g), g.satellites)


def hil_gps_to_gps_fix(m: Any, time_us: int) -> GpsFix:
    """The fix a received ``HIL_GPS`` carries, stamped ``time_us`` (its arrival)."""
    return GpsFix(
        time_us, int(m.fix_type), m.lat * 1e-7, m.lon * 1e-7, m.alt * 1e-3, m.vn * 0.01,
        m.ve * 0.01, m.vd * 0.01, m.eph * 0.01 if m.eph != 65535 else 99.99,
        m.epv * 0.01 if m.epv != 65535 else 99.99, int(m.satellites_visible),
    )  # fmt: skip
