"""Pilot input from the ground: RC_CHANNELS_OVERRIDE and MANUAL_CONTROL → one PilotInput.

* ``RC_CHANNELS_OVERRIDE``: ch1 roll, ch2 pitch, ch3 throttle, ch4 yaw, ch5 flight-mode switch,
  1000–2000 µs (clamped). As the MAVLink spec says: ``UINT16_MAX`` = no change to that channel,
  ``0`` = release it. With all four sticks released the pilot input is absent again
  (``present`` False: the core's RC-loss failsafe judges that).
* ``MANUAL_CONTROL``: x pitch (forward positive = nose down), y roll, r yaw (±1000), z throttle
  0..1000; ``INT16_MAX`` marks an axis as invalid (no change).

Both feed the same state, stamped with the vehicle clock of the moment it arrived. Values that
are not channels (out of 800..2200 µs) are refused and counted; nothing here raises.
"""

from __future__ import annotations

import math

from autopilot.types import PilotInput

UINT16_MAX = 65535
INT16_MAX = 32767
PWM_VALID = (800, 2200)
_STICKS = 4  # roll, pitch, throttle, yaw: channels 1..4


def _clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


def stick_to_pwm(x: float) -> int:
    """A centred stick ∈ [−1, 1] → µs."""
    return round(1500 + 500 * _clamp(x, -1.0, 1.0))


def throttle_to_pwm(x: float) -> int:
    return round(1000 + 1000 * _clamp(x, 0.0, 1.0))


class PilotMapper:
    """Holds the pilot state; :attr:`input` is the one :class:`PilotInput` given to the core."""

    def __init__(self) -> None:
        self.input = PilotInput()
        self.channels: list[int | None] = [None] * 5  # last override per channel 1..5
        self.rejected = 0

    def rc_override(self, chans: list[int], t_us: int) -> bool:
        """Apply channels 1..5 of an RC_CHANNELS_OVERRIDE; True when anything changed."""
        changed = False
        for i in range(5):
            v = chans[i] if i < len(chans) else UINT16_MAX
            if v == UINT16_MAX:
                continue
            if v == 0:
                if self.channels[i] is not None:
                    self.channels[i] = None
                    changed = True
                continue
            if not PWM_VALID[0] <= v <= PWM_VALID[1]:
                self.rejected += 1
                continue
            self.channels[i] = int(_clamp(v, 1000, 2000))
            changed = True
        self._apply_channels(t_us)
        return changed

    def _apply_channels(self, t_us: int) -> None:
        c = self.channels
        p = self.input
        if all(x is None for x in c[:_STICKS]):
            p.present = False
            p.mode_pwm_us = c[4] or 0
            return
        p.roll = (c[0] - 1500) / 500.0 if c[0] is not None else 0.0
        p.pitch = (c[1] - 1500) / 500.0 if c[1] is not None else 0.0
        p.throttle = (c[2] - 1000) / 1000.0 if c[2] is not None else 0.0
        p.yaw = (c[3] - 1500) / 500.0 if c[3] is not None else 0.0
        p.mode_pwm_us = c[4] or 0
        p.time_us = t_us
        p.present = True

    def manual_control(self, x: int, y: int, z: int, r: int, t_us: int) -> bool:
        """Apply a MANUAL_CONTROL; True when accepted."""
        axes = []
        for v, lo, hi in ((x, -1000, 1000), (y, -1000, 1000), (z, 0, 1000), (r, -1000, 1000)):
            if v == INT16_MAX:
                axes.append(None)
            elif not (isinstance(v, int | float) and math.isfinite(v)) or not (
                lo - 1000 <= v <= hi + 1000
            ):
                self.rejected += 1
                return False
            else:
                axes.append(_clamp(float(v), lo, hi))
        ax, ay, az, ar = axes
        p = self.input
        if ax is not None:
            p.pitch = -ax / 1000.0
        if ay is not None:
            p.roll = ay / 1000.0
        if az is not None:
            p.throttle = az / 1000.0
        if ar is not None:
            p.yaw = ar / 1000.0
        p.time_us = t_us
        p.present = True
        return True

    def restamp(self, t_us: int) -> None:
        """After the vehicle clock jumped back (a sim restart): keep the input's age sane."""
        if self.input.time_us > t_us:
            self.input.time_us = t_us

    def rc_pwm(self) -> list[int]:
        """The pilot input as channel PWMs 1..5 (RC_CHANNELS telemetry)."""
        p = self.input
        if not p.present:
            return [0, 0, 0, 0, p.mode_pwm_us]
        return [
            stick_to_pwm(p.roll),
            stick_to_pwm(p.pitch),
            throttle_to_pwm(p.throttle),
            stick_to_pwm(p.yaw),
            p.mode_pwm_us,
        ]
