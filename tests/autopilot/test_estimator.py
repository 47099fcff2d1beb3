"""Estimator: attitude, bias calibration, mag yaw, altitude, bad input, health, speed.

Every frame is synthetic: a true attitude/altitude is turned into what ideal (or seeded noisy)
sensors would read (body FRD specific force, body rates, body-frame field, baro altitude).
"""

from __future__ import annotations

import math
import random
import statistics

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from autopilot.estimator import PARAMS, STATE_FIELDS, Estimator
from protocol.hil import FIELD_PRESSURE_ALT, FIELDS_ALL, FIELDS_IMU_BARO, SensorFrame

G = 9.80665
DT = 0.0025  # 400 Hz
DEG = math.pi / 180.0
MAG_NED = (0.21, 0.0, 0.42)  # gauss: north and down, no declination


def rot(roll: float, pitch: float, yaw: float) -> list[list[float]]:
    """R body→NED for ZYX Euler angles."""
    cr, sr, cp, sp, cy, sy = (f(a) for a in (roll, pitch, yaw) for f in (math.cos, math.sin))
    return [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]


def to_body(r: list[list[float]], v: tuple[float, float, float]) -> tuple[float, ...]:
    return tuple(sum(r[i][j] * v[i] for i in range(3)) for j in range(3))  # R^T v


def frame(
    t_us: int,
    roll: float = 0.0,
    pitch: float = 0.0,
    yaw: float = 0.0,
    rates: tuple[float, float, float] = (0.0, 0.0, 0.0),
    alt_m: float = 0.0,
    acc_up_mps2: float = 0.0,
    fields: int = FIELDS_ALL,
) -> SensorFrame:
    r = rot(roll, pitch, yaw)
    ax, ay, az = to_body(r, (0.0, 0.0, -G - acc_up_mps2))
    mx, my, mz = to_body(r, MAG_NED)
    return SensorFrame(
        time_us=t_us,
        accel_x_mps2=ax,
        accel_y_mps2=ay,
        accel_z_mps2=az,
        gyro_x_rps=rates[0],
        gyro_y_rps=rates[1],
        gyro_z_rps=rates[2],
        mag_x_gauss=mx,
        mag_y_gauss=my,
        mag_z_gauss=mz,
        pressure_alt_m=alt_m,
        fields_updated=fields,
    )


def run_static(est: Estimator, seconds: float, t0_us: int = 0, **kw: object) -> int:
    n = round(seconds / DT)
    for i in range(n):
        assert est.update(frame(t0_us + i * 2500, **kw), DT)  # type: ignore[arg-type]
    return t0_us + n * 2500


def calibrated_estimator(**params: float) -> tuple[Estimator, int]:
    est = Estimator()
    est.configure(params)
    t = run_static(est, 0.6)
    assert est.calibrated and est.healthy
    return est, t


def state(est: Estimator) -> dict[str, object]:
    counters = {"rejected_samples", "healthy"}
    return {k: getattr(est, k) for k in STATE_FIELDS if k not in counters}


def outputs(est: Estimator) -> list[float]:
    names = "roll_rad pitch_rad yaw_rad roll_rate_rps pitch_rate_rps yaw_rate_rps alt_m climb_mps"
    return [getattr(est, n) for n in names.split()]


def wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


# --- parameters ---------------------------------------------------------------------------------
def test_params_declared_and_configurable():
    names = [d.name for d in PARAMS]
    assert len(set(names)) == len(names)
    assert all(n.startswith("EST_") and len(n) <= 16 for n in names)
    assert {"EST_ACC_KP", "EST_ACC_KI", "EST_MAG_KP", "EST_ALT_TC_S", "EST_CAL_S"} <= set(names)
    assert {"EST_GYRO_STILL", "EST_USE_MAG"} <= set(names)
    use_mag = next(d for d in PARAMS if d.name == "EST_USE_MAG")
    assert use_mag.integer and use_mag.min == 0 and use_mag.max == 1
    est = Estimator()
    est.configure({"RAT_RLL_P": 3.0, "EST_CAL_S": 1.0})  # others ignored
    with pytest.raises(ValueError):
        est.configure({"EST_ACC_KP": math.nan})
    run_static(est, 0.9)
    assert not est.calibrated  # EST_CAL_S = 1 s took effect
    run_static(est, 0.2, t0_us=900_000)
    assert est.calibrated


