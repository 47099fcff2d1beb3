"""The pilot's RC transmitter in SITL: what the vehicle's receiver hears (docs/architecture.md §3).

Like ArduPilot's SITL, the sim gives the vehicle a radio, so any client can arm it without
sending sticks: channels 1..8 in µs, sent as ``HIL_RC_INPUTS_RAW`` at ``rate_hz`` of sim time
(:class:`sim.publisher.Publisher`). By default the sticks are centred, the throttle low and the
mode switch (ch5) in FLTMODE slot 1. ``on`` False is a transmitter switched off (or out of
range): the receiver falls silent, the vehicle's RC-loss failsafe judges that. Pure: moved by
:meth:`set` (the sim-control command :data:`protocol.hil.CMD_SIM_RC`), read by the publisher.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

# FLTMODE slot 1..6 → ch5 µs (the middle of ArduCopter's bands, as MAVProxy's `switch` sends)
MODE_SLOT_PWM_US = (1165, 1295, 1425, 1555, 1685, 1815)
NEUTRAL_US = (1500, 1500, 1000, 1500)  # roll, pitch, throttle low, yaw
CHANNELS = 8
PWM_RANGE_US = (800, 2200)


def mode_slot_pwm(slot: int) -> int:
    """The ch5 µs that selects FLTMODE ``slot`` (1..6)."""
    if not 1 <= slot <= len(MODE_SLOT_PWM_US):
        raise ValueError(f"FLTMODE slot must be 1..{len(MODE_SLOT_PWM_US)}, got {slot}")
    return MODE_SLOT_PWM_US[slot - 1]


@dataclass
class Transmitter:
    """Channels ``channels_us`` (1..8), sent every ``1/rate_hz`` s of sim time while ``on``."""

    rate_hz: float = 50.0
    mode_slot: int = 1
    on: bool = True
    rssi: int = 255
    channels_us: list[int] = field(default_factory=list)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate_hz) and 1.0 <= self.rate_hz <= 500.0):
            raise ValueError(f"RC rate must be 1..500 Hz, got {self.rate_hz}")
        if not self.channels_us:
            self.channels_us = [*NEUTRAL_US, mode_slot_pwm(self.mode_slot), 1500, 1500, 1500]

    @property
    def period_us(self) -> int:
        return round(1e6 / self.rate_hz)

    def set(self, chans_us: list[float], off: bool) -> None:
        """Move channels 1..len(chans_us) (0 or NaN: leave that one) and switch the radio on
        (``off`` False) or off. Raises ValueError, changing nothing, for a value out of
        800..2200 µs."""
        new = list(self.channels_us)
        for i, v in enumerate(chans_us[:CHANNELS]):
            if v != v or v == 0.0:  # NaN or 0: unchanged
                continue
            if not (math.isfinite(v) and PWM_RANGE_US[0] <= v <= PWM_RANGE_US[1]):
                raise ValueError(f"channel {i + 1}: {v!r} µs is not 800..2200")
            new[i] = round(v)
        self.channels_us = new
        self.on = not off
