"""Sensor models: IMU (gyro + accelerometer), barometer, magnetometer; the noise source.

What each sensor reads (the compiled sampler in :mod:`sim.dynamics` applies these formulas):

- **Gyro**, body FRD, rad/s: ``ω + bias + σ_g·n``; σ_g = 0.003 rad/s, bias per axis drawn once
  from the seed, uniform in ±0.003 rad/s.
- **Accelerometer**, body FRD, m/s²: specific force (non-gravitational force / mass; at rest,
  level: z = −9.81) ``+ bias + σ_a·n + vibration``; σ_a = 0.05 m/s², bias ±0.05 m/s². Vibration:
  every rotor adds a rotating imbalance at its rotation frequency, amplitude ∝ RPM², 0.15 m/s²
  per rotor at 5800 rpm (≈ hover) in the rotor plane (x, y) and half that on z; with the four
  rotors' random phases this is ≈ 0.3 m/s² RMS at hover. (No vibration is added to the gyro.)
- **Barometer**: ISA pressure at the true altitude plus an altitude-equivalent noise σ_b =
  0.05 m; ``pressure_alt_m`` is the altitude above the start point, up positive. The ground
  (NED z = 0) is at sea level; temperature is the ISA temperature (15 °C at sea level).
- **Magnetometer**, body FRD, gauss: a fixed earth field (0.5 gauss, inclination 60° down,
  declination 0°) rotated into the body, plus σ_m = 0.005 gauss.

``noise=False`` (in :class:`SensorSpec` via :meth:`SensorSpec.quiet`) turns off noise, bias and
vibration together.

Random numbers: :class:`NoiseStream` owns blocks of standard normals drawn from the
Simulation's ``numpy.random.Generator``; the kernel reads a fixed number per control period at an
offset. No global random state: two Simulations never share a stream.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

SEA_LEVEL_PRESSURE_PA = 101325.0
SEA_LEVEL_TEMPERATURE_C = 15.0
ISA_LAPSE_K_PER_M = 0.0065
ISA_K = 2.25577e-5
ISA_EXP = 5.25588


@dataclass(frozen=True)
class SensorSpec:
    """Noise figures and fields of the simulated sensors (units in the names)."""

    gyro_noise_rps: float = 0.003
    gyro_bias_max_rps: float = 0.003
    accel_noise_mps2: float = 0.05
    accel_bias_max_mps2: float = 0.05
    vibration_mps2_per_rotor: float = 0.15
    vibration_reference_rpm: float = 5800.0
    vibration_z_ratio: float = 0.5
    baro_noise_m: float = 0.05
    mag_field_gauss: float = 0.5
    mag_inclination_deg: float = 60.0
    mag_declination_deg: float = 0.0
    mag_noise_gauss: float = 0.005

    def quiet(self) -> SensorSpec:
        """The same sensors without noise, bias or vibration."""
        return replace(
            self,
            gyro_noise_rps=0.0,
            gyro_bias_max_rps=0.0,
            accel_noise_mps2=0.0,
            accel_bias_max_mps2=0.0,
            vibration_mps2_per_rotor=0.0,
            baro_noise_m=0.0,
            mag_noise_gauss=0.0,
        )

    @property
    def vibration_coeff_mps2_per_rpm2(self) -> float:
        return self.vibration_mps2_per_rotor / self.vibration_reference_rpm**2


def isa_pressure_pa(altitude_m: float) -> float:
    """ISA static pressure at geometric ``altitude_m`` above sea level (troposphere), Pa."""
    return SEA_LEVEL_PRESSURE_PA * (1.0 - ISA_K * altitude_m) ** ISA_EXP


def isa_altitude_m(pressure_pa: float) -> float:
    """Inverse of :func:`isa_pressure_pa`, m."""
    return (1.0 - (pressure_pa / SEA_LEVEL_PRESSURE_PA) ** (1.0 / ISA_EXP)) / ISA_K


def isa_temperature_c(altitude_m: float) -> float:
    return SEA_LEVEL_TEMPERATURE_C - ISA_LAPSE_K_PER_M * altitude_m


def mag_field_ned_gauss(spec: SensorSpec) -> tuple[float, float, float]:
    """Earth field in NED, gauss (inclination positive = pointing down, as in the north)."""
    inc = math.radians(spec.mag_inclination_deg)
    dec = math.radians(spec.mag_declination_deg)
    h = spec.mag_field_gauss * math.cos(inc)
    return (h * math.cos(dec), h * math.sin(dec), spec.mag_field_gauss * math.sin(inc))


@dataclass(frozen=True)
class SensorBiases:
    """Constant per-axis biases, drawn once per Simulation."""

    gyro_rps: tuple[float, float, float] = (0.0, 0.0, 0.0)
    accel_mps2: tuple[float, float, float] = (0.0, 0.0, 0.0)


def draw_biases(rng: np.random.Generator, spec: SensorSpec) -> SensorBiases:
    """Uniform biases within the spec's limits (always draws 6 numbers, so streams line up)."""
    u = rng.uniform(-1.0, 1.0, 6)
    g = tuple(float(x) * spec.gyro_bias_max_rps for x in u[:3])
    a = tuple(float(x) * spec.accel_bias_max_mps2 for x in u[3:])
    return SensorBiases(gyro_rps=g, accel_mps2=a)  # type: ignore[arg-type]


class NoiseStream:
    """Blocks of standard normals for the kernel: ``per_call`` numbers per control period.

    ``take()`` returns the offset of the next ``per_call`` numbers in :attr:`buffer`, refilling
    the block (in place, same array — it may be a view into the kernel's buffer) from the
    generator when it is used up.
    """

    def __init__(
        self,
        rng: np.random.Generator,
        per_call: int,
        calls_per_block: int = 4096,
        buffer: np.ndarray | None = None,
    ) -> None:
        self.rng = rng
        self.per_call = per_call
        self.calls_per_block = calls_per_block
        if buffer is None:
            buffer = np.empty(per_call * calls_per_block, dtype=np.float64)
        if buffer.shape != (per_call * calls_per_block,) or not buffer.flags.c_contiguous:
            raise ValueError("buffer must be a contiguous float64 array of per_call × calls")
        self.buffer = buffer
        self.limit = self.buffer.size - per_call
        self.offset = 0
        self.refill()

    def refill(self) -> None:
        self.rng.standard_normal(out=self.buffer)
        self.offset = 0

    def take(self) -> int:
        off = self.offset
        if off > self.limit:
            self.refill()
            off = 0
        self.offset = off + self.per_call
        return off