# --- attitude -----------------------------------------------------------------------------------
def test_static_level():
    est, _ = calibrated_estimator()
    assert abs(est.roll_rad) < 1e-6 and abs(est.pitch_rad) < 1e-6 and abs(est.yaw_rad) < 1e-6
    assert est.gyro_still and est.rejected_samples == 0


@pytest.mark.parametrize("yaw_deg", [0.0, 30.0, -135.0, 180.0])
def test_static_tilted_recovered_from_the_first_sample(yaw_deg):
    est = Estimator()
    kw = {"roll": 20 * DEG, "pitch": -15 * DEG, "yaw": yaw_deg * DEG}
    est.update(frame(0, **kw), DT)
    assert abs(est.roll_rad - 20 * DEG) < 0.5 * DEG
    assert abs(est.pitch_rad + 15 * DEG) < 0.5 * DEG
    assert abs(wrap(est.yaw_rad - yaw_deg * DEG)) < 0.5 * DEG  # tilt-compensated mag heading
    run_static(est, 2.0, t0_us=2500, **kw)
    assert abs(est.roll_rad - 20 * DEG) < 0.5 * DEG
    assert abs(est.pitch_rad + 15 * DEG) < 0.5 * DEG
    assert abs(wrap(est.yaw_rad - yaw_deg * DEG)) < 0.5 * DEG
    assert -math.pi < est.yaw_rad <= math.pi


def test_tilt_set_again_from_the_mean_accel_when_calibration_ends():
    est = Estimator()
    est.update(frame(0), DT)  # starts level...
    run_static(est, 0.3, t0_us=2500, roll=10 * DEG)  # ...but is tilted (gyro saw nothing)
    assert abs(est.roll_rad) < 1 * DEG and not est.calibrated  # the accel gain is low
    run_static(est, 0.3, t0_us=302_500, roll=10 * DEG)
    assert est.calibrated and abs(est.roll_rad - 10 * DEG) < 0.1 * DEG


@pytest.mark.parametrize("kp", [0.05, 1.0])
def test_tilt_error_corrected_by_the_accel(kp):
    est, t = calibrated_estimator(EST_ACC_KP=kp)
    errs = []
    for i in range(1, round(3 / kp / DT)):  # the vehicle is now tilted 10° (gyro saw nothing)
        est.update(frame(t + i * 2500, roll=10 * DEG, pitch=-5 * DEG), DT)
        errs.append(math.hypot(est.roll_rad - 10 * DEG, est.pitch_rad + 5 * DEG))
    e0 = errs[0]
    assert errs[round(1 / kp / DT)] == pytest.approx(e0 * math.exp(-1), rel=0.05)  # tau 1/kp
    assert errs[-1] < e0 * 0.06


def test_constant_yaw_rate_integrates():
    est, t = calibrated_estimator(EST_USE_MAG=0)
    rate = 1.0
    for i in range(1, 1601):  # 4 s at 1 rad/s: more than half a turn, wraps
        est.update(frame(t + i * 2500, yaw=rate * i * DT, rates=(0.0, 0.0, rate)), DT)
        assert -math.pi < est.yaw_rad <= math.pi
    assert abs(wrap(est.yaw_rad - 4.0)) < 0.2 * DEG
    assert est.yaw_rate_rps == pytest.approx(rate)
    assert abs(est.roll_rad) < 0.1 * DEG and abs(est.pitch_rad) < 0.1 * DEG


def test_roll_oscillation_tracked_and_pitch_unaffected():
    est, t = calibrated_estimator()
    w = 2 * math.pi * 0.5
    worst = 0.0
    for i in range(1, 1201):
        tt = i * DT
        roll = 0.4 * math.sin(w * tt)
        est.update(frame(t + i * 2500, roll=roll, rates=(0.4 * w * math.cos(w * tt), 0, 0)), DT)
        worst = max(worst, abs(est.roll_rad - roll), abs(est.pitch_rad), abs(est.yaw_rad))
    assert worst < 0.3 * DEG


def test_flip_through_vertical_stays_consistent():
    """A full pitch flip in 1 s (passes 90°, where Euler yaw/roll jump by pi)."""
    est, t = calibrated_estimator(EST_USE_MAG=0)
    rate = 2 * math.pi
    for i in range(1, 401):
        f = frame(t + i * 2500, pitch=rate * i * DT, rates=(0.0, rate, 0.0), fields=FIELDS_IMU_BARO)
        est.update(f, DT)
        assert all(math.isfinite(x) for x in outputs(est))
    assert abs(est.roll_rad) < 1 * DEG and abs(est.pitch_rad) < 1 * DEG
    assert abs(est.yaw_rad) < 1 * DEG


