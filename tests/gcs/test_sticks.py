"""The keyboard stick model (pure, on a hand-driven clock): the throttle as a climb rate that
springs back to mid-stick in the climb-rate modes, as a stick that stays where it was put in
the manual-throttle ones; always active at idle; the model chosen from the vehicle's mode."""

from __future__ import annotations

import pytest

from gcs.sticks import (
    ARDUCOPTER_MANUAL_THROTTLE,
    FIRST_HOLD_S,
    REPEAT_HOLD_S,
    KeyboardSticks,
    throttle_is_climb_rate,
)
from protocol.ground.mode_tables import ARDUCOPTER_MODES, PX4_MODES

ARDUPILOT, PX4, GENERIC = 3, 12, 0


def _climb_rate(in_air: bool = False) -> KeyboardSticks:
    k = KeyboardSticks()
    k.set_model(True, in_air)
    return k


def test_climb_rate_throttle_key_climbs_then_springs_back_to_mid() -> None:
    k = _climb_rate()
    k.throttle_by(1, 10.0)
    assert k.active and k.throttle(10.0) == pytest.approx(0.8)  # above the 0.6 dead band
    assert k.throttle(10.0 + FIRST_HOLD_S - 0.01) == pytest.approx(0.8)
    assert k.throttle(10.0 + FIRST_HOLD_S + 0.01) == 0.5  # let go: hold the height
    k.throttle_by(-1, 20.0)
    assert k.throttle(20.0) == pytest.approx(0.2)
    assert k.throttle(21.0) == 0.5
    assert k.rc_override(21.0)[2] == 1500 and k.manual_control(21.0)[2] == 500


def test_a_held_throttle_key_climbs_until_its_repeats_stop_and_a_burst_is_not_shorter() -> None:
    k = _climb_rate()
    t = 0.0
    for _ in range(40):  # a held key: first press, then the terminal's repeats every 33 ms
        k.throttle_by(1, t)
        t += 0.033
    last = t - 0.033
    assert k.throttle(last + REPEAT_HOLD_S - 0.01) == pytest.approx(0.8)
    assert k.throttle(last + REPEAT_HOLD_S + 0.01) == 0.5
    k.throttle_by(1, 100.0)
    k.throttle_by(1, 100.1)  # two quick taps: at least as long as one
    assert k.throttle(100.0 + FIRST_HOLD_S - 0.01) == pytest.approx(0.8)


def test_manual_throttle_steps_and_stays() -> None:
    k = KeyboardSticks()  # manual (STABILIZE) is the model until the vehicle says otherwise
    assert k.model_label == "thr: manual"
    for _ in range(5):
        k.throttle_by(1, 0.0)
    assert k.throttle(0.0) == pytest.approx(0.25)
    assert k.throttle(100.0) == pytest.approx(0.25)  # it stays
    k.throttle_by(-1, 100.0)
    assert k.throttle(100.0) == pytest.approx(0.20)


@pytest.mark.parametrize("climb_rate, idle", [(False, 0.0), (True, 0.5)])
def test_sticks_go_active_at_idle_not_at_the_old_throttle(climb_rate: bool, idle: float) -> None:
    """`s` after `x` once resumed at the 25 % left from before."""
    k = KeyboardSticks()
    for _ in range(5):
        k.throttle_by(1, 0.0)  # 25 % (manual)
    k.release()
    k.set_model(climb_rate, in_air=False)
    k.throttle_by(-1, 50.0)  # `s`: take the sticks
    assert k.active
    assert k.throttle(50.0 + 1.0) == idle  # (a climb-rate `s` descends briefly first)
    k.release()
    k.activate()  # `:sticks on`
    assert k.throttle(60.0) == idle


def test_manual_throttle_in_the_air_goes_active_at_mid_stick() -> None:
    k = KeyboardSticks()
    k.set_model(False, in_air=True)
    k.press("roll", 1, 0.0)
    assert k.throttle(0.0) == 0.5  # the hover throttle of the curve: 0 would drop it


def test_mode_changes_move_the_throttle_where_a_real_stick_would_leave_it() -> None:
    k = KeyboardSticks()
    k.throttle_by(0, 0.0)
    k.set_model(True, in_air=False)  # ALT_HOLD on the ground: mid = hold, no climb
    assert k.throttle(0.0) == 0.5 and k.model_label == "thr: climb-rate"
    k.set_model(False, in_air=True)  # back to STABILIZE in the air: hover, not a drop
    assert k.throttle(0.0) == 0.5
    k.set_model(True, in_air=False)
    k.set_model(False, in_air=False)  # STABILIZE on the ground: idle
    assert k.throttle(0.0) == 0.0


def test_set_throttle_holds_in_both_models_and_centre_returns_a_climb_rate_to_mid() -> None:
    k = _climb_rate(in_air=True)
    k.set_throttle(0.7, 0.0)  # `:throttle 70`
    assert k.throttle(1000.0) == pytest.approx(0.7)  # held, as MAVProxy's `rc 3 1700`
    k.centre()
    assert k.throttle(1000.0) == 0.5
    m = KeyboardSticks()
    m.set_throttle(0.4, 0.0)
    assert m.throttle(1000.0) == pytest.approx(0.4)


def test_the_mode_decides_the_model() -> None:
    copter = {e.name: throttle_is_climb_rate(ARDUPILOT, e.custom_mode, e.name)
              for e in ARDUCOPTER_MODES}  # fmt: skip
    assert not copter["STABILIZE"] and not copter["ACRO"] and not copter["DRIFT"]
    for name in ("ALT_HOLD", "LOITER", "POSHOLD", "GUIDED", "AUTO", "RTL", "LAND", "SPORT"):
        assert copter[name], name
    px4 = {e.name: throttle_is_climb_rate(PX4, e.custom_mode, e.name) for e in PX4_MODES}
    assert not px4["Manual"] and not px4["Stabilized"] and not px4["Acro"]
    assert px4["Altitude"] and px4["Position"] and px4["Hold"]
    assert throttle_is_climb_rate(GENERIC, 7, "ALTITUDE_HOLD")  # AVAILABLE_MODES names
    assert not throttle_is_climb_rate(GENERIC, 0, "MANUAL")
    assert not throttle_is_climb_rate(GENERIC, 9, "MODE(9)")  # unknown: the stick stays put
    # an ArduPilot plane/rover numbers its modes otherwise: by name there
    assert not throttle_is_climb_rate(ARDUPILOT, 2, "STABILIZE", copter_numbers=False)


def test_our_vehicles_modes_agree_with_the_gcs_rule() -> None:
    """quadpilot flies ArduCopter's numbers: its own manual-throttle modes are the GCS's."""
    from autopilot.params import make_registry
    from autopilot.vehicle import Vehicle

    v = Vehicle(make_registry())
    for number, mode in v.modes.items():
        assert mode.manual_throttle == (number in ARDUCOPTER_MANUAL_THROTTLE), number
