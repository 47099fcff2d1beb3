"""Pilot input: the vehicle's RC receiver and the ground's overrides → one PilotInput.

Sources, per channel (ch1 roll, ch2 pitch, ch3 throttle, ch4 yaw, ch5 flight-mode switch):

* the **receiver** — in SITL the sim's transmitter, ``HIL_RC_INPUTS_RAW`` on the sim link
  (:meth:`PilotMapper.receiver`). A frame with throttle below ``RX_FS_THROTTLE_US`` (ArduCopter's
  FS_THR_VALUE) or RSSI 0 is the receiver's own failsafe: it counts as no frame.
* **overrides** from a GCS or script, which take precedence per channel as ArduCopter's do:
  ``RC_CHANNELS_OVERRIDE`` (1000–2000 µs, clamped; ``UINT16_MAX`` = no change to that channel,
  ``0`` = release it) and ``MANUAL_CONTROL`` (x pitch, forward positive = nose down; y roll; r
  yaw, ±1000; z throttle 0..1000; ``INT16_MAX`` = no change to that axis). An override lapses
  ``OVERRIDE_TIMEOUT_US`` of vehicle time after it was last sent (ArduCopter's
  RC_OVERRIDE_TIME), and the receiver is used again.

:attr:`PilotMapper.input` is ``present`` while any stick channel has a source, stamped with the
vehicle clock of the newest frame among the sources in use: the core's RC-loss failsafe judges
its age (a silent receiver and no live override = RC loss). Values that are not channels (out
of 800..2200 µs) are refused and counted; nothing here raises.
"""

from __future__ import annotations

import math

from autopilot.types import PilotInput

UINT16_MAX = 65535
INT16_MAX = 32767
PWM_VALID = (800, 2200)
OVERRIDE_TIMEOUT_US = 3_000_000  # ArduCopter RC_OVERRIDE_TIME default
RX_FS_THROTTLE_US = 975  # ArduCopter FS_THR_VALUE default: below it the receiver is in failsafe
_CHANNELS = 5  # roll, pitch, throttle, yaw (the sticks), mode switch
_STICKS = 4
_NEVER = -(2**62)


def _clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


def stick_to_pwm(x: float) -> int:
    """A centred stick ∈ [−1, 1] → µs."""
    return round(1500 + 500 * _clamp(x, -1.0, 1.0))


def throttle_to_pwm(x: float) -> int:
    return round(1000 + 1000 * _clamp(x, 0.0, 1.0))


def _pwm_to_value(i: int, pwm: int) -> float:
    """Channel ``i`` (0-based) µs → its normalized stick (ch5: the µs themselves)."""
    if i == 2:
        return (pwm - 1000) / 1000.0
    if i == 4:
        return float(pwm)
    return (pwm - 1500) / 500.0


