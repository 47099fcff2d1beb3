import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from autopilot.mixer import Mixer
from autopilot.params import make_registry


def mixer() -> Mixer:
    m = Mixer()
    m.configure(make_registry())
    return m


def axes(pwm):
    """(thrust, roll, pitch, yaw) sums of an output, in µs, from the motor layout."""
    m1, m2, m3, m4 = pwm
    return (m1 + m2 + m3 + m4, m2 + m3 - m1 - m4, m1 + m3 - m2 - m4, m1 + m2 - m3 - m4)


cmd = st.floats(-2000.0, 2000.0, allow_nan=False)
thr = st.floats(800.0, 2200.0, allow_nan=False)


@settings(max_examples=500, deadline=None)
@given(t=thr, r=cmd, p=cmd, y=cmd)
def test_outputs_always_in_range(t, r, p, y):
    m = mixer()
    for out in m.mix(t, r, p, y):
        assert m.pwm_spin_min_us - 1e-9 <= out <= m.pwm_max_us + 1e-9


@settings(max_examples=200, deadline=None)
@given(
    vals=st.lists(
        st.one_of(st.floats(), st.just(math.nan), st.just(math.inf)), min_size=4, max_size=4
    )
)
def test_garbage_never_reaches_a_motor(vals):
    m = mixer()
    out = m.mix(*vals)
    assert all(math.isfinite(o) and m.pwm_spin_min_us <= o <= m.pwm_max_us for o in out)


def test_disarmed_value_is_pwm_min():
    m = mixer()
    assert m.all_at(m.pwm_min_us) == (1100.0, 1100.0, 1100.0, 1100.0)


@settings(max_examples=300, deadline=None)
@given(
    axis=st.sampled_from(["roll", "pitch", "yaw"]),
    size=st.floats(1.0, 100.0),
    sign=st.sampled_from([1.0, -1.0]),
)
def test_each_axis_alone_gives_its_torque_only(axis, size, sign):
    m = mixer()
    c = {"roll": 0.0, "pitch": 0.0, "yaw": 0.0}
    c[axis] = sign * size
    out = m.mix(1500.0, c["roll"], c["pitch"], c["yaw"])
    thrust, roll, pitch, yaw = axes(out)
    got = {"roll": roll, "pitch": pitch, "yaw": yaw}
    assert thrust == pytest.approx(4 * 1500.0)
    for name, value in got.items():
        if name == axis:
            assert value == pytest.approx(4 * c[axis])  # right sign, full size
        else:
            assert value == pytest.approx(0.0, abs=1e-9)


def test_priority_roll_pitch_first_then_yaw_then_throttle():
    m = mixer()
    # Big roll + full yaw near full throttle: roll is kept, yaw is cut, throttle shifts down.
    out = m.mix(1850.0, 150.0, 0.0, 400.0)
    _thrust, roll, pitch, yaw = axes(out)
    assert roll == pytest.approx(4 * 150.0)
    assert 0.0 <= yaw < 4 * 400.0 and m.limit_yaw_pos
    assert m.limit_thr_high and not m.limit_roll_pos
    assert max(out) <= 1900.0
    # Roll + pitch beyond the whole range: both scaled together, flags set, yaw gets nothing.
    out = m.mix(1500.0, 600.0, -300.0, 100.0)
    _, roll, pitch, yaw = axes(out)
    assert roll == pytest.approx(-2.0 * pitch) and roll > 0
    assert m.limit_roll_pos and m.limit_pitch_neg
    assert max(out) - min(out) == pytest.approx(m.pwm_max_us - m.pwm_spin_min_us)
    # Pure roll over the whole range: no headroom is left for yaw at all.
    out = m.mix(1500.0, 600.0, 0.0, 100.0)
    _, roll, _, yaw = axes(out)
    assert m.limit_roll_pos and m.limit_yaw_pos
    assert yaw == pytest.approx(0.0, abs=1e-9)


def test_low_throttle_raised_to_keep_attitude():
    m = mixer()
    out = m.mix(1100.0, 50.0, 0.0, 0.0)
    _, roll, _, _ = axes(out)
    assert roll == pytest.approx(200.0)
    assert min(out) == pytest.approx(m.pwm_spin_min_us)
    assert m.limit_thr_low
