import pytest

from autopilot.modes import climb_rate_from_stick, manual_throttle, mode_slot_from_pwm
from protocol.modes import IMPLEMENTED_MODES, FlightMode, mode_name, mode_number


def test_arducopter_numbers():
    assert mode_number("STABILIZE") == 0
    assert mode_number("acro") == 1
    assert mode_number("alt-hold") == 2
    assert mode_number("LAND") == 9 and mode_number("POSHOLD") == 16
    assert mode_name(2) == "ALT_HOLD"
    assert mode_name(99) == "MODE(99)"
    with pytest.raises(KeyError, match="unknown flight mode"):
        mode_number("WARP")


def test_every_mode_in_the_table_is_implemented():
    assert set(FlightMode) == IMPLEMENTED_MODES


@pytest.mark.parametrize(
    ("pwm", "slot"),
    [
        (0, 0),
        (800, 0),
        (1000, 1),
        (1230, 1),
        (1231, 2),
        (1400, 3),
        (1500, 4),
        (1700, 5),
        (1749, 5),
        (1750, 6),
        (2000, 6),
        (2300, 0),
    ],
)
def test_ch5_bands(pwm, slot):
    assert mode_slot_from_pwm(pwm) == slot


def test_throttle_curve_mid_stick_is_hover():
    assert manual_throttle(0.0, 0.45) == 0.0
    assert manual_throttle(0.5, 0.45) == pytest.approx(0.45)
    assert manual_throttle(1.0, 0.45) == pytest.approx(1.0)


def test_climb_rate_dead_band():
    assert climb_rate_from_stick(0.55, 0.1, 2.5, 1.5) == 0.0
    assert climb_rate_from_stick(1.0, 0.1, 2.5, 1.5) == pytest.approx(2.5)
    assert climb_rate_from_stick(0.0, 0.1, 2.5, 1.5) == pytest.approx(-1.5)
    assert climb_rate_from_stick(0.8, 0.1, 2.5, 1.5) > 0.0
