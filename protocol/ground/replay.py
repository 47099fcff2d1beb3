"""Replaying a ``.tlog`` on its recorded clock, as MAVProxy's and QGroundControl's log replays do:
pause and resume, seek (±s, to a time, to the next mode change or STATUSTEXT), speed, an end.

:class:`ReplayPlayer` indexes the file once (the timestamp and offset of every record); one
thread (the link's, :func:`serve_replay`) then asks it with :meth:`ReplayPlayer.poll` for the
records that are due, and the controls (:meth:`~ReplayPlayer.pause`,
:meth:`~ReplayPlayer.seek_to_s` …) may be called from any thread. Time in a replay is the
recorded time (s since the epoch, from the records' timestamps): :meth:`ReplayPlayer.now_s` is
the replay's "now", so every time the screens show (the header, the message log, the plots) is
the time it was recorded.

A seek forward plays the records up to the target at once; a seek back rebuilds the state from
the start of the log (``Poll.reset``), since the log is the only source of the state at a time.
High-rate telemetry more than ``KEEP_BEFORE_S`` before a seek's target is skipped unparsed (later
samples of the same messages replace it anyway), so a rebuild costs little more than reading.

The log holds both directions (the ground station's own messages too, as MAVProxy's does);
:func:`serve_replay` feeds the screens the vehicles' messages only (:func:`is_ground_station`).
"""

from __future__ import annotations

import threading
import time
from array import array
from bisect import bisect_right
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import all as mavlink

from protocol.ground.tlog import frame_ids, read_records

if TYPE_CHECKING:
    from protocol.ground.link import GcsLink

SPEEDS = (0.5, 1.0, 2.0, 4.0, 10.0)  # the speed keys step through these
SEEK_STEP_S = 10.0
BATCH = 2000  # records handed out per poll while seeking (the UI reads the state in between)
POLL_S = 0.05  # the longest the replay thread sleeps (controls act within this)
KEEP_BEFORE_S = 30.0  # a seek parses everything this long before its target (plots: 20 s)
GCS_SYSID = 255  # MAVProxy, QGroundControl, Mission Planner and ours send as system 255
SKIPPABLE_MSGIDS = frozenset({
    mavlink.MAVLINK_MSG_ID_ATTITUDE, mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION,
    mavlink.MAVLINK_MSG_ID_ATTITUDE_TARGET, mavlink.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW,
    mavlink.MAVLINK_MSG_ID_RC_CHANNELS, mavlink.MAVLINK_MSG_ID_RC_CHANNELS_RAW,
    mavlink.MAVLINK_MSG_ID_VFR_HUD, mavlink.MAVLINK_MSG_ID_RAW_IMU,
    mavlink.MAVLINK_MSG_ID_SCALED_IMU, mavlink.MAVLINK_MSG_ID_SCALED_IMU2,
    mavlink.MAVLINK_MSG_ID_SCALED_IMU3, mavlink.MAVLINK_MSG_ID_SCALED_PRESSURE,
    mavlink.MAVLINK_MSG_ID_SCALED_PRESSURE2, mavlink.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT,
    mavlink.MAVLINK_MSG_ID_VIBRATION, mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
})  # fmt: skip


def is_ground_station(sysid: int, gcs_sysids: set[int] | frozenset[int] = frozenset()) -> bool:
    """A ground station's message (ours recorded in the log, or another GCS's): system 255,
    or a system that sent a MAV_TYPE_GCS heartbeat (``gcs_sysids``)."""
    return sysid == GCS_SYSID or sysid in gcs_sysids


@dataclass
class Poll:
    """What :meth:`ReplayPlayer.poll` hands the replay thread."""

    reset: bool = False  # start the state afresh before feeding ``records`` (a seek back)
    records: list[tuple[int, bytes]] = field(default_factory=list)  # (t_us, frame), in order
    wait_s: float = 0.0  # then sleep this long (at most) before polling again


