"""The vehicle's state as the client last heard it: :class:`TelemetryState` is updated by the
reader thread, message by message; :class:`Telemetry` is a frozen snapshot of it.

Units are in the names (m, deg, m/s, V); NaN (or −1 for counts) until the vehicle has said.
The messages and their rates are the vehicle's defaults (docs/architecture.md §3 "Telemetry
defaults"): HEARTBEAT, CURRENT_MODE, GLOBAL_POSITION_INT, ATTITUDE, SYS_STATUS, GPS_RAW_INT,
EXTENDED_SYS_STATE, MISSION_CURRENT, HOME_POSITION, STATUSTEXT.
"""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from protocol.modes import mode_name

ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED
PREARM = mavlink.MAV_SYS_STATUS_PREARM_CHECK
ON_GROUND = mavlink.MAV_LANDED_STATE_ON_GROUND
IN_AIR = mavlink.MAV_LANDED_STATE_IN_AIR
TEXTS_KEPT = 50
RAD2DEG = 180.0 / math.pi


@dataclass(frozen=True, slots=True)
class Home:
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float


@dataclass(frozen=True, slots=True)
class StatusText:
    n: int  # its number in the order received (1, 2, …)
    severity: int  # MAV_SEVERITY: 0 emergency … 4 warning … 6 info
    text: str


@dataclass(frozen=True, slots=True)
class Telemetry:
    """One snapshot. ``mode`` is the ArduCopter name of ``custom_mode`` (protocol/modes.py);
    ``landed_state`` a MAV_LANDED_STATE (0 until EXTENDED_SYS_STATE came); ``mission_seq`` /
    ``mission_total`` / ``mission_state`` (a MISSION_STATE, 0 unknown) from MISSION_CURRENT;
    ``statustexts`` the last 50 (oldest first) of the ``statustext_count`` received;
    ``heartbeat_age_s`` the wall time since the last heartbeat when the snapshot was taken (inf
    before the first)."""

    sysid: int
    mode: str
    custom_mode: int
    armed: bool
    lat_deg: float
    lon_deg: float
    alt_rel_m: float
    alt_amsl_m: float
    heading_deg: float
    groundspeed_mps: float
    climb_mps: float
    roll_deg: float
    pitch_deg: float
    battery_v: float
    mission_seq: int
    mission_total: int
    mission_state: int
    landed_state: int
    gps_fix_type: int
    gps_satellites: int
    home: Home | None
    prearm_ok: bool | None
    statustexts: tuple[str, ...]
    statustext_count: int
    heartbeat_age_s: float
    time_boot_ms: int
    attitude_seen: bool

    @property
    def on_ground(self) -> bool:
        return self.landed_state == ON_GROUND

    @property
    def in_air(self) -> bool:
        return self.landed_state == IN_AIR

    @property
    def has_position(self) -> bool:
        return math.isfinite(self.lat_deg) and math.isfinite(self.lon_deg)


