"""Wind, gusts and scheduled pushes acting on the vehicle.

- **Steady wind**: a horizontal NED vector from a speed (m/s) and the direction it blows *from*
  (degrees, 0 = from north, 90 = from east), as a weather report gives it.
- **Gusts**: on each NED axis a first-order filtered white noise (a Dryden-like turbulence with
  one time constant, :data:`GUST_TIME_CONSTANT_S` = 1.5 s) whose RMS is the gust amplitude. The
  discrete update over ``dt_s`` is exact: ``g ← a·g + σ·√(1−a²)·n`` with ``a = exp(−dt/τ)`` and
  ``n`` a standard normal, so the stationary RMS is ``σ`` at any step size. It starts at zero.
- **Pushes** (the paper's push experiment): a force (N, NED) and a torque (N·m, body) held from a
  start time for a duration. Pushes overlap by summation. The simulator evaluates them once per
  control period (at its start), so a push lasts a whole number of control periods.

Random numbers come from the caller (the Simulation owns one ``numpy.random.Generator``): the
model is deterministic given the seed. :class:`GustModel` is the pure-Python reference of the
gust filter that :mod:`sim.dynamics` runs compiled.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

GUST_TIME_CONSTANT_S = 1.5

Vec3 = tuple[float, float, float]


def wind_vector_ned(speed_mps: float, from_deg: float) -> Vec3:
    """Steady wind velocity (NED, m/s) for a wind of ``speed_mps`` blowing from ``from_deg``."""
    a = math.radians(from_deg)
    return (-speed_mps * math.cos(a), -speed_mps * math.sin(a), 0.0)


def gust_coefficients(dt_s: float, time_constant_s: float = GUST_TIME_CONSTANT_S) -> tuple:
    """(a, b) of ``g ← a·g + b·σ·n`` for one step of ``dt_s``."""
    a = math.exp(-dt_s / time_constant_s)
    return a, math.sqrt(max(1.0 - a * a, 0.0))


@dataclass
class GustModel:
    """Reference gust filter, three independent axes (NED, m/s)."""

    rms_mps: float
    seed: int = 0
    time_constant_s: float = GUST_TIME_CONSTANT_S
    state_ned_mps: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])

    def __post_init__(self) -> None:
        self._rng = np.random.default_rng(self.seed)

    def step(self, dt_s: float) -> Vec3:
        a, b = gust_coefficients(dt_s, self.time_constant_s)
        n = self._rng.standard_normal(3)
        for i in range(3):
            self.state_ned_mps[i] = a * self.state_ned_mps[i] + b * self.rms_mps * float(n[i])
        s = self.state_ned_mps
        return (s[0], s[1], s[2])


@dataclass(frozen=True)
class Push:
    """A force (NED, N) and torque (body FRD, N·m) held for ``start_us <= t < end_us``."""

    start_us: int
    end_us: int
    force_ned_n: Vec3 = (0.0, 0.0, 0.0)
    torque_body_nm: Vec3 = (0.0, 0.0, 0.0)

    def active(self, time_us: int) -> bool:
        return self.start_us <= time_us < self.end_us


def _vec3(v: tuple | list, name: str) -> Vec3:
    if len(v) != 3:
        raise ValueError(f"{name} needs 3 components, got {len(v)}")
    out = (float(v[0]), float(v[1]), float(v[2]))
    if not all(math.isfinite(c) for c in out):
        raise ValueError(f"{name} must be finite, got {out}")
    return out


@dataclass
class Environment:
    """Wind settings and the push schedule of one simulation."""

    wind_speed_mps: float = 0.0
    wind_from_deg: float = 0.0
    gust_mps: float = 0.0
    gust_time_constant_s: float = GUST_TIME_CONSTANT_S
    pushes: list[Push] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.set_wind(self.wind_speed_mps, self.wind_from_deg, self.gust_mps)

    def set_wind(self, speed_mps: float, from_deg: float, gust_mps: float) -> None:
        vals = (float(speed_mps), float(from_deg), float(gust_mps))
        if not all(math.isfinite(v) for v in vals) or vals[0] < 0.0 or vals[2] < 0.0:
            raise ValueError(f"wind needs finite speed >= 0, direction, gust >= 0; got {vals}")
        self.wind_speed_mps, self.wind_from_deg, self.gust_mps = vals

    @property
    def wind_ned_mps(self) -> Vec3:
        return wind_vector_ned(self.wind_speed_mps, self.wind_from_deg)

    def schedule_push(
        self,
        start_us: int,
        duration_s: float,
        force_ned_n: tuple | list = (0.0, 0.0, 0.0),
        torque_body_nm: tuple | list = (0.0, 0.0, 0.0),
    ) -> Push:
        """Add a push starting at ``start_us`` (sim clock) lasting ``duration_s``."""
        if not (math.isfinite(duration_s) and duration_s >= 0.0):
            raise ValueError(f"duration_s must be finite and >= 0, got {duration_s}")
        push = Push(
            start_us=int(start_us),
            end_us=int(start_us) + round(duration_s * 1e6),
            force_ned_n=_vec3(force_ned_n, "force_ned_n"),
            torque_body_nm=_vec3(torque_body_nm, "torque_body_nm"),
        )
        self.pushes.append(push)
        return push

    def push_at(self, time_us: int) -> tuple[Vec3, Vec3]:
        """Summed (force NED N, torque body N·m) of the pushes active at ``time_us``."""
        f = [0.0, 0.0, 0.0]
        t = [0.0, 0.0, 0.0]
        for p in self.pushes:
            if p.active(time_us):
                for i in range(3):
                    f[i] += p.force_ned_n[i]
                    t[i] += p.torque_body_nm[i]
        return (f[0], f[1], f[2]), (t[0], t[1], t[2])

    def prune(self, time_us: int) -> None:
        """Forget pushes that have ended by ``time_us``."""
        self.pushes = [p for p in self.pushes if p.end_us > time_us]
