"""The sim link's data, in SI units: what HIL_SENSOR and friends carry.

The simulator produces a :class:`SensorFrame` every control period; the autopilot's
``Vehicle.step`` consumes it. In-process the frame is handed over directly; over UDP it is packed
into ``HIL_SENSOR`` (body FRD, accel m/s² specific force, gyro rad/s, ``abs_pressure`` hPa,
``pressure_alt`` m). Battery voltage and current travel with it (over UDP in a separate message).
"""

from __future__ import annotations

from dataclasses import dataclass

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
