"""Sticks from the keyboard (pure: every call takes ``now_s``).

A terminal reports key presses, and repeats while a key is held, but no releases. So roll,
pitch and yaw stay deflected for a while after each press and spring back to centre when the
presses stop: ``FIRST_HOLD_S`` after a single press (longer than a keyboard's auto-repeat delay,
so holding a key never flickers), ``REPEAT_HOLD_S`` after the last repeat of a held key; a
press never shortens a hold already running.

The throttle follows the flight mode's meaning of the stick (:attr:`KeyboardSticks.climb_rate`,
set from the vehicle's mode by :func:`throttle_is_climb_rate`):

* **climb rate** (ALT_HOLD, LOITER, POSHOLD, GUIDED, …: mid-stick holds the height): ``w`` / ``s``
  deflect the throttle to ``0.5 ± climb_deflection / 2`` and it springs back to mid-stick like
  the other axes (hold ``w`` to climb, let go to hold the height);
* **manual** (STABILIZE, ACRO): the throttle is the stick position; ``w`` / ``s`` step it by
  ``throttle_step`` and it stays where it was put.

Sticks are *active* from the first stick key until :meth:`release`, and always go active at
idle throttle: mid-stick (hold) in a climb-rate mode; 0 in a manual-throttle one on the ground
(in the air mid-stick, the vehicle's hover throttle: 0 would drop it). While active the app
sends them at ``SEND_HZ`` (RC_CHANNELS_OVERRIDE for ArduPilot-style vehicles, MANUAL_CONTROL
otherwise); released, channels 1–4 are handed back (override value 0).

Conventions: roll, yaw ∈ [−1, 1] right positive; pitch ∈ [−1, 1] nose up positive (the
forward key pushes the stick forward: nose down, negative); throttle ∈ [0, 1].
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

FIRST_HOLD_S = 0.7
REPEAT_HOLD_S = 0.15
REPEAT_GAP_S = 0.2  # presses closer than this are the key repeating
SEND_HZ = 25.0
AXES = ("roll", "pitch", "yaw")
THROTTLE = "throttle"  # the spring axis of a climb-rate throttle (−1..1 about mid-stick)
RC_RELEASE = 0  # RC_CHANNELS_OVERRIDE: 0 hands a channel back
RC_IGNORE = 65535  # UINT16_MAX: leave this channel as it is
MID_STICK = 0.5

# ArduCopter's manual-throttle modes (Mode::has_manual_throttle, and DRIFT, which its arming
# check treats as one): STABILIZE 0, ACRO 1, DRIFT 11, TURTLE 28. Every other copter mode reads
# the stick as a climb rate (ALT_HOLD, LOITER, POSHOLD, …) or flies itself (GUIDED, AUTO, RTL,
# LAND: mid-stick is neutral there). quadpilot uses ArduCopter's numbers (protocol/modes.py).
ARDUCOPTER_MANUAL_THROTTLE = frozenset({0, 1, 11, 28})
# PX4 main modes with the stick as the throttle: MANUAL 1, ACRO 5, STABILIZED 7, RATTITUDE 8
# (ALTCTL and POSCTL: climb rate; AUTO and OFFBOARD fly themselves).
PX4_MANUAL_THROTTLE = frozenset({1, 5, 7, 8})
_MANUAL_WORDS = ("STABILIZE", "ACRO", "MANUAL", "DRIFT", "RATTITUDE", "TURTLE")
_MAV_AUTOPILOT_ARDUPILOTMEGA = 3
_MAV_AUTOPILOT_PX4 = 12


def throttle_is_climb_rate(autopilot: int, custom_mode: int, mode_name: str,
                           copter_numbers: bool = True) -> bool:  # fmt: skip
    """Is the throttle stick a climb rate (mid = hold height) in this mode? ArduPilot copters
    (and quadpilot) by mode number, PX4 by main mode, anything else by the mode's name (a
    vehicle announcing AVAILABLE_MODES, a generic one): the stabilize/acro/manual family is
    manual throttle, the rest climb-rate; an unknown mode counts as manual (the stick stays
    where it was put, the older and safer model)."""
    if autopilot == _MAV_AUTOPILOT_ARDUPILOTMEGA and copter_numbers:
        return custom_mode not in ARDUCOPTER_MANUAL_THROTTLE
    if autopilot == _MAV_AUTOPILOT_PX4:
        return (custom_mode >> 16) & 0xFF not in PX4_MANUAL_THROTTLE
    name = mode_name.upper()
    if not name or name.startswith("MODE(") or name == "—":
        return False
    return not any(word in name for word in _MANUAL_WORDS)


@dataclass
class _Axis:
    value: float = 0.0
    last_press_s: float = -1e9
    until_s: float = -1e9  # deflected until then, then back to centre


@dataclass
class KeyboardSticks:
    deflection: float = 0.5  # fraction of full stick one key gives
    # climb-rate throttle: one key moves the stick this fraction of its half-travel from mid
    # (0.8 / 0.2: with ArduCopter's 10 % dead band, half the PILOT_SPEED_UP / _DN rates)
    climb_deflection: float = 0.6
    throttle_step: float = 0.05
    manual_throttle: float = 0.0  # the throttle stick of the manual-throttle model
    active: bool = False
    climb_rate: bool = False  # the throttle model in force (see module)
    in_air: bool = False
    _axes: dict[str, _Axis] = field(default_factory=lambda: {a: _Axis() for a in (*AXES, THROTTLE)})

    # ---- the model ---------------------------------------------------------------------------
    @property
    def model_label(self) -> str:
        """``thr: climb-rate`` or ``thr: manual``: which throttle model is in force."""
        return "thr: climb-rate" if self.climb_rate else "thr: manual"

    def set_model(self, climb_rate: bool, in_air: bool) -> None:
        """Follow the vehicle's mode (and whether it flies). Into a climb-rate mode the stick
        is at mid (hold); into a manual-throttle one it stays at mid in the air (the hover
        throttle: as a real stick left at mid would) and goes to 0 on the ground."""
        self.in_air = in_air
        if climb_rate == self.climb_rate:
            return
        self.climb_rate = climb_rate
        self._axes[THROTTLE] = _Axis()
        if not climb_rate:
            self.manual_throttle = MID_STICK if in_air else 0.0

    def activate(self) -> None:
        """Going active: the throttle at idle, whatever it was when last released."""
        if self.active:
            return
        self.active = True
        self._axes[THROTTLE] = _Axis()
        self.manual_throttle = MID_STICK if self.in_air else 0.0

    # ---- keys --------------------------------------------------------------------------------
    def press(self, axis: str, direction: float, now_s: float) -> None:
        """A stick key: deflect ``axis`` by ``direction`` (±1) × :attr:`deflection`."""
        self.activate()
        self._deflect(axis, direction * self.deflection, now_s)

    def _deflect(self, axis: str, value: float, now_s: float) -> None:
        a = self._axes[axis]
        value = max(-1.0, min(1.0, value))
        live = a.value != 0.0 and now_s <= a.until_s
        repeating = live and a.value == value and now_s - a.last_press_s < REPEAT_GAP_S
        hold_s = REPEAT_HOLD_S if repeating else FIRST_HOLD_S
        until = now_s + hold_s
        a.until_s = max(a.until_s, until) if live and a.value == value else until
        a.value, a.last_press_s = value, now_s

    def hold(self, axis: str, value: float, until_s: float, now_s: float) -> None:
        """A scripted stick: ``axis`` at ``value`` (−1..1) until ``until_s``, then back to
        centre (a step test). Activates the sticks."""
        self.activate()
        a = self._axes[axis]
        a.value = max(-1.0, min(1.0, value))
        a.last_press_s, a.until_s = now_s, until_s

    def throttle_by(self, steps: int, now_s: float) -> None:
        """The throttle keys: a climb/descent that springs back (climb-rate model) or a step
        that stays (manual)."""
        self.activate()
        if self.climb_rate:
            if steps:
                self._deflect(THROTTLE, math.copysign(self.climb_deflection, steps), now_s)
            return
        stepped = self.manual_throttle + steps * self.throttle_step
        self.manual_throttle = round(max(0.0, min(1.0, stepped)), 4)

    def set_throttle(self, fraction: float, now_s: float) -> None:
        """``:throttle PCT``: the stick put at ``fraction`` and left there (in a climb-rate mode
        too, until the next throttle key: MAVProxy's ``rc 3 PWM``)."""
        if fraction != fraction:  # NaN
            return
        fraction = max(0.0, min(1.0, fraction))
        self.activate()
        if self.climb_rate:
            self.hold(THROTTLE, (fraction - MID_STICK) / MID_STICK, math.inf, now_s)
        else:
            self.manual_throttle = fraction

    def centre(self) -> None:
        """Roll, pitch and yaw to centre; a climb-rate throttle to mid (hold)."""
        for a in self._axes.values():
            a.value = 0.0

    def release(self) -> None:
        """Hand control back (the app sends the release values once)."""
        self.centre()
        self.active = False

    # ---- reading -----------------------------------------------------------------------------
    def value(self, axis: str, now_s: float) -> float:
        a = self._axes[axis]
        if a.value and now_s > a.until_s:
            a.value = 0.0  # the key is no longer held: spring back
        return a.value

    def throttle(self, now_s: float) -> float:
        """The throttle stick now (0..1)."""
        if self.climb_rate:
            return MID_STICK + MID_STICK * self.value(THROTTLE, now_s)
        return self.manual_throttle

    def values(self, now_s: float) -> tuple[float, float, float, float]:
        """(roll, pitch, yaw, throttle) now."""
        return (self.value("roll", now_s), self.value("pitch", now_s), self.value("yaw", now_s),
                self.throttle(now_s))  # fmt: skip

    # ---- wire forms ------------------------------------------------------------------------
    def rc_override(self, now_s: float) -> tuple[int, ...]:
        """Channels 1–8 for RC_CHANNELS_OVERRIDE: 1–4 the sticks (AETR: roll, pitch, throttle,
        yaw in µs), 5–8 untouched; all four released when not active."""
        if not self.active:
            return (RC_RELEASE,) * 4 + (RC_IGNORE,) * 4
        roll, pitch, yaw, thr = self.values(now_s)
        return (
            round(1500 + 500 * roll), round(1500 + 500 * pitch), round(1000 + 1000 * thr),
            round(1500 + 500 * yaw), RC_IGNORE, RC_IGNORE, RC_IGNORE, RC_IGNORE,
        )  # fmt: skip

    def manual_control(self, now_s: float) -> tuple[int, int, int, int]:
        """MANUAL_CONTROL x (pitch forward +), y (roll right +), z (throttle 0..1000), r (yaw)."""
        roll, pitch, yaw, thr = self.values(now_s)
        return round(-1000 * pitch), round(1000 * roll), round(1000 * thr), round(1000 * yaw)