# --- gyro bias ----------------------------------------------------------------------------------
def noisy(f: SensorFrame, rng: random.Random, bias: tuple[float, float, float]) -> SensorFrame:
    f.gyro_x_rps += bias[0] + rng.gauss(0, 0.005)
    f.gyro_y_rps += bias[1] + rng.gauss(0, 0.005)
    f.gyro_z_rps += bias[2] + rng.gauss(0, 0.005)
    f.accel_x_mps2 += rng.gauss(0, 0.05)
    f.accel_y_mps2 += rng.gauss(0, 0.05)
    f.accel_z_mps2 += rng.gauss(0, 0.05)
    f.pressure_alt_m += rng.gauss(0, 0.05)
    return f


def test_gyro_bias_is_calibrated_out():
    rng = random.Random(1)
    bias = (0.02, -0.03, 0.015)
    est = Estimator()
    est.configure({"EST_USE_MAG": 0})
    for i in range(round(10.0 / DT)):
        est.update(noisy(frame(i * 2500), rng, bias), DT)
        if i == round(0.6 / DT):
            assert est.calibrated
            assert est.bias_x_rps == pytest.approx(bias[0], abs=2e-3)
            assert est.bias_y_rps == pytest.approx(bias[1], abs=2e-3)
            assert est.bias_z_rps == pytest.approx(bias[2], abs=2e-3)
    assert abs(est.yaw_rad) < 0.5 * DEG  # 0.015 rad/s for 10 s would be 8.6° without
    assert abs(est.roll_rad) < 0.3 * DEG and abs(est.pitch_rad) < 0.3 * DEG
    assert est.gyro_still


def test_calibration_restarts_when_the_vehicle_moves():
    est = Estimator()
    bias = (0.01, 0.0, -0.01)
    t = 0
    for _ in range(120):  # 0.3 s still
        est.update(frame(t, rates=bias), DT)
        t += 2500
    for i in range(40):  # 0.1 s of a 1 rad/s yaw turn
        est.update(frame(t, yaw=i * DT, rates=(bias[0], bias[1], bias[2] + 1.0)), DT)
        t += 2500
    for _ in range(round(0.45 / DT)):  # 0.45 s still: not enough since the restart
        est.update(frame(t, yaw=40 * DT, rates=bias), DT)
        t += 2500
    assert not est.calibrated and not est.healthy
    for _ in range(round(0.1 / DT)):
        est.update(frame(t, yaw=40 * DT, rates=bias), DT)
        t += 2500
    assert est.calibrated and est.healthy
    assert est.bias_z_rps == pytest.approx(bias[2], abs=1e-9)


def test_residual_yaw_bias_learned_from_the_mag():
    est, t = calibrated_estimator()
    for i in range(1, round(60 / DT)):
        est.update(frame(t + i * 2500, rates=(0.0, 0.0, 0.02)), DT)  # bias appears after cal
    assert abs(est.yaw_rad) < 1.0 * DEG  # the mag holds yaw...
    assert est.bias_z_rps == pytest.approx(0.02, abs=3e-3)  # ...and the integrator learns it


# --- magnetometer -------------------------------------------------------------------------------
@pytest.mark.parametrize("ki", [0.0, 0.02])
def test_mag_yaw_converges(ki):
    est, t = calibrated_estimator(EST_MAG_KI=ki)
    assert abs(est.yaw_rad) < 1e-6
    kp = next(d.default for d in PARAMS if d.name == "EST_MAG_KP")
    errs = []
    for i in range(1, round(40 / DT)):  # the field now says 40° (gyro says no turn)
        est.update(frame(t + i * 2500, yaw=40 * DEG), DT)
        errs.append(est.yaw_rad - 40 * DEG)
    e_tau = abs(errs[round(1 / kp / DT)])
    if ki == 0.0:  # first order, time constant 1/kp
        assert e_tau == pytest.approx(40 * DEG * math.exp(-1), rel=0.05)
    else:  # PI: faster, overshoots a little
        assert e_tau < 40 * DEG * math.exp(-1) and max(errs) < 2 * DEG
    assert abs(errs[-1]) < 0.5 * DEG
    assert abs(est.roll_rad) < 1e-6 and abs(est.pitch_rad) < 1e-6


