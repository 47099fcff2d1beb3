import math

from hypothesis import given, settings
from hypothesis import strategies as st

from autopilot.pid import PID


def test_p_i_d_terms():
    pid = PID(kp=2.0, ki=1.0, kd=0.5)
    out = pid.update(1.0, 0.0, 0.1)
    assert math.isclose(out, 2.0 + 0.1)  # no D on the first sample
    out = pid.update(1.0, 1.0, 0.1)  # measurement rose 1 in 0.1 s -> D = -0.5 * 10
    assert math.isclose(out, 2.0 + 0.2 - 5.0)


def test_d_on_measurement_has_no_setpoint_kick():
    pid = PID(kp=0.0, kd=1.0)
    pid.update(0.0, 0.0, 0.01)
    assert pid.update(100.0, 0.0, 0.01) == 0.0


def test_d_low_pass_attenuates():
    raw = PID(kd=1.0)
    filt = PID(kd=1.0, d_cutoff_hz=5.0)
    for p in (raw, filt):
        p.update(0.0, 0.0, 0.0025)
    assert abs(filt.update(0.0, 1.0, 0.0025)) < 0.1 * abs(raw.update(0.0, 1.0, 0.0025))


def test_feedforward_and_output_limit():
    pid = PID(kp=1.0, kff=0.5, out_max=3.0)
    assert math.isclose(pid.update(1.0, 0.0, 0.01, feedforward=2.0), 2.0)
    assert pid.update(10.0, 0.0, 0.01) == 3.0 and pid.saturated


def test_reset_clears_state():
    pid = PID(ki=10.0, kd=1.0)
    pid.update(1.0, 0.0, 0.1)
    pid.update(1.0, 1.0, 0.1)
    pid.reset()
    assert pid.integrator == 0.0 and pid.derivative == 0.0


def test_anti_windup_stops_integration_toward_saturated_side():
    pid = PID(ki=1.0)
    for _ in range(100):
        pid.update(1.0, 0.0, 0.01, limit_pos=True)
    assert pid.integrator == 0.0
    for _ in range(100):
        pid.update(-1.0, 0.0, 0.01, limit_pos=True)  # unwinding is allowed
    assert pid.integrator < 0.0


@settings(max_examples=200, deadline=None)
@given(
    errors=st.lists(st.floats(-1e3, 1e3), min_size=1, max_size=200),
    ki=st.floats(0.0, 50.0),
    i_max=st.floats(0.0, 100.0),
)
def test_integrator_always_bounded(errors, ki, i_max):
    pid = PID(kp=1.0, ki=ki, i_max=i_max, out_max=200.0)
    for e in errors:
        out = pid.update(e, 0.0, 0.01)
        assert abs(pid.integrator) <= i_max + 1e-9
        assert abs(out) <= 200.0


@settings(max_examples=100, deadline=None)
@given(n=st.integers(10, 500), e=st.floats(0.1, 100.0))
def test_no_windup_under_saturation(n, e):
    """Held against an output limit, the integrator does not keep growing."""
    pid = PID(kp=1.0, ki=5.0, i_max=1e9, out_max=10.0)
    for _ in range(n):
        pid.update(e + 10.0, 0.0, 0.01)
    # Once P alone saturates, I stops: it stays far below what free integration would give.
    assert pid.integrator <= 10.0 + 1e-9
