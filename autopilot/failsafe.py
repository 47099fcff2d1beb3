"""Failsafes: pilot-input (RC) loss, sensor loss and battery, judged on the vehicle clock.

``FS_RC_TIMEOUT`` defaults to 3 s, ArduCopter's RC_OVERRIDE_TIME: pilot input arrives as
RC_CHANNELS_OVERRIDE / MANUAL_CONTROL, which ground stations send at 1 Hz or more (MAVProxy: 1 Hz).

The monitor only decides *which* failsafe is active; the vehicle acts: on the ground it disarms,
in the air it levels and descends at ``FS_DESC_SPEED`` until it lands, then disarms.
"""

from __future__ import annotations

from collections.abc import Mapping
from enum import IntFlag

from autopilot.params import ParamDecl

PARAMS = (
    ParamDecl("FS_RC_ENABLE", 1, 0, 1, "", "RC-loss failsafe: 0 off, 1 level and descend", True),
    ParamDecl("FS_RC_TIMEOUT", 3.0, 0.1, 10.0, "s", "pilot input silent this long = RC loss"),
    ParamDecl("FS_DESC_SPEED", 0.8, 0.1, 5.0, "m/s", "descent rate of the failsafe descent"),
    ParamDecl("BATT_LOW_VOLT", 14.0, 0.0, 60.0, "V", "battery low warning below this (0 off)"),
    ParamDecl("BATT_CRT_VOLT", 13.2, 0.0, 60.0, "V", "battery critical: descend and land (0 off)"),
    ParamDecl("BATT_FS_TIME", 3.0, 0.1, 30.0, "s", "voltage must stay low this long to trigger"),
)


class Failsafe(IntFlag):
    NONE = 0
    RC = 1
    SENSORS = 2
    BATTERY_LOW = 4
    BATTERY_CRITICAL = 8


_RC = int(Failsafe.RC)
_SENSORS = int(Failsafe.SENSORS)
_BATT_LOW = int(Failsafe.BATTERY_LOW)
_BATT_CRT = int(Failsafe.BATTERY_CRITICAL)
_BATTERY_BITS = _BATT_LOW | _BATT_CRT


class FailsafeMonitor:
    """Tracks the failsafe conditions; ``active`` holds the current :class:`Failsafe` bits."""

    __slots__ = (
        "_batt_crt_since_us",
        "_batt_low_since_us",
        "_seen_healthy",
        "active",
        "batt_crt_v",
        "batt_low_v",
        "batt_time_s",
        "desc_speed_mps",
        "rc_enabled",
        "rc_timeout_us",
    )

    def __init__(self) -> None:
        self.active = 0
        self.rc_enabled = True
        self.rc_timeout_us = 3_000_000
        self.desc_speed_mps = 0.8
        self.batt_low_v = 14.0
        self.batt_crt_v = 13.2
        self.batt_time_s = 3.0
        self._batt_low_since_us = -1
        self._batt_crt_since_us = -1
        self._seen_healthy = False  # no sensor failsafe while still booting (calibrating)

    def configure(self, v: Mapping[str, float]) -> None:
        self.rc_enabled = bool(v["FS_RC_ENABLE"])
        self.rc_timeout_us = int(v["FS_RC_TIMEOUT"] * 1e6)
        self.desc_speed_mps = v["FS_DESC_SPEED"]
        self.batt_low_v = v["BATT_LOW_VOLT"]
        self.batt_crt_v = v["BATT_CRT_VOLT"]
        self.batt_time_s = v["BATT_FS_TIME"]

    def reset(self) -> None:
        """Clear latched battery failsafes (on disarm)."""
        self.active = 0
        self._batt_low_since_us = -1
        self._batt_crt_since_us = -1

    def update(
        self,
        t_us: int,
        pilot_present: bool,
        pilot_time_us: int,
        sensors_healthy: bool,
        battery_v: float,
    ) -> int:
        """Re-evaluate at ``t_us``; returns the active :class:`Failsafe` bits as a plain int
        (IntFlag arithmetic costs microseconds in the control step). RC and sensor states clear
        when the cause goes away; battery states latch until :meth:`reset`."""
        active = self.active & _BATTERY_BITS
        if self.rc_enabled and (not pilot_present or t_us - pilot_time_us > self.rc_timeout_us):
            active |= _RC
        if sensors_healthy:
            self._seen_healthy = True
        elif self._seen_healthy:
            active |= _SENSORS
        if battery_v < self.batt_low_v or self._batt_low_since_us >= 0:
            hold_us = self.batt_time_s * 1e6
            self._batt_low_since_us, low = _held_below(
                battery_v, self.batt_low_v, self._batt_low_since_us, t_us, hold_us
            )
            self._batt_crt_since_us, crt = _held_below(
                battery_v, self.batt_crt_v, self._batt_crt_since_us, t_us, hold_us
            )
            if low:
                active |= _BATT_LOW
            if crt:
                active |= _BATT_CRT
        self.active = active
        return active


def _held_below(value: float, limit: float, since_us: int, t_us: int, hold_us: float) -> tuple:
    """(new since_us, triggered) for "value below limit for hold_us"; limit 0 disables."""
    if limit <= 0.0 or not value < limit:  # NaN counts as not below: no spurious trigger
        return -1, False
    if since_us < 0:
        return t_us, False
    return since_us, t_us - since_us >= hold_us


_FS_TEXT = (
    (_RC, "RC lost", ": level and descend"),
    (_SENSORS, "sensors unhealthy", ""),
    (_BATT_LOW, "battery low", ""),
    (_BATT_CRT, "battery critical", ": level and descend"),
)


def failsafe_messages(old: int, new: int, armed: bool) -> list[tuple[int, str]]:
    """(MAV_SEVERITY, text) for every failsafe that started or cleared between two states.

    RC and battery failsafes only matter (and are only announced, started or cleared) while
    armed.
    """
    started = new & ~old
    cleared = old & ~new
    msgs: list[tuple[int, str]] = []
    for flag, text, action in _FS_TEXT:
        if started & flag:
            if armed or flag == _SENSORS:
                sev = 4 if flag == _BATT_LOW else 2  # WARNING, CRITICAL
                msgs.append((sev, f"Failsafe: {text}{action}"))
        elif cleared & flag and (armed or flag == _SENSORS):
            msgs.append((5, f"Failsafe cleared: {text}"))  # NOTICE
    return msgs
