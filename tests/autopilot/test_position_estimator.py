"""The horizontal position filter on synthetic data: delay compensation, bias, refusals, health."""

from __future__ import annotations

import math

import pytest

from autopilot.params import make_registry
from autopilot.position_estimator import PositionEstimator
from protocol.hil import EARTH_RADIUS_M, GpsFix

LAT0, LON0, ALT0 = 47.397742, 8.545594, 488.0
M_PER_DEG = EARTH_RADIUS_M * math.pi / 180.0
DT_US = 2500


def _fix(t_us: int, n: float, e: float, vn: float = 0.0, ve: float = 0.0, **kw) -> GpsFix:
    lat = LAT0 + n / M_PER_DEG
    lon = LON0 + e / (M_PER_DEG * math.cos(math.radians(LAT0)))
    f = GpsFix(t_us, 3, lat, lon, ALT0, vn, ve, 0.0, 0.8, 1.2, 14)
    for k, v in kw.items():
        setattr(f, k, v)
    return f


def _fly(
    est: PositionEstimator, seconds: float, vn: float, delay_ms: float = 150.0,
    accel_bias: float = 0.0, start_us: int = 0,
) -> int:  # fmt: skip
    """Constant velocity north; the GPS reports where the vehicle was ``delay_ms`` ago."""
    t = start_us
    for k in range(round(seconds * 1e6 / DT_US)):
        t = start_us + (k + 1) * DT_US
        est.predict(accel_bias, 0.0, DT_US * 1e-6, t)
        if t % 100_000 == 0:
            n_then = vn * (t - delay_ms * 1000.0) * 1e-6
            est.fuse(_fix(t, n_then, 0.0, vn))
    return t


def _estimator(**params: float) -> PositionEstimator:
    reg = make_registry()
    for k, v in params.items():
        assert reg.set(k, v).ok
    est = PositionEstimator()
    est.configure(reg)
    return est


def test_the_first_good_fix_is_the_origin() -> None:
    est = _estimator()
    assert not est.pos_ok and not est.has_origin
    assert est.fuse(_fix(100_000, 0.0, 0.0))
    assert est.has_origin and est.pos_ok and (est.origin_lat_deg, est.origin_alt_m) == (LAT0, ALT0)
    n, e = est.local_ne(*est.global_of(12.5, -7.25))
    assert n == pytest.approx(12.5, abs=1e-6) and e == pytest.approx(-7.25, abs=1e-6)


def test_the_delay_is_compensated() -> None:
    """At 3 m/s a 150 ms old fix is 0.45 m behind: with EST_GPS_DELAY matching, the estimate
    is where the vehicle is; with 0 it lags. (The origin is the first fix: where the vehicle
    was at 0.1 − 0.15 s, 0.15 m south of the test's zero.)"""
    truth_at = 3.0 * 20.0 + 0.15
    good = _estimator()
    t = _fly(good, 20.0, 3.0)
    assert t == 20_000_000
    assert abs(good.pn_m - truth_at) < 0.01 and abs(good.vn_mps - 3.0) < 0.01
    lagging = _estimator(EST_GPS_DELAY=0.0)
    _fly(lagging, 20.0, 3.0)
    assert truth_at - lagging.pn_m > 0.3


def test_an_accelerometer_bias_is_learned() -> None:
    est = _estimator()
    _fly(est, 60.0, 0.0, accel_bias=0.2)
    assert est.bias_n_mps2 == pytest.approx(0.2, abs=0.02)
    assert abs(est.pn_m) < 0.05 and abs(est.vn_mps) < 0.02


@pytest.mark.parametrize(
    "bad",
    [
        {"fix_type": 2}, {"satellites": 4}, {"hdop": 5.0}, {"lat_deg": math.nan},
        {"vn_mps": math.inf}, {"lat_deg": 123.0},
    ],
)  # fmt: skip
def test_bad_fixes_are_refused_and_change_nothing(bad: dict) -> None:
    est = _estimator()
    _fly(est, 2.0, 1.0)
    before = (est.pn_m, est.pe_m, est.vn_mps, est.ve_mps, est.fused_fixes)
    assert not est.fuse(_fix(2_050_000, 50.0, 50.0, **bad))
    assert est.refused_fixes == 1
    assert (est.pn_m, est.pe_m, est.vn_mps, est.ve_mps, est.fused_fixes) == before


def test_no_fix_for_the_timeout_means_no_position_and_a_fix_brings_it_back() -> None:
    est = _estimator()
    t = _fly(est, 2.0, 0.0)
    for k in range(round(3.1e6 / DT_US)):  # EST_GPS_TIMEOUT 3 s of dead reckoning
        est.predict(0.0, 0.0, DT_US * 1e-6, t + (k + 1) * DT_US)
    assert not est.pos_ok
    assert est.fuse(_fix(t + 3_200_000, 1.0, 2.0))
    assert est.pos_ok and est.pn_m == pytest.approx(1.0) and est.pe_m == pytest.approx(2.0)


def test_a_jump_is_refused_by_the_gate() -> None:
    est = _estimator()
    t = _fly(est, 5.0, 0.0)
    assert not est.fuse(_fix(t + 100_000, 6.0, 0.0))  # EST_GPS_GATE 5 m
    assert est.refused_fixes == 1 and abs(est.pn_m) < 0.01 and est.pos_ok
