"""The doubtful signs of the paper's Eq. 29, checked end to end in the simulator.

Open loop: a hovering simulated F450 fed the mixer's outputs for a positive roll command rolls
right (p > 0), positive pitch raises the nose (q > 0), positive yaw turns the nose right (r > 0),
and negative commands turn it the other way — each without disturbing the other two axes.
Closed loop: the pilot's sticks in STABILIZE move the true attitude the way docs/architecture.md §3 says.
"""

from __future__ import annotations

import math

import pytest

from autopilot.mixer import Mixer
from autopilot.modes import STABILIZE
from autopilot.params import make_registry
from sim.airframe import f450
from sim.scenarios.runner import ClosedLoop, ScenarioConfig
from sim.world import SimConfig, Simulation, TruthState, hover_command

PWM_MIN_US, PWM_SPAN_US = 1100.0, 800.0
AXIS_US = 50.0  # µs of differential
HOLD_STEPS = 40  # 0.1 s at 400 Hz
HOVER_ALT_M = 2.0


def _fly_open_loop(roll_us: float, pitch_us: float, yaw_us: float) -> TruthState:
    """Spin up at the hover command 20 m up (noise off), then hold the mixer's outputs 0.1 s."""
    cfg = SimConfig(noise=False, initial_position_ned_m=(0.0, 0.0, -20.0))
    sim = Simulation(cfg)
    u = hover_command(cfg)
    for _ in range(200):  # 0.5 s: the rotors reach the hover speed
        sim.step([u] * 4)
    t = sim.truth()
    assert not t.on_ground
    assert max(abs(t.p_rps), abs(t.q_rps), abs(t.r_rps)) < 1e-6, "equal motors must not rotate"
    mixer = Mixer()
    mixer.configure(make_registry())
    pwm = mixer.mix(PWM_MIN_US + PWM_SPAN_US * u, roll_us, pitch_us, yaw_us)
    cmd = [(p - PWM_MIN_US) / PWM_SPAN_US for p in pwm]
    assert all(0.0 <= c <= 1.0 for c in cmd)
    for _ in range(HOLD_STEPS):
        sim.step(cmd)
    assert sim.rejected_commands == 0
    return sim.truth()


def _rates_dps(t: TruthState) -> tuple[float, float, float]:
    return math.degrees(t.p_rps), math.degrees(t.q_rps), math.degrees(t.r_rps)


@pytest.mark.parametrize("sign", [1.0, -1.0], ids=["pos", "neg"])
@pytest.mark.parametrize(
    ("axis", "what"),
    [(0, "roll right"), (1, "nose up"), (2, "nose right")],
    ids=["roll", "pitch", "yaw"],
)
def test_mixer_command_turns_the_airframe_the_right_way(axis: int, what: str, sign: float) -> None:
    cmd = [0.0, 0.0, 0.0]
    cmd[axis] = sign * AXIS_US
    rates = _rates_dps(_fly_open_loop(*cmd))
    main = rates[axis]
    others = [abs(r) for i, r in enumerate(rates) if i != axis]
    assert sign * main > 5.0, f"{sign:+} command must {what} (or the opposite): rates {rates}"
    assert max(others) < 0.05 * abs(main) + 0.5, f"cross-coupling: rates {rates}"


def test_zero_command_keeps_the_hover() -> None:
    rates = _rates_dps(_fly_open_loop(0.0, 0.0, 0.0))
    assert max(abs(r) for r in rates) < 1e-6


def test_mixer_factors_match_the_airframe_geometry() -> None:
    """pwm_i = roll·r_i + … : a motor left of the roll axis (y < 0) speeds up for +roll, a front
    motor (x > 0) for +pitch, a CCW prop (reaction torque +z) for +yaw."""
    from autopilot.mixer import PITCH_FACTORS, ROLL_FACTORS, YAW_FACTORS

    af = f450(2200)
    for i, (x, y) in enumerate(af.motor_positions_m):
        assert ROLL_FACTORS[i] == (1.0 if y < 0.0 else -1.0), f"M{i + 1} at ({x}, {y})"
        assert PITCH_FACTORS[i] == (1.0 if x > 0.0 else -1.0), f"M{i + 1} at ({x}, {y})"
        assert YAW_FACTORS[i] == af.yaw_sign(i), f"M{i + 1}"
    # ArduCopter X numbering: M1 front-right CCW, M2 rear-left CCW, M3 front-left CW, M4 rear-right
    quadrants = [(x > 0.0, y > 0.0) for x, y in af.motor_positions_m]
    assert quadrants == [(True, True), (False, False), (True, False), (False, True)]
    assert tuple(af.motor_ccw) == (True, True, False, False)


# --- closed loop: sticks → true attitude ------------------------------------------------------


def _hover_then_stick(**stick: float) -> ClosedLoop:
    loop = ClosedLoop(ScenarioConfig(seed=0))
    loop.arm()
    loop.takeoff(HOVER_ALT_M)
    assert loop.vehicle.set_mode(STABILIZE)[0]
    loop.pilot_alt_m = HOVER_ALT_M
    loop.run_for(0.5)
    loop.sticks(**stick)
    loop.run_for(1.0)
    return loop


@pytest.mark.parametrize("sign", [1.0, -1.0], ids=["pos", "neg"])
def test_roll_stick_rolls_that_way(sign: float) -> None:
    loop = _hover_then_stick(roll=0.3 * sign)  # 0.3 × ANGLE_MAX
    expected = 0.3 * loop.vehicle.params["ANGLE_MAX"]
    t = loop.sim.truth()
    assert sign * math.degrees(t.roll_rad) == pytest.approx(expected, abs=0.3 * expected)
    assert abs(math.degrees(t.pitch_rad)) < 2.0


@pytest.mark.parametrize("sign", [1.0, -1.0], ids=["pos", "neg"])
def test_pitch_stick_pitches_that_way(sign: float) -> None:
    loop = _hover_then_stick(pitch=0.3 * sign)
    expected = 0.3 * loop.vehicle.params["ANGLE_MAX"]
    t = loop.sim.truth()
    assert sign * math.degrees(t.pitch_rad) == pytest.approx(expected, abs=0.3 * expected)
    assert abs(math.degrees(t.roll_rad)) < 2.0


@pytest.mark.parametrize("sign", [1.0, -1.0], ids=["pos", "neg"])
def test_yaw_stick_turns_that_way(sign: float) -> None:
    loop = _hover_then_stick(yaw=0.5 * sign)
    expected = 0.5 * loop.vehicle.params["PILOT_Y_RATE"]
    r = math.degrees(loop.sim.truth().r_rps)
    assert sign * r == pytest.approx(expected, abs=0.3 * expected)
    assert sign * loop.trace.r_dps[-200] > 0.0  # it has been turning that way for a while
