"""Horizontal position and velocity in a local NED frame: accelerometer + GPS, delay-compensated.

A third-order complementary filter per horizontal axis — the same structure as the vertical
channel of :mod:`autopilot.estimator` (position, velocity and an accelerometer bias; triple pole
at ``1/EST_POS_TC_S``) — plus a direct velocity correction from the GPS Doppler velocity
(``EST_VEL_K``). Why not an EKF: the attitude is estimated separately and the horizontal channels
are linear given it, so a fixed-gain filter is the steady-state Kalman filter of this model up to
the gain choice, at a few dozen float operations a step and none of the tuning surface.

* **Predict** every control step: NED horizontal acceleration = the attitude's body→NED rotation
  of the specific force (gravity has no horizontal part) minus the bias estimate.
* **Delay.** A GPS fix describes the vehicle ``EST_GPS_DELAY`` ms before it arrives. The filter
  keeps its own position/velocity every ``HIST_EVERY`` steps in a ring; the innovation is the fix
  minus the estimate of that moment, and the correction is applied to the present state and to
  the ring alike.
* **Origin.** The first good fix (3D, ≥ ``EST_GPS_MIN_SAT`` satellites, HDOP ≤ ``HDOP_MAX``)
  becomes the EKF origin (lat, lon, alt AMSL); positions are flat-earth metres from it. After
  that first fix (and after any reset) the position is the running mean of the fixes until the
  filter's own gain is the larger; ``settled`` (``SETTLE_FIXES`` fixes, 2 s at 10 Hz) is what
  arming in a position mode and home wait for.
* **Innovation checks.** A fix more than ``EST_GPS_GATE`` m (or ``VEL_GATE_MPS``) from the
  estimate is refused and counted (a glitch). If fixes keep being refused for ``GLITCH_RESET_S``,
  the GPS is believed over the dead reckoning and the state is reset to it.
* **Health.** ``pos_ok`` (a position estimate worth flying on) is True from the origin on while
  a fix was fused within ``EST_GPS_TIMEOUT`` s; without it the position modes fall back.

Bad fixes (non-finite numbers, no fix) are refused and counted, state untouched.
"""

from __future__ import annotations

from collections.abc import Mapping
from math import cos, radians, sqrt

from autopilot.params import ParamDecl
from protocol.hil import EARTH_RADIUS_M, GPS_FIX_3D, GpsFix

HIST_EVERY = 8  # control steps per history slot (20 ms at 400 Hz)
HIST_N = 64  # history slots (1.28 s at 400 Hz: the longest delay compensated)
HDOP_MAX = 2.5
VEL_GATE_MPS = 5.0
GLITCH_RESET_S = 2.5  # < EST_GPS_TIMEOUT: a persistent jump is believed before the position is lost
DT_FUSE_MAX_S = 0.5
SETTLE_FIXES = 20  # fixes averaged at start-up before the position counts as settled
_RAD2M = EARTH_RADIUS_M * 3.141592653589793 / 180.0  # metres per degree of latitude

PARAMS = (
    ParamDecl("EST_POS_TC_S", 3.0, 0.2, 20.0, "s", "GPS/accel position filter time constant"),
    ParamDecl("EST_VEL_K", 2.0, 0.0, 20.0, "1/s", "GPS velocity correction gain"),
    ParamDecl("EST_GPS_DELAY", 150.0, 0.0, 1000.0, "ms", "GPS latency the filter compensates"),
    ParamDecl("EST_GPS_GATE", 5.0, 0.5, 100.0, "m", "GPS fix refused this far from the estimate"),
    ParamDecl("EST_GPS_TIMEOUT", 3.0, 0.5, 30.0, "s", "no position after this long without a fix"),
    ParamDecl("EST_GPS_MIN_SAT", 6, 4, 20, "", "satellites needed for a usable fix", True),
)


