"""The telemetry scheduler: which message is due at a given time, on the vehicle clock.

Pure: no sockets, no clocks. Each streamed message id has a default interval (docs/architecture.md §3);
``SET_MESSAGE_INTERVAL`` changes one (µs; 0 = back to the default, −1 = off) and
``REQUEST_DATA_STREAM`` changes a group of them as ArduPilot maps its ``MAV_DATA_STREAM``s.
A late tick never bursts: a message falls due at most once per call to :meth:`due`.

A message can also be sent on change: :meth:`Scheduler.watch` ties it to a value (e.g. the
flight mode for CURRENT_MODE); whenever :meth:`due` sees that value differ from the last one
seen, the message is due at once (whatever its stream interval, −1 included) and its stream
restarts from then.
"""

from __future__ import annotations

from collections.abc import Callable

# Message ids (common dialect), so this module needs no pymavlink.
HEARTBEAT = 0
SYS_STATUS = 1
SYSTEM_TIME = 2
GPS_RAW_INT = 24
ATTITUDE = 30
LOCAL_POSITION_NED = 32
MISSION_CURRENT = 42
GLOBAL_POSITION_INT = 33
SERVO_OUTPUT_RAW = 36
RC_CHANNELS = 65
VFR_HUD = 74
ATTITUDE_TARGET = 83
POSITION_TARGET_LOCAL_NED = 85
BATTERY_STATUS = 147
EKF_STATUS_REPORT = 193
AUTOPILOT_VERSION = 148
HOME_POSITION = 242
EXTENDED_SYS_STATE = 245
AVAILABLE_MODES = 435  # requested only (REQUEST_MESSAGE), never streamed
CURRENT_MODE = 436
AVAILABLE_MODES_MONITOR = 437

DEFAULT_RATES_HZ: dict[int, float] = {
    HEARTBEAT: 1.0,
    SYS_STATUS: 2.0,
    ATTITUDE: 20.0,
    ATTITUDE_TARGET: 20.0,
    GLOBAL_POSITION_INT: 5.0,
    LOCAL_POSITION_NED: 5.0,
    VFR_HUD: 4.0,
    SERVO_OUTPUT_RAW: 10.0,
    RC_CHANNELS: 5.0,
    BATTERY_STATUS: 1.0,
    EXTENDED_SYS_STATE: 1.0,
    GPS_RAW_INT: 2.0,
    EKF_STATUS_REPORT: 1.0,
    MISSION_CURRENT: 1.0,
    SYSTEM_TIME: 0.0,  # off unless asked for (SET_MESSAGE_INTERVAL)
    HOME_POSITION: 0.2,
    CURRENT_MODE: 0.5,
    AVAILABLE_MODES_MONITOR: 0.2,
    POSITION_TARGET_LOCAL_NED: 0.0,  # off unless asked for (SET_MESSAGE_INTERVAL)
}

# MAV_DATA_STREAM → message ids, after ArduCopter's GCS_MAVLink stream tables.
DATA_STREAMS: dict[int, tuple[int, ...]] = {
    1: (),  # RAW_SENSORS: RAW_IMU, SCALED_PRESSURE… (not produced)
    2: (SYS_STATUS, EXTENDED_SYS_STATE, GPS_RAW_INT, MISSION_CURRENT),  # EXTENDED_STATUS
    3: (SERVO_OUTPUT_RAW, RC_CHANNELS),  # RC_CHANNELS
    4: (),  # RAW_CONTROLLER
    6: (GLOBAL_POSITION_INT, LOCAL_POSITION_NED),  # POSITION
    10: (ATTITUDE, ATTITUDE_TARGET),  # EXTRA1
    11: (VFR_HUD,),  # EXTRA2
    12: (BATTERY_STATUS, HOME_POSITION, EKF_STATUS_REPORT),  # EXTRA3
}
DATA_STREAM_ALL = 0


