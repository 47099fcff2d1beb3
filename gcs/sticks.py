"""Sticks from the keyboard (pure: every call takes ``now_s``).

A terminal reports key presses, and repeats while a key is held, but no releases. So roll,
pitch and yaw stay deflected for a while after each press and spring back to centre when the
presses stop: ``FIRST_HOLD_S`` after a single press (longer than a keyboard's auto-repeat delay,
so holding a key never flickers), ``REPEAT_HOLD_S`` once the key repeats. The throttle stays
where it was put. Sticks are *active* from the first stick key until :meth:`release`; while
active the app sends them at ``SEND_HZ`` (RC_CHANNELS_OVERRIDE for ArduPilot-style vehicles,
MANUAL_CONTROL otherwise); released, channels 1–4 are handed back (override value 0).

Conventions: roll, yaw ∈ [−1, 1] right positive; pitch ∈ [−1, 1] nose up positive (the
forward key pushes the stick forward: nose down, negative); throttle ∈ [0, 1].
"""

from __future__ import annotations

from dataclasses import dataclass, field

FIRST_HOLD_S = 0.7
REPEAT_HOLD_S = 0.15
REPEAT_GAP_S = 0.2  # presses closer than this are the key repeating
SEND_HZ = 25.0
AXES = ("roll", "pitch", "yaw")
RC_RELEASE = 0  # RC_CHANNELS_OVERRIDE: 0 hands a channel back
RC_IGNORE = 65535  # UINT16_MAX: leave this channel as it is


@dataclass
class _Axis:
    value: float = 0.0
    last_press_s: float = -1e9
    hold_s: float = 0.0


@dataclass
class KeyboardSticks:
    deflection: float = 0.5  # fraction of full stick one key gives
    throttle_step: float = 0.05
    throttle: float = 0.0
    active: bool = False
    _axes: dict[str, _Axis] = field(default_factory=lambda: {a: _Axis() for a in AXES})

    def press(self, axis: str, direction: float, now_s: float) -> None:
        """A stick key: deflect ``axis`` by ``direction`` (±1) × :attr:`deflection`."""
        a = self._axes[axis]
        value = max(-1.0, min(1.0, direction * self.deflection))
        repeating = a.value == value and now_s - a.last_press_s < REPEAT_GAP_S
        a.hold_s = REPEAT_HOLD_S if repeating else FIRST_HOLD_S
        a.value, a.last_press_s = value, now_s
        self.active = True

    def hold(self, axis: str, value: float, until_s: float, now_s: float) -> None:
        """A scripted stick: ``axis`` at ``value`` (−1..1) until ``until_s``, then back to
        centre (a step test). Activates the sticks."""
        a = self._axes[axis]
        a.value = max(-1.0, min(1.0, value))
        a.last_press_s, a.hold_s = now_s, max(0.0, until_s - now_s)
        self.active = True

    def throttle_by(self, steps: int) -> None:
        self.throttle = round(max(0.0, min(1.0, self.throttle + steps * self.throttle_step)), 4)
        self.active = True

    def set_throttle(self, fraction: float) -> None:
        if fraction == fraction:  # not NaN
            self.throttle = max(0.0, min(1.0, fraction))
            self.active = True

    def centre(self) -> None:
        for a in self._axes.values():
            a.value = 0.0

    def release(self) -> None:
        """Hand control back (the app sends the release values once)."""
        self.centre()
        self.active = False

    def value(self, axis: str, now_s: float) -> float:
        a = self._axes[axis]
        if a.value and now_s - a.last_press_s > a.hold_s:
            a.value = 0.0  # the key is no longer held: spring back
        return a.value

    def values(self, now_s: float) -> tuple[float, float, float, float]:
        """(roll, pitch, yaw, throttle) now."""
        return (self.value("roll", now_s), self.value("pitch", now_s), self.value("yaw", now_s),
                self.throttle)  # fmt: skip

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
