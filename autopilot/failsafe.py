"""Failsafes: pilot-input (RC) loss, ground-station (GCS) loss, sensor loss, battery and
position (GPS) loss, judged on the vehicle clock (docs/architecture.md §3, Failsafes).

``FS_RC_TIMEOUT`` defaults to 3 s, ArduCopter's RC_OVERRIDE_TIME: pilot input arrives as
RC_CHANNELS_OVERRIDE / MANUAL_CONTROL, which ground stations send at 1 Hz or more (MAVProxy: 1 Hz).

The GCS is the system ``SYSID_MYGCS`` (255, ArduPilot's default: MAVProxy, QGroundControl and
our GCS send as 255): the service stamps each of its HEARTBEATs with the vehicle clock
(:meth:`FailsafeMonitor.gcs_heartbeat`); ``FS_GCS_TIMEOUT`` s without one is GCS loss, and only
once one was heard (ArduCopter's rule). Position loss is the position estimate going from
usable to not (``EST_GPS_TIMEOUT`` s without a fused fix: a plain timeout, as we have no EKF
variances for ArduCopter's FS_EKF_THRESH).

The monitor only decides *which* failsafe is active; the vehicle acts
(:mod:`autopilot.failsafe_actions`): RC loss levels and descends at ``FS_DESC_SPEED`` in the
pilot-flown modes (RTL or LAND in the position modes); GCS loss, the battery and position loss
switch mode as ArduCopter's FS_GCS_ENABLE, BATT_FS_LOW_ACT / BATT_FS_CRT_ACT and FS_EKF_ACTION
say, once, when they start while armed.
"""

from __future__ import annotations

from collections.abc import Mapping
from enum import IntFlag

from autopilot.params import ParamDecl

# Actions (ArduCopter's values; there is no SmartRTL here, so as ArduCopter does when SmartRTL
# is unavailable, "SmartRTL or RTL" is RTL and "SmartRTL or LAND" is LAND).
RC_OFF = 0  # FS_RC_ENABLE, ArduCopter's FS_THR_ENABLE values; the pilot-flown modes always
RC_RTL = 1  # fly the level descent (README: Departures)
RC_AUTO_OR_RTL = 2
RC_LAND = 3
RC_SMARTRTL_OR_RTL = 4
RC_SMARTRTL_OR_LAND = 5
GCS_OFF = 0
GCS_RTL = 1
GCS_AUTO_OR_RTL = 2  # continue the mission in AUTO, else RTL
GCS_SMARTRTL_OR_RTL = 3
GCS_SMARTRTL_OR_LAND = 4
GCS_LAND = 5
BATT_NONE = 0
BATT_LAND = 1
BATT_RTL = 2
BATT_SMARTRTL_OR_RTL = 3
BATT_SMARTRTL_OR_LAND = 4  # 5 (terminate: motors off in the air) is refused by the range
EKF_LAND = 1
EKF_ALT_HOLD = 2
EKF_LAND_EVEN_STABILIZE = 3

PARAMS = (
    ParamDecl("FS_RC_ENABLE", 1, 0, 5, "", "RC lost: 0 off, 1/4 RTL, 2 AUTO on, 3/5 LAND", True),
    ParamDecl("FS_RC_TIMEOUT", 3.0, 0.1, 10.0, "s", "pilot input silent this long = RC loss"),
    ParamDecl("FS_DESC_SPEED", 0.8, 0.1, 5.0, "m/s", "descent rate of the failsafe descent"),
    ParamDecl("FS_GCS_ENABLE", 0, 0, 5, "", "GCS lost: 0 off, 1/3 RTL, 2 AUTO on, 4/5 LAND", True),
    ParamDecl("FS_GCS_TIMEOUT", 5.0, 2.0, 120.0, "s", "no GCS heartbeat this long = GCS loss"),
    ParamDecl("SYSID_MYGCS", 255, 1, 255, "", "system id whose HEARTBEATs are the GCS's", True),
    ParamDecl("BATT_LOW_VOLT", 14.0, 0.0, 60.0, "V", "battery low warning below this (0 off)"),
    ParamDecl("BATT_CRT_VOLT", 13.2, 0.0, 60.0, "V", "battery critical below this (0 off)"),
    ParamDecl("BATT_FS_TIME", 3.0, 0.1, 30.0, "s", "voltage must stay low this long to trigger"),
    ParamDecl("BATT_FS_LOW_ACT", 0, 0, 4, "", "battery low: 0 none, 1/4 LAND, 2/3 RTL", True),
    ParamDecl("BATT_FS_CRT_ACT", 1, 0, 4, "", "battery critical: 0 none, 1/4 LAND, 2/3 RTL", True),
    ParamDecl("FS_EKF_ACTION", 1, 1, 3, "", "GPS lost: 1 LAND, 2 ALT_HOLD, 3 LAND always", True),
)


class Failsafe(IntFlag):
    NONE = 0
    RC = 1
    SENSORS = 2
    BATTERY_LOW = 4
    BATTERY_CRITICAL = 8
    GCS = 16
    GPS = 32  # the position estimate lost (after it was usable)


_RC = int(Failsafe.RC)
_SENSORS = int(Failsafe.SENSORS)
_BATT_LOW = int(Failsafe.BATTERY_LOW)
_BATT_CRT = int(Failsafe.BATTERY_CRITICAL)
_GCS = int(Failsafe.GCS)
_GPS = int(Failsafe.GPS)
_BATTERY_BITS = _BATT_LOW | _BATT_CRT


