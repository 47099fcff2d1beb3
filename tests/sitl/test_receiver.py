"""The vehicle's RC receiver and the ground's overrides (pure :class:`PilotMapper`), and the
sim's transmitter (pure :class:`sim.transmitter.Transmitter`); over UDP in
``tests/sitl/test_receiver_udp.py``."""

from __future__ import annotations

import math

import pytest

from autopilot.service.pilot import OVERRIDE_TIMEOUT_US, PilotMapper
from sim.transmitter import MODE_SLOT_PWM_US, Transmitter, mode_slot_pwm

NEUTRAL = [1500, 1500, 1000, 1500, 1165]
KEEP = 65535


def sticks(p: PilotMapper) -> tuple[float, float, float, float, int]:
    i = p.input
    return (i.roll, i.pitch, i.throttle, i.yaw, i.mode_pwm_us)


def test_the_receiver_alone_is_pilot_input() -> None:
    p = PilotMapper()
    assert not p.input.present
    p.receiver(NEUTRAL, 255, 1000)
    assert p.input.present and p.input.time_us == 1000
    assert sticks(p) == (0.0, 0.0, 0.0, 0.0, 1165)
    assert p.rc_pwm() == NEUTRAL
    p.receiver([2000, 1000, 1500, 1750, 1815], 200, 2000)
    assert sticks(p) == (1.0, -1.0, 0.5, 0.5, 1815) and p.rx_rssi == 200
    assert p.receiver_live(2000) and not p.receiver_live(2000 + 1_000_001)


def test_overrides_take_precedence_per_channel_and_release_to_the_receiver() -> None:
    p = PilotMapper()
    p.receiver(NEUTRAL, 255, 0)
    assert p.rc_override([KEEP, KEEP, 1600, KEEP, KEEP], 10)  # throttle only
    assert sticks(p) == (0.0, 0.0, 0.6, 0.0, 1165)
    p.rc_override([1250, KEEP, KEEP, KEEP, 1295], 20)  # roll and the mode switch too
    assert sticks(p) == (-0.5, 0.0, 0.6, 0.0, 1295)
    p.receiver([1500, 1700, 1000, 1500, 1165], 255, 30)  # the receiver moves pitch: used
    assert sticks(p) == (-0.5, 0.4, 0.6, 0.0, 1295)
    p.rc_override([0, KEEP, 0, KEEP, 0], 40)  # released: the receiver again
    assert sticks(p) == (0.0, 0.4, 0.0, 0.0, 1165)


def test_an_override_lapses_after_its_timeout() -> None:
    p = PilotMapper()
    p.receiver(NEUTRAL, 255, 0)
    p.rc_override([KEEP, KEEP, 1800, KEEP, KEEP], 1_000)
    for t in (1_000, 1_000 + OVERRIDE_TIMEOUT_US):
        p.receiver(NEUTRAL, 255, t)
        p.update(t)
        assert p.input.throttle == pytest.approx(0.8)
    t = 1_000 + OVERRIDE_TIMEOUT_US + 1
    p.update(t)  # no arrival: the lapse alone changes the input
    assert p.input.throttle == 0.0 and p.input.present
    p.rc_override([KEEP, KEEP, 1800, KEEP, KEEP], t)  # sent again: in force again
    assert p.input.throttle == pytest.approx(0.8)


def test_without_a_receiver_a_lapsed_override_is_no_input() -> None:
    p = PilotMapper()
    p.rc_override([1500, 1500, 1000, 1500, KEEP], 0)
    assert p.input.present
    p.update(OVERRIDE_TIMEOUT_US + 1)
    assert not p.input.present  # the core's RC-loss failsafe takes it from here


def test_input_time_is_the_newest_source_in_use() -> None:
    p = PilotMapper()
    p.receiver(NEUTRAL, 255, 100)
    p.rc_override([1600, KEEP, KEEP, KEEP, KEEP], 500)
    assert p.input.time_us == 500
    p.receiver(NEUTRAL, 255, 900)
    assert p.input.time_us == 900


def test_a_receiver_in_failsafe_or_out_of_range_is_not_input() -> None:
    p = PilotMapper()
    p.receiver([1500, 1500, 950, 1500, 1165], 255, 10)  # throttle below FS_THR_VALUE
    p.receiver(NEUTRAL, 0, 20)  # RSSI 0
    assert p.rx_failsafe_frames == 2 and not p.input.present
    p.receiver([1500, 1500, 3000, 1500, 1165], 255, 30)  # not a channel value
    p.receiver([1500, 1500], 255, 40)  # too few channels
    assert p.rejected == 2 and not p.input.present and p.rx_frames == 0


def test_manual_control_overrides_the_sticks() -> None:
    p = PilotMapper()
    p.receiver(NEUTRAL, 255, 0)
    assert p.manual_control(500, -1000, 1000, 32767, 10)  # yaw: no change (receiver's)
    assert sticks(p)[:4] == (-1.0, -0.5, 1.0, 0.0)
    assert not p.manual_control(math.nan, 0, 0, 0, 20)  # refused, nothing changed
    assert sticks(p)[:4] == (-1.0, -0.5, 1.0, 0.0) and p.rejected == 1
    p.update(10 + OVERRIDE_TIMEOUT_US + 1)
    assert sticks(p)[:4] == (0.0, 0.0, 0.0, 0.0)


def test_restamp_after_the_clock_jumped_back() -> None:
    p = PilotMapper()
    p.receiver(NEUTRAL, 255, 5_000_000)
    p.rc_override([KEEP, KEEP, 1700, KEEP, KEEP], 5_000_000)
    p.restamp(0)  # a new sim starts at 0: the override stays in force from there
    assert p.input.time_us == 0 and p.input.throttle == pytest.approx(0.7)
    p.update(OVERRIDE_TIMEOUT_US + 1)
    assert p.input.throttle == 0.0


# ---------------------------------------------------------------------------- the transmitter
def test_transmitter_defaults_and_mode_slots() -> None:
    tx = Transmitter()
    assert tx.channels_us == [1500, 1500, 1000, 1500, 1165, 1500, 1500, 1500]
    assert tx.on and tx.period_us == 20_000
    assert Transmitter(mode_slot=2).channels_us[4] == 1295
    assert [mode_slot_pwm(k) for k in range(1, 7)] == list(MODE_SLOT_PWM_US)
    from autopilot.modes import mode_slot_from_pwm  # the vehicle reads each as its slot

    assert [mode_slot_from_pwm(v) for v in MODE_SLOT_PWM_US] == [1, 2, 3, 4, 5, 6]
    for bad in (0, 7):
        with pytest.raises(ValueError, match="slot"):
            mode_slot_pwm(bad)
    for rate in (0.0, math.nan, 1000.0):
        with pytest.raises(ValueError, match="rate"):
            Transmitter(rate_hz=rate)


def test_transmitter_set_moves_sticks_and_switches_the_radio() -> None:
    tx = Transmitter()
    tx.set([0, math.nan, 1600, 0, 1295], off=False)
    assert tx.channels_us[:5] == [1500, 1500, 1600, 1500, 1295] and tx.on
    tx.set([], off=True)
    assert not tx.on and tx.channels_us[2] == 1600
    with pytest.raises(ValueError, match="channel 1"):
        tx.set([5000], off=False)
    assert not tx.on and tx.channels_us[0] == 1500  # refused: nothing changed
