"""Flight modes as objects (``autopilot/modes.py``): each turns the sticks into the targets of the
next stage; ``Vehicle.step`` runs whichever is selected (or the failsafe descent)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from autopilot import modes as m
from autopilot.params import make_registry
from autopilot.vehicle import Vehicle


def _targets(mode: m.Mode, roll: float, pitch: float, yaw: float, thr: float) -> m.ModeTargets:
    t = m.ModeTargets()
    mode.configure(make_registry())
    mode.targets(t, roll, pitch, yaw, thr)
    return t


def test_stabilize_angles_manual_throttle_with_angle_boost() -> None:
    t = _targets(m.Stabilize(), 0.5, -1.0, 0.25, 0.3)
    assert not t.rates and (t.roll_deg, t.pitch_deg) == (15.0, -30.0)  # ANGLE_MAX 30
    assert t.yaw_rate_dps == 22.5  # PILOT_Y_RATE 90
    assert t.manual_throttle and t.angle_boost and t.wants_up and t.climb_mps == 0.0
    assert not _targets(m.Stabilize(), 0, 0, 0, 0.01).wants_up  # throttle low: stays down


def test_acro_rates_from_the_sticks() -> None:
    t = _targets(m.Acro(), 1.0, -0.5, 0.5, 0.0)
    assert t.rates and (t.roll_rate_dps, t.pitch_rate_dps, t.yaw_rate_dps) == (180.0, -90.0, 45.0)
    assert t.manual_throttle and not t.angle_boost and not t.wants_up


@pytest.mark.parametrize(("thr", "climb"), [(0.5, 0.0), (0.55, 0.0), (1.0, 2.5), (0.0, -1.5)])
def test_alt_hold_throttle_is_a_climb_rate(thr: float, climb: float) -> None:
    t = _targets(m.AltHold(), 0.0, 0.0, 0.0, thr)
    assert not t.manual_throttle and t.climb_mps == pytest.approx(climb)
    assert t.wants_up == (climb > 0.0)


def test_failsafe_descent_ignores_the_sticks() -> None:
    t = _targets(m.FailsafeDescent(), 1.0, 1.0, 1.0, 1.0)
    assert (t.roll_deg, t.pitch_deg, t.yaw_rate_dps) == (0.0, 0.0, 0.0) and not t.rates
    assert t.climb_mps == -0.8 and not t.wants_up and not t.manual_throttle  # FS_DESC_SPEED


def test_the_vehicle_runs_the_selected_mode() -> None:
    v = Vehicle()
    assert v.mode_obj.number == m.STABILIZE
    assert v.set_mode(m.ACRO)[0] and v.mode_obj is v.modes[m.ACRO]
    ok, text = v.set_mode(7)  # CIRCLE: ArduCopter has it, this vehicle does not
    assert not ok and text == "Mode change to MODE(7) refused: not available"
    assert not v.set_mode(3)[0]  # AUTO: there is no mission
    ok, text = v.set_mode(5)  # LOITER needs a position, and there has been no GPS
    assert not ok and text == "Mode change to LOITER refused: no position estimate (GPS)"
    assert v.mode == m.ACRO and v.mode_obj is v.modes[m.ACRO]


_REFUSING_MODE = """
from autopilot import modes as m
from autopilot.vehicle import Vehicle

class NeedsGps(m.Mode):
    def requires(self) -> str:
        return "no position estimate"

v = Vehicle()
v.modes[m.ALT_HOLD] = NeedsGps(m.ALT_HOLD, False)
ok, text = v.set_mode(m.ALT_HOLD)
assert not ok and text == "Mode change to ALT_HOLD refused: no position estimate", text
assert v.mode == m.STABILIZE and v.mode_obj is v.modes[m.STABILIZE]
assert any(e.text == text for e in v.pop_events())
v.modes[m.STABILIZE] = NeedsGps(m.STABILIZE, True)  # the mode flown now lacks it: no arming
assert any("STABILIZE: no position estimate" in f.message for f in v.prearm_failures())
print("refused")
"""


def test_a_mode_that_cannot_be_entered_says_why() -> None:
    """Through a mode whose ``requires`` refuses (a subclass: pure Python, since compiled
    classes cannot be subclassed by interpreted code)."""
    r = subprocess.run([sys.executable, "-c", _REFUSING_MODE], capture_output=True, text=True,
                       env={**os.environ, "QUADPILOT_PURE": "1"}, timeout=120)  # fmt: skip
    assert r.returncode == 0 and r.stdout.strip() == "refused", r.stderr


def test_mode_parameters_take_effect_on_a_set() -> None:
    v = Vehicle()
    v.params.set("ANGLE_MAX", 45.0)
    t = m.ModeTargets()
    v.mode_obj.targets(t, 1.0, 0.0, 0.0, 0.0)
    assert t.roll_deg == 45.0


def test_the_mode_objects_are_the_modes_the_table_calls_implemented() -> None:
    from protocol.modes import IMPLEMENTED_MODES

    assert set(Vehicle().modes) == set(IMPLEMENTED_MODES)