def _interval_us(hz: float) -> int:
    return round(1e6 / hz) if hz > 0 else -1


class Scheduler:
    """Intervals (µs, −1 off) and next due times of the streamed messages."""

    def __init__(self, rates_hz: dict[int, float] | None = None) -> None:
        rates = DEFAULT_RATES_HZ if rates_hz is None else rates_hz
        self.defaults = {m: _interval_us(hz) for m, hz in rates.items()}
        self.interval_us = dict(self.defaults)
        self.next_us: dict[int, int] = {}
        self._now = 0
        self._earliest = 0
        self._watches: list[tuple[int, Callable[[], object], list[object]]] = []
        self.resync(0)

    def watch(self, msgid: int, value: Callable[[], object]) -> None:
        """Make ``msgid`` due on every change of ``value()`` (checked at each :meth:`due`)."""
        self._watches.append((msgid, value, [value()]))

    def changed(self) -> list[int]:
        """The watched messages whose value changed since last seen (each reported once)."""
        out = []
        for msgid, value, last in self._watches:
            now = value()
            if now != last[0]:
                last[0] = now
                out.append(msgid)
        return out

    def streamable(self, msgid: int) -> bool:
        return msgid in self.defaults

    def set_interval(self, msgid: int, interval_us: float, now_us: int | None = None) -> bool:
        """SET_MESSAGE_INTERVAL semantics; False when the message is not streamable here or the
        interval is not a number ≥ −1."""
        if not self.streamable(msgid) or interval_us != interval_us or interval_us < -1:
            return False
        if interval_us == 0:
            iv = self.defaults[msgid]
        elif interval_us < 0:
            iv = -1
        else:
            iv = max(int(interval_us), 1000)  # at most 1 kHz of anything
        self.interval_us[msgid] = iv
        now = self._now if now_us is None else now_us
        self.next_us[msgid] = now  # takes effect now: the first one goes out at once
        self._earliest = min(self._earliest, now)
        return True

    def get_interval(self, msgid: int) -> int:
        """For MESSAGE_INTERVAL: µs, −1 off, 0 when not streamable."""
        return self.interval_us.get(msgid, 0)

    def set_stream(self, stream_id: int, rate_hz: float, start: bool) -> bool:
        """REQUEST_DATA_STREAM: set every message of a group to ``rate_hz`` (or off)."""
        if stream_id == DATA_STREAM_ALL:
            ids = tuple(m for ids in DATA_STREAMS.values() for m in ids)
        elif stream_id in DATA_STREAMS:
            ids = DATA_STREAMS[stream_id]
        else:
            return False
        for m in ids:
            self.set_interval(m, _interval_us(rate_hz) if start and rate_hz > 0 else -1)
        return True

    def resync(self, now_us: int) -> None:
        """Restart every stream at ``now_us`` (start-up, or after the clock jumped)."""
        self._now = now_us
        self.next_us = {m: now_us for m in self.interval_us}
        self._earliest = now_us  # the soonest any stream can fall due (a lower bound)

    def due(self, now_us: int) -> list[int]:
        """The messages due at ``now_us``; each then waits one interval."""
        if now_us < self._now:
            self.resync(now_us)
        self._now = now_us
        out = self.changed() if self._watches else []
        if not out and now_us < self._earliest:
            return out  # the common case at 400 Hz: nothing due this step
        for m in out:  # sent now: the stream of that message restarts from here
            iv = self.interval_us.get(m)
            if iv is not None:
                self.next_us[m] = now_us + max(iv, 0)
        for m, nxt in self.next_us.items():
            if now_us >= nxt:
                iv = self.interval_us[m]
                if iv < 0:
                    continue
                out.append(m)
                nxt += iv
                self.next_us[m] = nxt if nxt > now_us else now_us + iv
        ivs = self.interval_us
        self._earliest = min((n for m, n in self.next_us.items() if ivs[m] >= 0), default=2**62)
        return out