class FailsafeMonitor:
    """Tracks the failsafe conditions; ``active`` holds the current :class:`Failsafe` bits."""

    __slots__ = (
        "_batt_crt_since_us",
        "_batt_low_since_us",
        "_pos_seen_ok",
        "_seen_healthy",
        "active",
        "batt_crt_act",
        "batt_crt_v",
        "batt_low_act",
        "batt_low_v",
        "batt_time_s",
        "desc_speed_mps",
        "ekf_action",
        "gcs_action",
        "gcs_heartbeats",
        "gcs_time_us",
        "gcs_timeout_us",
        "my_gcs_sysid",
        "rc_action",
        "rc_enabled",
        "rc_timeout_us",
    )

    def __init__(self) -> None:
        self.active = 0
        self.rc_enabled = True
        self.rc_action = RC_RTL
        self.rc_timeout_us = 3_000_000
        self.desc_speed_mps = 0.8
        self.gcs_action = GCS_OFF
        self.gcs_timeout_us = 5_000_000
        self.my_gcs_sysid = 255
        self.gcs_time_us = -1  # vehicle clock of the GCS's last HEARTBEAT (-1: never heard)
        self.gcs_heartbeats = 0
        self.batt_low_v = 14.0
        self.batt_crt_v = 13.2
        self.batt_time_s = 3.0
        self.batt_low_act = BATT_NONE
        self.batt_crt_act = BATT_LAND
        self.ekf_action = EKF_LAND
        self._batt_low_since_us = -1
        self._batt_crt_since_us = -1
        self._seen_healthy = False  # no sensor failsafe while still booting (calibrating)
        self._pos_seen_ok = False  # no position failsafe before the first usable estimate

    def configure(self, v: Mapping[str, float]) -> None:
        self.rc_action = int(v["FS_RC_ENABLE"])
        self.rc_enabled = self.rc_action != RC_OFF
        self.rc_timeout_us = int(v["FS_RC_TIMEOUT"] * 1e6)
        self.desc_speed_mps = v["FS_DESC_SPEED"]
        self.gcs_action = int(v["FS_GCS_ENABLE"])
        self.gcs_timeout_us = int(v["FS_GCS_TIMEOUT"] * 1e6)
        self.my_gcs_sysid = int(v["SYSID_MYGCS"])
        self.batt_low_v = v["BATT_LOW_VOLT"]
        self.batt_crt_v = v["BATT_CRT_VOLT"]
        self.batt_time_s = v["BATT_FS_TIME"]
        self.batt_low_act = int(v["BATT_FS_LOW_ACT"])
        self.batt_crt_act = int(v["BATT_FS_CRT_ACT"])
        self.ekf_action = int(v["FS_EKF_ACTION"])

    def gcs_heartbeat(self, sysid: int, t_us: int) -> bool:
        """A HEARTBEAT from system ``sysid`` arrived at vehicle time ``t_us`` (the service
        stamps it); True when it is the GCS's (``SYSID_MYGCS``)."""
        if sysid != self.my_gcs_sysid:
            return False
        self.gcs_time_us = t_us
        self.gcs_heartbeats += 1
        return True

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
        pos_ok: bool = True,
    ) -> int:
        """Re-evaluate at ``t_us``; returns the active :class:`Failsafe` bits as a plain int
        (IntFlag arithmetic costs microseconds in the control step). RC, GCS, sensor and
        position states clear when the cause goes away; battery states latch until
        :meth:`reset`."""
        active = self.active & _BATTERY_BITS
        if self.rc_enabled and (not pilot_present or t_us - pilot_time_us > self.rc_timeout_us):
            active |= _RC
        gcs_us = self.gcs_time_us
        if gcs_us >= 0 and self.gcs_action != GCS_OFF:
            if gcs_us > t_us:  # the clock went back (a new sim): count from now
                self.gcs_time_us = gcs_us = t_us
            if t_us - gcs_us > self.gcs_timeout_us:
                active |= _GCS
        if sensors_healthy:
            self._seen_healthy = True
        elif self._seen_healthy:
            active |= _SENSORS
        if pos_ok:
            self._pos_seen_ok = True
        elif self._pos_seen_ok:
            active |= _GPS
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


# (flag, what started, what cleared, the default action text)
_FS_TEXT = (
    (_RC, "RC lost", "RC lost", ": level and descend"),
    (_SENSORS, "sensors unhealthy", "sensors unhealthy", ""),
    (_GCS, "GCS lost", "GCS", ""),
    (_GPS, "GPS lost", "GPS", ""),
    (_BATT_LOW, "battery low", "battery low", ""),
    (_BATT_CRT, "battery critical", "battery critical", ""),
)


def failsafe_messages(
    old: int, new: int, armed: bool, actions: dict[int, str] | None = None
) -> list[tuple[int, str]]:
    """(MAV_SEVERITY, text) for every failsafe that started or cleared between two states:
    ``Failsafe: GCS lost: RTL`` (the action taken, from ``actions`` by flag, when there is
    one) and ``Failsafe cleared: GCS``.

    Only the sensor failsafe is announced (started or cleared) while disarmed.
    """
    started = new & ~old
    cleared = old & ~new
    msgs: list[tuple[int, str]] = []
    for flag, text, cleared_text, action in _FS_TEXT:
        if started & flag:
            if armed or flag == _SENSORS:
                if actions is not None and flag in actions:
                    done = actions[flag]
                    action = ": " + done if done else ""
                sev = 4 if flag == _BATT_LOW else 2  # WARNING, CRITICAL
                msgs.append((sev, f"Failsafe: {text}{action}"))
        elif cleared & flag and (armed or flag == _SENSORS):
            msgs.append((5, f"Failsafe cleared: {cleared_text}"))  # NOTICE
    return msgs
