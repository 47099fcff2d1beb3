"""Same seed → the same flight, exactly; another seed → other noise, the same figures within noise.

Two closed loops in one process share nothing: stepped alternately they fly exactly as each does
alone (no global random state, no shared buffers in the compiled kernel).
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Iterator

import pytest

from autopilot.modes import ALT_HOLD
from sim.scenarios.catalog import run
from sim.scenarios.runner import ClosedLoop, ScenarioConfig, Trace

SHORT = "rate-step"  # the quickest scenario (~11 s of flight)
FLIGHT_S = 2.0


def _traces(tr: Trace) -> dict[str, list]:
    return dataclasses.asdict(tr)


def _flight(loop: ClosedLoop, flight_s: float = FLIGHT_S) -> Iterator[None]:
    """A scripted flight, one ``yield`` per control step: wait for the pre-arm checks, arm,
    climb in ALT_HOLD with the stick up, then a roll stick — ``flight_s`` of flight after arming."""
    v = loop.vehicle
    loop.sticks(0.0, 0.0, 0.0, 0.0)
    for _ in range(4000):
        if v.prearm_ok():
            break
        loop.step()
        yield
    assert v.arm().ok
    assert v.set_mode(ALT_HOLD)[0]
    loop.sticks(throttle=0.8)
    n = round(flight_s * loop.cfg.control_rate_hz)
    for i in range(n):
        if i == n // 2:
            loop.sticks(roll=0.2, yaw=0.1)
        loop.step()
        yield


def _fly_alone(cfg: ScenarioConfig) -> ClosedLoop:
    loop = ClosedLoop(cfg)
    for _ in _flight(loop):
        pass
    return loop


def _assert_same_traces(a: Trace, b: Trace) -> None:
    ta, tb = _traces(a), _traces(b)
    assert ta.keys() == tb.keys()
    for key in ta:
        assert len(ta[key]) == len(tb[key]), key
        for i, (x, y) in enumerate(zip(ta[key], tb[key], strict=True)):
            assert x == y, f"{key}[{i}]: {x!r} != {y!r}"


# --- same seed: identical ---------------------------------------------------------------------


def test_same_seed_same_figures_and_trace() -> None:
    first = run(SHORT, ScenarioConfig(seed=0))
    second = run(SHORT, ScenarioConfig(seed=0))
    assert first.figures == second.figures  # exact, every figure
    assert list(first.figures) == list(second.figures)
    _assert_same_traces(first.trace, second.trace)


@pytest.mark.parametrize("seed", [0, 7])
def test_same_seed_same_closed_loop_trace_sample_by_sample(seed: int) -> None:
    a = _fly_alone(ScenarioConfig(seed=seed))
    b = _fly_alone(ScenarioConfig(seed=seed))
    assert a.vehicle.armed and b.vehicle.armed
    n = round(FLIGHT_S * 400)
    assert len(a.trace.t_s) >= n
    assert max(a.trace.alt_m) > 0.2, "the scripted flight never left the ground"
    _assert_same_traces(a.trace, b.trace)
    assert a.events == b.events
    assert a.sim.truth() == b.sim.truth()
    assert a.frame == b.frame


# --- another seed: other noise, same figures within noise -------------------------------------


def test_another_seed_gives_other_noise() -> None:
    a = _fly_alone(ScenarioConfig(seed=0))
    b = _fly_alone(ScenarioConfig(seed=1))
    # the last second: airborne, so the true state carries the noise through the controller
    tail = round(FLIGHT_S / 2 * 400)
    ra, rb = a.trace.roll_deg[-tail:], b.trace.roll_deg[-tail:]
    differ = sum(1 for x, y in zip(ra, rb, strict=True) if x != y)
    assert differ > 0.9 * tail, f"only {differ} of {tail} roll samples differ (seeds 0, 1)"
    assert max(abs(x - y) for x, y in zip(ra, rb, strict=True)) > 1e-3
    assert a.frame.gyro_x_rps != b.frame.gyro_x_rps


def test_another_seed_gives_the_same_figures_within_noise() -> None:
    a = run(SHORT, ScenarioConfig(seed=0)).figures
    b = run(SHORT, ScenarioConfig(seed=1)).figures
    assert a != b, "seed 1 flew exactly like seed 0: the seed does not reach the noise"
    assert a.keys() == b.keys()
    # the steady error is a few tenths of a deg/s either way; the others within 30 %
    assert b["rate_steady_error_dps"] == pytest.approx(a["rate_steady_error_dps"], abs=1.0)
    for key in ("rate_overshoot_pct", "rate_rise_time_s", "rate_settling_time_s"):
        assert b[key] == pytest.approx(a[key], rel=0.3, abs=0.5 if key.endswith("pct") else 0.0)


def test_noise_off_makes_the_seed_irrelevant_to_the_sensors() -> None:
    a = ClosedLoop(ScenarioConfig(seed=0, noise=False))
    b = ClosedLoop(ScenarioConfig(seed=1, noise=False))
    for _ in range(100):
        a.step()
        b.step()
    assert a.frame == b.frame


# --- two loops in one process -----------------------------------------------------------------


@pytest.mark.parametrize("seeds", [(0, 0), (0, 1)])
def test_interleaved_loops_fly_as_each_alone(seeds: tuple[int, int]) -> None:
    alone = [_fly_alone(ScenarioConfig(seed=s)) for s in seeds]
    a, b = (ClosedLoop(ScenarioConfig(seed=s)) for s in seeds)
    for _ in itertools.zip_longest(_flight(a), _flight(b)):  # one step each, in turn
        pass
    _assert_same_traces(a.trace, alone[0].trace)
    _assert_same_traces(b.trace, alone[1].trace)
    assert a.sim.truth() == alone[0].sim.truth()
    assert b.sim.truth() == alone[1].sim.truth()