class PositionEstimator:
    """North/east position (m from the origin) and velocity (m/s) of the vehicle."""

    def __init__(self) -> None:
        self._k1 = self._k2 = self._k3 = self._kv = 0.0
        self._delay_us = 150_000
        self._gate = 5.0
        self._timeout_us = 3_000_000
        self._min_sat = 6
        self._hist_t = [0] * HIST_N
        self._hist_pn = [0.0] * HIST_N
        self._hist_pe = [0.0] * HIST_N
        self._hist_vn = [0.0] * HIST_N
        self._hist_ve = [0.0] * HIST_N
        self.configure({d.name: float(d.default) for d in PARAMS})
        self.reset()

    def configure(self, v: Mapping[str, float]) -> None:
        tau = v["EST_POS_TC_S"]
        self._k1, self._k2, self._k3 = 3.0 / tau, 3.0 / (tau * tau), 1.0 / (tau * tau * tau)
        self._kv = v["EST_VEL_K"]
        self._delay_us = int(v["EST_GPS_DELAY"] * 1000.0)
        self._gate = v["EST_GPS_GATE"]
        self._timeout_us = int(v["EST_GPS_TIMEOUT"] * 1e6)
        self._min_sat = int(v["EST_GPS_MIN_SAT"])

    def reset(self) -> None:
        """Forget the origin and the state: no position until the next good fix."""
        self.pn_m = self.pe_m = self.vn_mps = self.ve_mps = 0.0
        self.bias_n_mps2 = self.bias_e_mps2 = 0.0
        self.an_mps2 = self.ae_mps2 = 0.0
        self.has_origin = False
        self.origin_lat_deg = self.origin_lon_deg = self.origin_alt_m = 0.0
        self._m_per_deg_lon = _RAD2M
        self.pos_ok = False
        self.last_fused_us = 0
        self._last_fix_us = -1
        self._refused_since_us = -1
        self.fused_fixes = 0
        self.settle_fixes = 0  # fused since the last reset (the start-up average, `settled`)
        self.refused_fixes = 0
        self.glitch_resets = 0
        self.last_fix: GpsFix | None = None
        self.innov_pos_m = 0.0
        self._tick = 0
        self._head = 0
        for i in range(HIST_N):
            self._hist_t[i] = -1

    # ------------------------------------------------------------------ every step
    def predict(self, an_mps2: float, ae_mps2: float, dt_s: float, t_us: int) -> None:
        """Advance by ``dt_s`` with the measured NED horizontal acceleration (m/s²)."""
        an = an_mps2 - self.bias_n_mps2
        ae = ae_mps2 - self.bias_e_mps2
        self.an_mps2 = an
        self.ae_mps2 = ae
        vn = self.vn_mps
        ve = self.ve_mps
        self.pn_m += (vn + 0.5 * an * dt_s) * dt_s
        self.pe_m += (ve + 0.5 * ae * dt_s) * dt_s
        self.vn_mps = vn + an * dt_s
        self.ve_mps = ve + ae * dt_s
        tick = self._tick + 1
        if tick >= HIST_EVERY:
            tick = 0
            h = self._head + 1
            if h >= HIST_N:
                h = 0
            self._head = h
            self._hist_t[h] = t_us
            self._hist_pn[h] = self.pn_m
            self._hist_pe[h] = self.pe_m
            self._hist_vn[h] = self.vn_mps
            self._hist_ve[h] = self.ve_mps
        self._tick = tick
        if self.pos_ok and t_us - self.last_fused_us > self._timeout_us:
            self.pos_ok = False

    # ------------------------------------------------------------------ on a fix
    def fuse(self, g: GpsFix) -> bool:
        """Fuse one fix; False when it was refused (no fix, bad numbers, or a glitch)."""
        t = g.time_us
        chk = g.lat_deg + g.lon_deg + g.alt_m + g.vn_mps + g.ve_mps + g.vd_mps
        if (
            g.fix_type < GPS_FIX_3D
            or g.satellites < self._min_sat
            or not g.hdop <= HDOP_MAX
            or chk - chk != 0.0
            or not (-90.0 <= g.lat_deg <= 90.0 and -180.0 <= g.lon_deg <= 180.0)
        ):
            self.refused_fixes += 1
            return False
        self.last_fix = g
        if not self.has_origin:
            self._set_origin(g)
        n, e = self.local_ne(g.lat_deg, g.lon_deg)
        dt = (t - self._last_fix_us) * 1e-6 if self._last_fix_us >= 0 else 0.1
        self._last_fix_us = t
        if dt > DT_FUSE_MAX_S:
            dt = DT_FUSE_MAX_S
        if not self.pos_ok and t - self.last_fused_us > self._timeout_us:
            self._reset_to(n, e, g.vn_mps, g.ve_mps, t)  # first fix, or back after a loss
            return True
        hpn, hpe, hvn, hve = self._state_at(t - self._delay_us)
        ipn, ipe = n - hpn, e - hpe
        ivn, ive = g.vn_mps - hvn, g.ve_mps - hve
        self.innov_pos_m = sqrt(ipn * ipn + ipe * ipe)
        if self.innov_pos_m > self._gate or ivn * ivn + ive * ive > VEL_GATE_MPS * VEL_GATE_MPS:
            self.refused_fixes += 1
            if self._refused_since_us < 0:
                self._refused_since_us = t
            elif t - self._refused_since_us > GLITCH_RESET_S * 1e6:
                self.glitch_resets += 1
                self._reset_to(n, e, g.vn_mps, g.ve_mps, t)
            return False
        self._refused_since_us = -1
        k1 = self._k1 * dt
        n_fused = self.settle_fixes + 1
        if n_fused < SETTLE_FIXES:
            # Start-up: the position is the running mean of the fixes so far (the filter's
            # fixed gain would take ~3 time constants to forget the first fix's noise).
            boost = 1.0 / n_fused
            if boost > k1:
                k1 = boost
        self.settle_fixes = n_fused
        k2 = self._k2 * dt
        kv = self._kv * dt
        dpn, dpe = k1 * ipn, k1 * ipe
        dvn, dve = k2 * ipn + kv * ivn, k2 * ipe + kv * ive
        k3 = self._k3 * dt
        self.bias_n_mps2 -= k3 * ipn + 0.5 * kv * ivn
        self.bias_e_mps2 -= k3 * ipe + 0.5 * kv * ive
        self._shift(dpn, dpe, dvn, dve)
        self.last_fused_us = t
        self.fused_fixes += 1
        self.pos_ok = True
        return True

    def local_ne(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        """Metres north/east of the origin (flat earth)."""
        return (lat_deg - self.origin_lat_deg) * _RAD2M, (
            lon_deg - self.origin_lon_deg
        ) * self._m_per_deg_lon

    def global_of(self, n_m: float, e_m: float) -> tuple[float, float]:
        """(lat, lon) degrees of a local point."""
        return self.origin_lat_deg + n_m / _RAD2M, self.origin_lon_deg + e_m / self._m_per_deg_lon

    # ------------------------------------------------------------------ helpers
    def _set_origin(self, g: GpsFix) -> None:
        self.has_origin = True
        self.origin_lat_deg = g.lat_deg
        self.origin_lon_deg = g.lon_deg
        self.origin_alt_m = g.alt_m
        self._m_per_deg_lon = _RAD2M * cos(radians(g.lat_deg))

    def _reset_to(self, n: float, e: float, vn: float, ve: float, t: int) -> None:
        """Believe the fix: the state (and the history) jump to it."""
        delay_s = self._delay_us * 1e-6
        self.pn_m = n + vn * delay_s
        self.pe_m = e + ve * delay_s
        self.vn_mps = vn
        self.ve_mps = ve
        for i in range(HIST_N):
            self._hist_t[i] = -1
        self._refused_since_us = -1
        self.last_fused_us = t
        self.fused_fixes += 1
        self.settle_fixes = 1
        self.pos_ok = True

    @property
    def settled(self) -> bool:
        """Enough fixes since the last reset for the start-up average (home, arming)."""
        return self.pos_ok and self.settle_fixes >= SETTLE_FIXES

    def _state_at(self, t_us: int) -> tuple[float, float, float, float]:
        """The estimate (pn, pe, vn, ve) at ``t_us``: interpolated between the two history
        slots around it; the oldest slot when the ring does not reach back so far, the present
        when it is empty."""
        h = self._head
        newer = -1
        for _ in range(HIST_N):
            ht = self._hist_t[h]
            if ht < 0:
                break
            if ht <= t_us:
                if newer < 0:
                    return self._hist_pn[h], self._hist_pe[h], self._hist_vn[h], self._hist_ve[h]
                k = (t_us - ht) / (self._hist_t[newer] - ht)
                pn, pe, vn, ve = self._hist_pn, self._hist_pe, self._hist_vn, self._hist_ve
                return (
                    pn[h] + (pn[newer] - pn[h]) * k, pe[h] + (pe[newer] - pe[h]) * k,
                    vn[h] + (vn[newer] - vn[h]) * k, ve[h] + (ve[newer] - ve[h]) * k,
                )  # fmt: skip
            newer = h
            h = h - 1 if h > 0 else HIST_N - 1
        if newer >= 0:
            i = newer
            return self._hist_pn[i], self._hist_pe[i], self._hist_vn[i], self._hist_ve[i]
        return self.pn_m, self.pe_m, self.vn_mps, self.ve_mps

    def _shift(self, dpn: float, dpe: float, dvn: float, dve: float) -> None:
        self.pn_m += dpn
        self.pe_m += dpe
        self.vn_mps += dvn
        self.ve_mps += dve
        for i in range(HIST_N):
            self._hist_pn[i] += dpn
            self._hist_pe[i] += dpe
            self._hist_vn[i] += dvn
            self._hist_ve[i] += dve