def test_mag_ignored_when_disabled_or_not_flagged():
    for params, fields in (({"EST_USE_MAG": 0}, FIELDS_ALL), ({}, FIELDS_IMU_BARO)):
        est, t = calibrated_estimator(**params)
        run_static(est, 2.0, t0_us=t, yaw=40 * DEG, fields=fields)
        assert abs(est.yaw_rad) < 1e-6


def test_mag_enabled_later_sets_yaw_at_once():
    est, t = calibrated_estimator(EST_USE_MAG=0)
    est.configure({"EST_USE_MAG": 1})
    est.update(frame(t, yaw=40 * DEG), DT)
    assert est.yaw_rad == pytest.approx(40 * DEG, abs=1e-6)


def test_bad_mag_skipped_not_fatal():
    est, t = calibrated_estimator()
    for bad in (math.nan, math.inf, 50.0):
        f = frame(t, yaw=40 * DEG)
        f.mag_y_gauss = bad
        n = est.rejected_mag
        for _ in range(40):
            assert est.update(f, DT)
        assert est.rejected_mag > n and abs(est.yaw_rad) < 1e-6 and est.healthy
    f = frame(t, yaw=40 * DEG)
    f.mag_x_gauss = f.mag_y_gauss = f.mag_z_gauss = 0.0  # no field at all
    assert est.update(f, DT)
    assert all(math.isfinite(x) for x in outputs(est)) and abs(est.yaw_rad) < 1e-6


# --- altitude -----------------------------------------------------------------------------------
def test_climb_of_one_metre_tracked():
    """True altitude 0 → 1 m in 0.5 s (cosine profile): baro and accel agree."""
    est, t = calibrated_estimator()
    worst = 0.0
    for i in range(1, round(3.0 / DT)):
        tt = i * DT
        if tt < 0.5:  # half a cosine period: 0 → 1 m
            h = 0.5 * (1 - math.cos(math.pi * tt / 0.5))
            a = 0.5 * (math.pi / 0.5) ** 2 * math.cos(math.pi * tt / 0.5)
        else:
            h, a = 1.0, 0.0
        est.update(frame(t + i * 2500, alt_m=h, acc_up_mps2=a), DT)
        worst = max(worst, abs(est.alt_m - h))
        if tt >= 1.0:
            assert abs(est.alt_m - 1.0) < 0.01 and abs(est.climb_mps) < 0.02
    assert worst < 0.03


def test_baro_step_without_accel_tracked_within_a_second():
    est, t = calibrated_estimator()
    alts = []
    for i in range(1, round(5.0 / DT)):
        est.update(frame(t + i * 2500, alt_m=1.0), DT)
        alts.append(est.alt_m)
    at = lambda s: alts[round(s / DT)]  # noqa: E731
    assert at(0.3) > 0.9  # up within 0.3 s (complementary filters overshoot a baro-only step)
    assert max(abs(a - 1.0) for a in alts[round(1.0 / DT) :]) < 0.15
    assert abs(at(4.9) - 1.0) < 0.01


def test_alt_noise_with_seeded_baro_and_accel_noise():
    rng = random.Random(7)
    est = Estimator()
    alt, climb = [], []
    for i in range(round(30 / DT)):
        f = frame(i * 2500)
        f.pressure_alt_m += rng.gauss(0, 0.1)
        f.accel_x_mps2 += rng.gauss(0, 0.2)
        f.accel_y_mps2 += rng.gauss(0, 0.2)
        f.accel_z_mps2 += rng.gauss(0, 0.2)
        est.update(f, DT)
        if i * DT > 3.0:
            alt.append(est.alt_m)
            climb.append(est.climb_mps)
    rms = lambda xs: math.sqrt(statistics.fmean(x * x for x in xs))  # noqa: E731
    assert rms(alt) < 0.02  # baro sigma 0.1 m → ~1 cm
    assert rms(climb) < 0.04


def test_missing_baro_flag_means_no_baro():
    est, t = calibrated_estimator()
    run_static(est, 1.0, t0_us=t, alt_m=50.0, fields=FIELDS_IMU_BARO & ~FIELD_PRESSURE_ALT)
    assert abs(est.alt_m) < 1e-6
    run_static(est, 3.0, t0_us=t + 1_000_000, alt_m=2.0)
    assert abs(est.alt_m - 2.0) < 0.05