def _parser() -> mavlink.MAVLink:
    p = mavlink.MAVLink(None)
    p.robust_parsing = True
    return p


class ReplayPlayer:
    """A tlog being replayed (see module). ``speed`` × the recorded pace; 0 = as fast as
    possible. ``wall`` is the clock that paces it (tests pass their own)."""

    def __init__(self, path: Path | str, speed: float = 1.0,
                 wall: Callable[[], float] = time.monotonic) -> None:  # fmt: skip
        if not speed >= 0.0:
            raise ValueError(f"replay speed must be >= 0, got {speed}")
        self.path = Path(path)
        self.wall = wall
        self._lock = threading.Lock()
        self._t_us = array("q")
        self._offsets = array("q")
        for offset, t_us, _ in read_records(self.path):  # FileNotFoundError names the path
            self._offsets.append(offset)
            self._t_us.append(t_us)
        self._speed = float(speed)
        self._cursor = 0  # records handed out so far (the index of the next one)
        self._reader: Iterator[tuple[int, int, bytes]] | None = None  # at _cursor
        self._paused = False
        self._pos_us = self._t_us[0] if self._t_us else 0  # the position when not playing
        self._anchor: tuple[float, int] | None = None  # (wall s, t_us) while playing
        self._seek: int | None = None  # the cursor a pending seek goes to
        self._seek_pos_us = 0  # ... and the position it leaves the replay at
        self._skip_before_us = -1
        self._unfed = False  # the last poll handed out records (not fed yet)

    # ------------------------------------------------------------------ what it is
    @property
    def count(self) -> int:
        return len(self._t_us)

    @property
    def t0_s(self) -> float:
        """The first record's time (s since the epoch); 0 for an empty log."""
        return self._t_us[0] / 1e6 if self._t_us else 0.0

    @property
    def duration_s(self) -> float:
        """From the first record to the last (recorded time)."""
        return (self._t_us[-1] - self._t_us[0]) / 1e6 if self._t_us else 0.0

    @property
    def speed(self) -> float:
        return self._speed

    @property
    def paused(self) -> bool:
        return self._paused

    @property
    def seeking(self) -> bool:
        return self._seek is not None

    @property
    def at_end(self) -> bool:
        """Every record played (and no seek pending): the replay stays on the last frame."""
        with self._lock:
            return self._seek is None and self._cursor >= len(self._t_us) and not self._unfed

    def now_s(self) -> float:
        """The replay's "now": the recorded time it has reached (s since the epoch)."""
        with self._lock:
            return self._now_us() / 1e6

    def position_s(self) -> float:
        """How far into the log the replay is (s of recorded time from the first record)."""
        return max(0.0, self.now_s() - self.t0_s) if self._t_us else 0.0

    def _now_us(self) -> int:
        t = self._t_us
        if not t:
            return 0
        if self._seek is not None:  # being fed: the last record handed out
            return t[self._cursor - 1] if self._cursor else t[0]
        if self._paused or self._anchor is None or self._speed == 0.0:
            return self._pos_us
        wall_s, at_us = self._anchor
        playing_us = at_us + round((self.wall() - wall_s) * self._speed * 1e6)
        # never ahead of a record not handed out yet; at the end, the last record's time
        nxt = t[self._cursor] if self._cursor < len(t) else t[-1]
        return min(playing_us, nxt)

    # ------------------------------------------------------------------ controls (any thread)
    def pause(self) -> None:
        with self._lock:
            if not self._paused:
                self._pos_us = self._now_us()
                self._paused, self._anchor = True, None

    def resume(self) -> None:
        with self._lock:
            if self._paused:
                self._paused = False
                self._anchor = (self.wall(), self._pos_us)

    def toggle_pause(self) -> bool:
        """Pause or resume; True if it is paused now."""
        (self.resume if self._paused else self.pause)()
        return self._paused

    def set_speed(self, speed: float) -> None:
        if not speed >= 0.0:
            raise ValueError(f"replay speed must be >= 0, got {speed}")
        with self._lock:
            if self._seek is None and not self._paused:
                self._pos_us = self._now_us()
                self._anchor = (self.wall(), self._pos_us)
            self._speed = float(speed)

    def step_speed(self, steps: int) -> float:
        """The next speed of :data:`SPEEDS` up (``steps`` > 0) or down; returns it."""
        s = self._speed if self._speed > 0.0 else SPEEDS[-1]
        if steps > 0:
            new = next((x for x in SPEEDS if x > s), SPEEDS[-1])
        else:
            new = next((x for x in reversed(SPEEDS) if x < s), SPEEDS[0])
        self.set_speed(new)
        return new

    def seek_to_s(self, offset_s: float) -> float:
        """Go to ``offset_s`` of recorded time from the first record (clamped to the log);
        returns the offset gone to."""
        t = self._t_us
        if not t:
            return 0.0
        span_us = t[-1] - t[0]
        at_us = t[0] + round(min(max(offset_s * 1e6, 0.0), span_us))  # inf: the end
        with self._lock:
            self._request(bisect_right(t, at_us), at_us)
        return (at_us - t[0]) / 1e6

    def seek_by(self, delta_s: float) -> float:
        """Go ``delta_s`` forward (or back, negative) from where the replay is."""
        with self._lock:
            here_us = self._seek_pos_us if self._seek is not None else self._now_us()
        return self.seek_to_s((here_us - (self._t_us[0] if self._t_us else 0)) / 1e6 + delta_s)

    def seek_to_index(self, index: int) -> float:
        """Go to record ``index`` (it is played: the screens show it); returns its offset."""
        t = self._t_us
        if not t:
            return 0.0
        index = min(max(index, 0), len(t) - 1)
        with self._lock:
            self._request(index + 1, t[index])
        return (t[index] - t[0]) / 1e6

    def _request(self, cursor: int, pos_us: int) -> None:
        self._seek, self._seek_pos_us = cursor, pos_us
        self._skip_before_us = pos_us - round(KEEP_BEFORE_S * 1e6)

    # ------------------------------------------------------------------ finding events
    def next_index(self, match: Callable[[int, int, int, bytes], bool]) -> int | None:
        """The first record after the current position whose ``(sysid, compid, msgid,
        frame)`` ``match``es, or None (the file is read from the position on; no lock held)."""
        with self._lock:
            start = self._seek if self._seek is not None else self._cursor
        if start >= len(self._t_us):
            return None
        for i, (_, _, frame) in enumerate(read_records(self.path, self._offsets[start])):
            if start + i >= len(self._t_us):
                return None
            if match(*frame_ids(frame), frame):
                return start + i
        return None

    def next_mode_change(self, sysid: int | None, custom_mode: int | None) -> int | None:
        """The next HEARTBEAT of vehicle ``sysid`` (None: any vehicle) with a mode other than
        ``custom_mode`` (None: any mode)."""
        parser = _parser()

        def match(src: int, _comp: int, msgid: int, frame: bytes) -> bool:
            if msgid != mavlink.MAVLINK_MSG_ID_HEARTBEAT or is_ground_station(src):
                return False
            if sysid is not None and src != sysid:
                return False
            try:
                hb = parser.decode(bytearray(frame))
            except Exception:
                return False
            if hb.type == mavlink.MAV_TYPE_GCS or hb.autopilot == mavlink.MAV_AUTOPILOT_INVALID:
                return False
            return custom_mode is None or hb.custom_mode != custom_mode

        return self.next_index(match)

    def next_statustext(self) -> int | None:
        """The next STATUSTEXT a vehicle sent."""
        return self.next_index(lambda src, _c, msgid, _f: (
            msgid == mavlink.MAVLINK_MSG_ID_STATUSTEXT and not is_ground_station(src)
        ))  # fmt: skip

    # ------------------------------------------------------------------ the replay thread
    def poll(self) -> Poll:
        """The records due now (see module); call from one thread only, and feed what it
        hands out before the next call: a seek is done, and the end reached, only at the call
        after the records that got there (so whoever sees :attr:`seeking` False or
        :attr:`at_end` True sees their state)."""
        with self._lock:
            poll = self._poll()
            self._unfed = bool(poll.records)
            return poll

    def _poll(self) -> Poll:
        t = self._t_us
        if self._seek is not None:
            reset = self._seek < self._cursor
            if reset:
                self._cursor, self._reader = 0, None
            elif self._cursor >= self._seek:  # all of it handed out by the last call: done
                self._seek = None
                self._pos_us = self._seek_pos_us
                self._anchor = None if self._paused else (self.wall(), self._pos_us)
                return Poll()
            return Poll(reset, self._take(min(self._seek, self._cursor + BATCH),
                                          self._skip_before_us))  # fmt: skip
        if self._paused or self._cursor >= len(t):
            return Poll(wait_s=POLL_S)
        if self._speed == 0.0:
            records = self._take(self._cursor + BATCH)
            self._pos_us = t[self._cursor - 1]
            return Poll(records=records)
        if self._anchor is None:
            self._anchor = (self.wall(), self._pos_us)
        wall_s, at_us = self._anchor
        due_us = at_us + (self.wall() - wall_s) * self._speed * 1e6
        end = bisect_right(t, due_us, self._cursor, min(len(t), self._cursor + BATCH))
        records = self._take(end)
        if self._cursor >= len(t):
            return Poll(records=records)  # the end: the next call says so
        wait_s = (t[self._cursor] - due_us) / 1e6 / self._speed
        return Poll(records=records, wait_s=min(POLL_S, max(0.0, wait_s)))

    def _take(self, end: int, skip_before_us: int = -1) -> list[tuple[int, bytes]]:
        """Read records up to index ``end`` (lock held); high-rate telemetry stamped before
        ``skip_before_us`` is passed over unparsed."""
        out: list[tuple[int, bytes]] = []
        end = min(end, len(self._t_us))
        if self._cursor >= end:
            return out
        if self._reader is None:
            self._reader = read_records(self.path, self._offsets[self._cursor])
        while self._cursor < end:
            rec = next(self._reader, None)
            if rec is None:  # the file shrank under us: nothing more to play
                self._cursor = end
                break
            self._cursor += 1
            _, t_us, frame = rec
            if t_us < skip_before_us and frame_ids(frame)[2] in SKIPPABLE_MSGIDS:
                continue
            out.append((t_us, frame))
        return out


