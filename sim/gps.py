"""The simulated GPS receiver: truth → :class:`~protocol.hil.GpsFix` with a receiver's errors.

Pure and seeded (its own ``numpy`` generator, so turning GPS errors on or off never changes the
other sensors' noise). Every ``1/rate_hz`` of sim time the receiver measures the true position
and velocity and reports the solution ``lag_ms`` later, with:

* white noise on position (``noise_h_m`` north/east, ``noise_v_m`` up) and velocity
  (``noise_vel_mps``);
* a slow random walk of the position error (``walk_m_per_sqrt_s``, per axis, pulled back with a
  ``walk_tau_s`` time constant so it stays bounded as a real receiver's error does): ~0.1 m of
  drift a minute, 0.09 m RMS per axis in the long run — a good receiver in open sky;
* fix type, satellites and HDOP/VDOP of a good open-sky fix;
* an optional glitch (a position jump of ``glitch_offset_ne_m`` for ``glitch_s`` seconds from
  ``glitch_at_s``) and a GPS loss (no fix, 0 satellites, from ``loss_at_s`` for ``loss_s``
  seconds; ``inf`` = for good), both on the sim clock; :meth:`GpsModel.set_lost` does it live.

Positions are flat-earth around ``home`` (lat deg, lon deg, alt m AMSL) with the radius in
:data:`protocol.hil.EARTH_RADIUS_M`; the vehicle converts back the same way.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from protocol.hil import EARTH_RADIUS_M, GPS_FIX_3D, GPS_FIX_NONE, GpsFix

DEFAULT_HOME = (47.397742, 8.545594, 488.0)  # lat deg, lon deg, alt m AMSL: a flat field


@dataclass
class GpsSpec:
    """The receiver's behaviour (units in the names); :meth:`perfect` has no errors at all."""

    rate_hz: float = 10.0
    lag_ms: float = 150.0
    noise_h_m: float = 0.25
    noise_v_m: float = 0.4
    noise_vel_mps: float = 0.05
    walk_m_per_sqrt_s: float = 0.012
    walk_tau_s: float = 120.0
    satellites: int = 14
    hdop: float = 0.8
    vdop: float = 1.2
    glitch_at_s: float = math.inf
    glitch_s: float = 0.0
    glitch_offset_ne_m: tuple[float, float] = (0.0, 0.0)
    loss_at_s: float = math.inf
    loss_s: float = math.inf

    def perfect(self) -> GpsSpec:
        """The same receiver (rate, lag, glitch, loss) with no noise or walk."""
        return GpsSpec(
            self.rate_hz, self.lag_ms, 0.0, 0.0, 0.0, 0.0, self.walk_tau_s, self.satellites,
            self.hdop, self.vdop, self.glitch_at_s, self.glitch_s, self.glitch_offset_ne_m,
            self.loss_at_s, self.loss_s,
        )  # fmt: skip

    def check(self) -> None:
        if not (0.5 <= self.rate_hz <= 50.0):
            raise ValueError(f"GPS rate {self.rate_hz:g} Hz outside 0.5..50 Hz")
        if not (0.0 <= self.lag_ms <= 1000.0):
            raise ValueError(f"GPS lag {self.lag_ms:g} ms outside 0..1000 ms")
        for name in ("noise_h_m", "noise_v_m", "noise_vel_mps", "walk_m_per_sqrt_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and 0.0 <= v <= 100.0):
                raise ValueError(f"GPS {name} {v!r} outside 0..100")
        if not all(math.isfinite(c) for c in self.glitch_offset_ne_m):
            raise ValueError("GPS glitch offset must be finite")


class GpsModel:
    """Produces the fixes of one receiver; call :meth:`update` once per sim step."""

    def __init__(
        self, spec: GpsSpec, seed: int, home: tuple[float, float, float] = DEFAULT_HOME
    ) -> None:
        spec.check()
        self.spec = spec
        self.home = home
        self._rng = np.random.default_rng([seed, 0x6E55])  # its own stream (module doc)
        self._period_us = round(1e6 / spec.rate_hz)
        self._lag_us = round(spec.lag_ms * 1000.0)
        self._next_us = self._period_us  # measurements at whole periods of sim time
        self._pending: deque[GpsFix] = deque()
        self._walk_n = self._walk_e = self._walk_d = 0.0
        self._coslat = math.cos(math.radians(home[0]))
        self.lost = False  # live GPS loss (set_lost), on top of the spec's loss window
        self.fixes = 0

    def set_lost(self, lost: bool) -> None:
        self.lost = bool(lost)

    def due(self, t_us: int) -> bool:
        """Whether :meth:`update` has anything to do at ``t_us`` (cheap: ints only)."""
        return t_us >= self._next_us or (bool(self._pending) and self._pending[0].time_us <= t_us)

    def update(
        self, t_us: int, pos_ned_m: tuple[float, float, float],
        vel_ned_mps: tuple[float, float, float],
    ) -> GpsFix | None:  # fmt: skip
        """Measure at ``t_us`` when a measurement is due; return the fix whose lag has run out
        at ``t_us`` (None when none has)."""
        if t_us >= self._next_us:
            self._next_us += self._period_us
            self._pending.append(self._measure(t_us, pos_ned_m, vel_ned_mps))
        if self._pending and self._pending[0].time_us <= t_us:
            self.fixes += 1
            return self._pending.popleft()
        return None

    def _measure(
        self, t_us: int, p: tuple[float, float, float], v: tuple[float, float, float]
    ) -> GpsFix:
        s = self.spec
        t_s = t_us * 1e-6
        dt = self._period_us * 1e-6
        z = self._rng.standard_normal(9).tolist()
        decay = math.exp(-dt / s.walk_tau_s)
        w = s.walk_m_per_sqrt_s * math.sqrt(dt)
        self._walk_n = self._walk_n * decay + w * z[0]
        self._walk_e = self._walk_e * decay + w * z[1]
        self._walk_d = self._walk_d * decay + w * z[2]
        n = p[0] + self._walk_n + s.noise_h_m * z[3]
        e = p[1] + self._walk_e + s.noise_h_m * z[4]
        d = p[2] + self._walk_d + s.noise_v_m * z[5]
        if s.glitch_at_s <= t_s < s.glitch_at_s + s.glitch_s:
            n += s.glitch_offset_ne_m[0]
            e += s.glitch_offset_ne_m[1]
        arrival = t_us + self._lag_us
        if self.lost or s.loss_at_s <= t_s < s.loss_at_s + s.loss_s:
            return GpsFix(arrival, GPS_FIX_NONE)
        lat = self.home[0] + math.degrees(n / EARTH_RADIUS_M)
        lon = self.home[1] + math.degrees(e / (EARTH_RADIUS_M * self._coslat))
        kv = s.noise_vel_mps
        return GpsFix(
            arrival, GPS_FIX_3D, lat, lon, self.home[2] - d, v[0] + kv * z[6], v[1] + kv * z[7],
            v[2] + kv * z[8], s.hdop, s.vdop, s.satellites,
        )  # fmt: skip