class PilotMapper:
    """Holds the pilot state; :attr:`input` is the one :class:`PilotInput` given to the core.
    :meth:`update` brings it up to the vehicle clock (an override may have lapsed)."""

    def __init__(self) -> None:
        self.input = PilotInput()
        # per channel: the override (normalized; ch5 in µs) and when it was last sent
        self._ovr: list[float | None] = [None] * _CHANNELS
        self._ovr_us: list[int] = [_NEVER] * _CHANNELS
        # the receiver's last good frame (normalized; ch5 in µs), when, and its RSSI (0..255)
        self._rx: list[float] | None = None
        self._rx_raw: list[int] = []  # the last good frame as received (µs)
        self._rx_us = _NEVER
        self.rx_rssi = 0
        self.rx_frames = 0
        self.rx_failsafe_frames = 0
        self.rejected = 0
        self._lapse_at_us = 2**62  # the next moment an override lapses

    # ------------------------------------------------------------------ sources
    def receiver(self, chans_us: list[int], rssi: int, t_us: int) -> None:
        """A receiver frame (channels 1..5 in µs at least; RSSI 0..255 or 255 unknown)."""
        if chans_us == self._rx_raw and rssi == self.rx_rssi and rssi:
            self._rx_us = t_us  # the same sticks again (a transmitter repeats itself): restamp
            self.rx_frames += 1
            self.update(t_us, force=True)
            return
        if len(chans_us) < _CHANNELS or any(
            not PWM_VALID[0] <= c <= PWM_VALID[1] for c in chans_us[:_STICKS]
        ):
            self.rejected += 1
            return
        if chans_us[2] < RX_FS_THROTTLE_US or rssi == 0:
            self.rx_failsafe_frames += 1  # the receiver says it has lost the transmitter
            return
        self._rx = [_pwm_to_value(i, int(_clamp(c, 1000, 2000))) for i, c in enumerate(chans_us[:4])]
        mode = chans_us[4]
        self._rx.append(float(mode) if PWM_VALID[0] <= mode <= PWM_VALID[1] else 0.0)
        self._rx_us = t_us
        self._rx_raw = list(chans_us)
        self.rx_rssi = rssi
        self.rx_frames += 1
        self.update(t_us, force=True)

    def rc_override(self, chans: list[int], t_us: int) -> bool:
        """Apply channels 1..5 of an RC_CHANNELS_OVERRIDE; True when anything changed."""
        changed = False
        for i in range(_CHANNELS):
            v = chans[i] if i < len(chans) else UINT16_MAX
            if v == UINT16_MAX:
                continue
            if v == 0:
                if self._ovr[i] is not None:
                    self._ovr[i] = None
                    changed = True
                continue
            if not PWM_VALID[0] <= v <= PWM_VALID[1]:
                self.rejected += 1
                continue
            self._ovr[i] = _pwm_to_value(i, int(_clamp(v, 1000, 2000)))
            self._ovr_us[i] = t_us
            changed = True
        self.update(t_us, force=True)
        return changed

    def manual_control(self, x: int, y: int, z: int, r: int, t_us: int) -> bool:
        """Apply a MANUAL_CONTROL (overrides of channels 1..4); True when accepted."""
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
        values = (
            None if ay is None else ay / 1000.0,  # roll
            None if ax is None else -ax / 1000.0,  # pitch: forward (nose down) positive
            None if az is None else az / 1000.0,  # throttle
            None if ar is None else ar / 1000.0,  # yaw
        )
        for i, val in enumerate(values):
            if val is not None:
                self._ovr[i] = val
                self._ovr_us[i] = t_us
        self.update(t_us, force=True)
        return True

    # ------------------------------------------------------------------ the merged input
    def update(self, t_us: int, force: bool = False) -> None:
        """Recompute :attr:`input` for vehicle time ``t_us`` (cheap when nothing can have
        changed: only an arrival or an override lapsing changes it)."""
        if not force and t_us < self._lapse_at_us:
            return
        p, rx, ovr, ovr_us = self.input, self._rx, self._ovr, self._ovr_us
        lapse_at = 2**62
        newest = _NEVER
        any_stick = False
        values = [0.0, 0.0, 0.0, 0.0, 0.0]
        for i in range(_CHANNELS):
            o = ovr[i]
            if o is not None and t_us - ovr_us[i] <= OVERRIDE_TIMEOUT_US:
                values[i] = o
                stamp = ovr_us[i]
                lapse_at = min(lapse_at, stamp + OVERRIDE_TIMEOUT_US + 1)
            elif rx is not None:
                values[i] = rx[i]
                stamp = self._rx_us
            else:
                continue
            if i < _STICKS:
                any_stick = True
                newest = max(newest, stamp)
        self._lapse_at_us = lapse_at
        p.roll, p.pitch, p.throttle, p.yaw = values[0], values[1], values[2], values[3]
        p.mode_pwm_us = int(values[4])
        if any_stick:
            p.time_us = newest
            p.present = True
        else:
            p.present = False

    def restamp(self, t_us: int) -> None:
        """After the vehicle clock jumped back (a sim restart): keep the sources' ages sane."""
        self._ovr_us = [min(u, t_us) for u in self._ovr_us]
        self._rx_us = min(self._rx_us, t_us)
        if self.input.time_us > t_us:
            self.input.time_us = t_us
        self.update(t_us, force=True)

    def live(self, t_us: int, timeout_us: int) -> bool:
        """Pilot input present and no older than ``timeout_us`` (the core's FS_RC_TIMEOUT)."""
        return self.input.present and t_us - self.input.time_us <= timeout_us

    def receiver_live(self, t_us: int, timeout_us: int = 1_000_000) -> bool:
        """A good receiver frame within ``timeout_us`` of vehicle time."""
        return t_us - self._rx_us <= timeout_us

    def rc_pwm(self, live: bool = True) -> list[int]:
        """The pilot input as channel PWMs 1..5 (RC_CHANNELS telemetry); sticks 0 when there is
        none (or, ``live`` False, when it is too old to be used)."""
        p = self.input
        if not (p.present and live):
            return [0, 0, 0, 0, p.mode_pwm_us]
        return [
            stick_to_pwm(p.roll),
            stick_to_pwm(p.pitch),
            throttle_to_pwm(p.throttle),
            stick_to_pwm(p.yaw),
            p.mode_pwm_us,
        ]