# --- bad input ----------------------------------------------------------------------------------
FIELDS = [
    "gyro_x_rps",
    "gyro_y_rps",
    "gyro_z_rps",
    "accel_x_mps2",
    "accel_y_mps2",
    "accel_z_mps2",
    "pressure_alt_m",
    "abs_pressure_hpa",
]


@pytest.mark.parametrize("field", FIELDS)
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, 1e300])
def test_non_finite_or_absurd_field_rejected_state_unchanged(field, bad):
    est, t = calibrated_estimator()
    before = state(est)
    f = frame(t, roll=0.3)
    setattr(f, field, bad)
    if field == "abs_pressure_hpa" and bad == 1e300:
        return  # finite and unused: accepted
    assert not est.update(f, DT)
    assert est.rejected_samples == 1 and state(est) == before
    assert all(math.isfinite(x) for x in outputs(est))


@pytest.mark.parametrize(
    ("field", "value"), [("gyro_z_rps", 35.1), ("accel_x_mps2", -160.5), ("pressure_alt_m", 2e5)]
)
def test_out_of_range_rejected(field, value):
    est, t = calibrated_estimator()
    f = frame(t)
    setattr(f, field, value)
    assert not est.update(f, DT) and est.rejected_samples == 1


@pytest.mark.parametrize("dt", [0.0, -0.01, math.nan, math.inf, 0.5])
def test_bad_dt_rejected(dt):
    est, t = calibrated_estimator()
    before = state(est)
    assert not est.update(frame(t), dt)
    assert est.rejected_samples == 1 and state(est) == before


def test_unused_fields_do_not_matter():
    est, t = calibrated_estimator()
    f = frame(t)
    f.temperature_c = f.battery_voltage_v = f.battery_current_a = math.nan
    assert est.update(f, DT)


garbage = st.one_of(
    st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324]),
    st.floats(allow_nan=True, allow_infinity=True),
)
wild = st.floats(-20.0, 20.0)  # absurd attitudes and rates, but inside the limits
poison = st.one_of(st.none(), st.tuples(st.integers(0, 11), garbage))  # 11: dt


@settings(max_examples=300, deadline=None)
@given(
    st.lists(
        st.tuples(st.lists(wild, min_size=11, max_size=11), st.integers(0, 8191), poison),
        min_size=1,
        max_size=40,
    )
)
def test_garbage_frames_never_corrupt_the_state(samples):
    """Random frames (accel, gyro, mag, pressures, flags), some with one field (or dt) poisoned:
    refused ones change nothing, accepted ones (however absurd) leave every output finite."""
    est, t = calibrated_estimator()
    rejected = 0
    for values, fields, bad in samples:
        dt = DT
        if bad is not None:
            if bad[0] == 11:
                dt = bad[1]
            else:
                values[bad[0]] = bad[1]
        f = SensorFrame(t, *values[:9], values[9], values[10], fields_updated=fields)
        before = state(est)
        ok = est.update(f, dt)
        if not ok:
            rejected += 1
            assert state(est) == before
        assert est.rejected_samples == rejected
        assert all(math.isfinite(x) for x in outputs(est))
        assert -math.pi < est.yaw_rad <= math.pi
        t += 2500


# --- health -------------------------------------------------------------------------------------
def test_healthy_drops_after_200ms_of_rejected_samples_and_recovers():
    est = Estimator()
    assert not est.healthy
    est.update(frame(0), DT)
    assert not est.healthy  # not calibrated yet
    est, t = calibrated_estimator()
    last_good = est.last_good_us
    bad = frame(0)
    bad.gyro_x_rps = math.nan
    while True:
        bad.time_us = t
        est.update(bad, DT)
        if t - last_good <= 200_000:
            assert est.healthy
        else:
            assert not est.healthy
            break
        t += 2500
    assert est.rejected_samples == (t - last_good) // 2500
    assert est.update(frame(t), DT) and est.healthy


def test_reset_forgets_everything():
    est, t = calibrated_estimator()
    assert not est.update(frame(t), math.nan)
    est.reset()
    assert not est.calibrated and not est.healthy and est.rejected_samples == 0
    est.update(frame(0, roll=0.2), DT)
    assert est.roll_rad == pytest.approx(0.2, abs=1e-9)