def serve_replay(link: GcsLink, player: ReplayPlayer, stop: threading.Event) -> None:
    """The link thread of a replay: feed the vehicles' messages into ``link``'s state, each
    stamped with its recorded time, until ``stop``. The ground station's own messages in the log
    are counted (``link.replay_gcs_frames``), not fed."""
    parser = _parser()
    gcs_sysids: set[int] = set()
    link.connected = True
    while not stop.is_set():
        p = player.poll()
        if p.reset:
            parser = _parser()
            gcs_sysids.clear()
            link.reset_state()
        for t_us, frame in p.records:
            src = frame_ids(frame)[0]
            try:
                msgs = parser.parse_buffer(frame) or ()
            except Exception:
                with link.lock:
                    link.state.link.on_bad()
                continue
            for m in msgs:
                if m.get_type() == "HEARTBEAT" and m.type == mavlink.MAV_TYPE_GCS:
                    gcs_sysids.add(src)
                if is_ground_station(src, gcs_sysids):
                    link.replay_gcs_frames += 1
                    continue
                link.feed(m, t_us / 1e6)
        link.status = replay_status(player)
        if p.wait_s > 0.0:
            stop.wait(p.wait_s)


def replay_status(player: ReplayPlayer) -> str:
    if player.seeking:
        return "replay: seeking"
    if player.at_end:
        return "replay: END OF LOG"
    return "replay: paused" if player.paused else "replay"