class TelemetryState:
    """Mutable state fed by :meth:`update` (one message at a time, the reader thread's lock
    held); :meth:`snapshot` freezes it."""

    def __init__(self, sysid: int) -> None:
        self.sysid = sysid
        self.custom_mode = -1
        self.armed = False
        self.lat_deg = self.lon_deg = self.alt_rel_m = self.alt_amsl_m = math.nan
        self.heading_deg = self.groundspeed_mps = self.climb_mps = math.nan
        self.roll_deg = self.pitch_deg = self.battery_v = math.nan
        self.mission_seq = self.mission_total = -1
        self.mission_state = 0
        self.landed_state = 0
        self.gps_fix_type = 0
        self.gps_satellites = -1
        self.home: Home | None = None
        self.prearm_ok: bool | None = None
        self.texts: deque[StatusText] = deque(maxlen=TEXTS_KEPT)
        self.text_count = 0
        self._chunk_id = 0
        self.last_heartbeat_s = -math.inf
        self.time_boot_ms = 0
        self.attitude_seen = False

    def snapshot(self) -> Telemetry:
        return Telemetry(
            self.sysid, mode_name(self.custom_mode) if self.custom_mode >= 0 else "",
            self.custom_mode, self.armed, self.lat_deg, self.lon_deg, self.alt_rel_m,
            self.alt_amsl_m, self.heading_deg, self.groundspeed_mps, self.climb_mps,
            self.roll_deg, self.pitch_deg, self.battery_v, self.mission_seq, self.mission_total,
            self.mission_state, self.landed_state, self.gps_fix_type, self.gps_satellites,
            self.home, self.prearm_ok,
            tuple(t.text for t in self.texts), self.text_count,
            time.monotonic() - self.last_heartbeat_s, self.time_boot_ms, self.attitude_seen,
        )  # fmt: skip

    def texts_since(self, n: int) -> list[StatusText]:
        """The STATUSTEXTs numbered above ``n`` (still kept)."""
        return [t for t in self.texts if t.n > n]

    def update(self, m: Any) -> None:
        t = m.get_type()
        handler = _HANDLERS.get(t)
        if handler is not None:
            handler(self, m)
        tb = getattr(m, "time_boot_ms", None)
        if tb is not None:
            self.time_boot_ms = int(tb)

    # ---- one handler a message type ------------------------------------------------------
    def _heartbeat(self, m: Any) -> None:
        self.custom_mode = int(m.custom_mode)
        self.armed = bool(m.base_mode & ARMED)
        self.last_heartbeat_s = time.monotonic()

    def _current_mode(self, m: Any) -> None:  # announced on every change, ahead of a heartbeat
        self.custom_mode = int(m.custom_mode)

    def _global_position(self, m: Any) -> None:
        self.lat_deg, self.lon_deg = m.lat * 1e-7, m.lon * 1e-7
        self.alt_rel_m, self.alt_amsl_m = m.relative_alt * 1e-3, m.alt * 1e-3
        self.groundspeed_mps = math.hypot(m.vx, m.vy) * 0.01
        self.climb_mps = -m.vz * 0.01
        if m.hdg != 65535:  # UINT16_MAX: unknown
            self.heading_deg = m.hdg * 0.01

    def _attitude(self, m: Any) -> None:
        self.roll_deg, self.pitch_deg = m.roll * RAD2DEG, m.pitch * RAD2DEG
        self.attitude_seen = True

    def _sys_status(self, m: Any) -> None:
        mv = m.voltage_battery
        self.battery_v = mv * 1e-3 if 0 < mv < 65535 else math.nan
        if m.onboard_control_sensors_present & PREARM:
            self.prearm_ok = bool(m.onboard_control_sensors_health & PREARM)

    def _gps_raw(self, m: Any) -> None:
        self.gps_fix_type = int(m.fix_type)
        self.gps_satellites = int(m.satellites_visible)

    def _ext_state(self, m: Any) -> None:
        self.landed_state = int(m.landed_state)

    def _mission_current(self, m: Any) -> None:
        self.mission_seq = int(m.seq)
        self.mission_total = int(getattr(m, "total", -1))
        self.mission_state = int(getattr(m, "mission_state", 0))

    def _home(self, m: Any) -> None:
        self.home = Home(m.latitude * 1e-7, m.longitude * 1e-7, m.altitude * 1e-3)

    def _statustext(self, m: Any) -> None:
        """MAVLink 2 chunks (same ``id``, ``chunk_seq`` 1, 2 …) are joined to the first."""
        chunk_id = int(getattr(m, "id", 0))
        text = m.text if isinstance(m.text, str) else m.text.decode("utf-8", "replace")
        if chunk_id and chunk_id == self._chunk_id and getattr(m, "chunk_seq", 0) > 0 and self.texts:
            last = self.texts.pop()
            self.texts.append(StatusText(last.n, last.severity, last.text + text))
            return
        self._chunk_id = chunk_id
        self.text_count += 1
        self.texts.append(StatusText(self.text_count, int(m.severity), text))


_HANDLERS = {
    "HEARTBEAT": TelemetryState._heartbeat,
    "CURRENT_MODE": TelemetryState._current_mode,
    "GLOBAL_POSITION_INT": TelemetryState._global_position,
    "ATTITUDE": TelemetryState._attitude,
    "SYS_STATUS": TelemetryState._sys_status,
    "GPS_RAW_INT": TelemetryState._gps_raw,
    "EXTENDED_SYS_STATE": TelemetryState._ext_state,
    "MISSION_CURRENT": TelemetryState._mission_current,
    "HOME_POSITION": TelemetryState._home,
    "STATUSTEXT": TelemetryState._statustext,
}
