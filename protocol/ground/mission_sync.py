"""The vehicle's mission, fence and rally lists, ground side: every transfer runs in the link's
message loop through :mod:`protocol.mission_transfer` (fed each message as it arrives, ticked by
the app's timer), so nothing waits and the UI never blocks.

* Transfers run one at a time, in order (a vehicle serves one upload at a time).
* When a vehicle is first heard (once it said who it is, as for the parameter download) its
  three lists are downloaded; after every upload and clear that list is downloaded again, so
  the map shows what the vehicle holds, not what was sent.
* :meth:`MissionSync.set_current` sends MISSION_SET_CURRENT until MISSION_CURRENT shows it.
* Home: HOME_POSITION comes every few seconds at best (ours: 0.2 Hz); while the vehicle has
  none known here, it is asked for (REQUEST_MESSAGE) after ``HOME_ASK_S``, then twice as
  long each time up to ``HOME_ASK_MAX_S`` (a vehicle without a fix has no home to give).
* Outcomes land in :attr:`MissionSync.results` for the app's message line; the lists in
  :class:`protocol.ground.nav_state.NavState` of the vehicle they came from.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from protocol.ground.state import StatusLine
from protocol.mission import FENCE, MISSION, RALLY, TYPE_NAMES, MissionItem
from protocol.mission_transfer import (
    CANCELLED,
    RETRY_S,
    Clear,
    Download,
    Transfer,
    Upload,
)

if TYPE_CHECKING:
    from protocol.ground.link import GcsLink

VERSION_WAIT_S = 1.5  # as the app waits before the parameter download
SET_CURRENT_TRIES = 3
NOTICE = 5  # MAV_SEVERITY_NOTICE
HOME_ASK_S = 2.0
HOME_ASK_MAX_S = 16.0


@dataclass(frozen=True)
class MissionResult:
    text: str
    ok: bool
    t_s: float  # the link's clock


@dataclass
class Job:
    transfer: Transfer
    sysid: int
    quiet: bool = False  # the download on connect: no progress bar, only a failure said
    follow_up: bool = False  # the download after an upload: its progress, only a failure said
    then: Callable[[], None] | None = None  # on success (e.g. download what was uploaded)


@dataclass
class _SetCurrent:
    sysid: int
    compid: int
    seq: int
    sent_s: float
    tries: int = 1


class MissionSync:
    """See module. ``link.listeners`` gets :meth:`on_message`; the app calls :meth:`tick`."""

    def __init__(self, link: GcsLink) -> None:
        self.link = link
        self.queue: deque[Job] = deque()
        self.active: Job | None = None
        self.results: deque[MissionResult] = deque(maxlen=50)
        self.result_count = 0
        self.synced: set[int] = set()  # vehicles whose lists were asked for on connect
        self._set_current: _SetCurrent | None = None
        self._home_ask: tuple[int, float, float] = (-1, 0.0, HOME_ASK_S)  # sysid, when, wait
        link.listeners.append(self.on_message)

    # ------------------------------------------------------------------ asking
    def _target(self) -> tuple[int, int] | None:
        v = self.link.state.vehicle
        return (v.sysid, v.compid) if v is not None else None

    def upload(self, mission_type: int, items: list[MissionItem]) -> bool:
        target = self._target()
        if target is None:
            return False
        self._queue(Job(Upload(target, mission_type, items=list(items)), target[0],
                        then=lambda: self._follow_up(mission_type, target)))  # fmt: skip
        return True

    def _follow_up(self, mission_type: int, target: tuple[int, int]) -> None:
        """What the vehicle holds now: downloaded after an upload or a clear."""
        self._queue(Job(Download(target, mission_type), target[0], follow_up=True))

    def download(self, mission_type: int, target: tuple[int, int] | None = None,
                 quiet: bool = False) -> bool:  # fmt: skip
        target = target or self._target()
        if target is None:
            return False
        self._queue(Job(Download(target, mission_type), target[0], quiet=quiet))
        return True

    def clear(self, mission_type: int) -> bool:
        target = self._target()
        if target is None:
            return False
        self._queue(Job(Clear(target, mission_type), target[0],
                        then=lambda: self._follow_up(mission_type, target)))  # fmt: skip
        return True

    def set_current(self, seq: int) -> bool:
        target = self._target()
        if target is None:
            return False
        now = self.link.clock()
        self._set_current = _SetCurrent(*target, seq, now)
        self._send_set_current(self._set_current)
        return True

    def cancel(self) -> bool:
        """Stop the transfer running (the vehicle is told) and drop the ones queued."""
        job, self.active = self.active, None
        self.queue.clear()
        if job is None:
            return False
        self._send(job.transfer.cancel())
        self._result(f"{job.transfer.label}: cancelled", False)
        return True

    def progress(self) -> tuple[str, int, int] | None:
        """(label, done, total) of the transfer running for the operator; None otherwise."""
        job = self.active
        if job is None or job.quiet:
            return None
        return job.transfer.label, job.transfer.done, job.transfer.total

    @property
    def busy(self) -> bool:
        return self.active is not None or bool(self.queue)

    # ------------------------------------------------------------------ running
    def on_message(self, msg: object, now_s: float) -> None:
        """In the link thread (lock held): the running transfer's answers go out at once."""
        kind = msg.get_type()  # type: ignore[attr-defined]
        if kind == "MISSION_CURRENT":
            self._on_current(msg, now_s)
            return
        job = self.active
        if job is None or not kind.startswith("MISSION_"):
            return
        self._send(job.transfer.on_message(msg, now_s))
        if job.transfer.finished:
            self._done(job, now_s)

    def tick(self, now_s: float) -> None:
        """From the app's timer: connect-time downloads, retries, the next transfer."""
        with self.link.lock:
            self._sync_new_vehicle(now_s)
            job = self.active
            if job is not None:
                self._send(job.transfer.tick(now_s))
                if job.transfer.finished:
                    self._done(job, now_s)
            self._start_next(now_s)
            self._tick_set_current(now_s)
            self._ask_home(now_s)

    def _ask_home(self, now_s: float) -> None:
        v = self.link.state.vehicle
        if v is None or v.nav.home is not None:
            return
        sysid, asked_s, wait_s = self._home_ask
        if sysid == v.sysid and now_s - asked_s < wait_s:
            return
        wait_s = HOME_ASK_S if sysid != v.sysid else min(HOME_ASK_MAX_S, 2.0 * wait_s)
        self._home_ask = (v.sysid, now_s, wait_s)
        self._send([mavlink.MAVLink_command_long_message(
            v.sysid, v.compid, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
            mavlink.MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0)])  # fmt: skip

    def _sync_new_vehicle(self, now_s: float) -> None:
        v = self.link.state.vehicle
        if v is None or v.sysid in self.synced or self.link.read_only:
            return
        if not v.version_known and now_s - v.first_heartbeat_s < VERSION_WAIT_S:
            return
        self.synced.add(v.sysid)
        for t in (MISSION, FENCE, RALLY):
            self.download(t, (v.sysid, v.compid), quiet=True)

    def _queue(self, job: Job) -> None:
        with self.link.lock:
            self.queue.append(job)
            self._start_next(self.link.clock())

    def _start_next(self, now_s: float) -> None:
        if self.active is None and self.queue:
            self.active = self.queue.popleft()
            self._send(self.active.transfer.start(now_s))

    def _done(self, job: Job, now_s: float) -> None:
        self.active = None
        t, result = job.transfer, job.transfer.result
        assert result is not None
        if isinstance(t, Download) and result.ok:
            v = self.link.state.vehicles.get(job.sysid)
            if v is not None:
                v.nav.set_list(t.mission_type, t.items, now_s)
        if job.quiet and result.result == CANCELLED:
            # no answer on connect: a vehicle without the mission protocol; ask no more
            self.queue = deque(j for j in self.queue if not (j.quiet and j.sysid == job.sysid))
            self.link.state.add_log(StatusLine(now_s, NOTICE, f"{t.label}: {result.text}",
                                               job.sysid))  # fmt: skip
        elif not (job.quiet or job.follow_up) or not result.ok:
            self._result(result.text, result.ok, now_s)
        if result.ok and job.then is not None:
            job.then()
        self._start_next(now_s)

    # ------------------------------------------------------------------ set current
    def _send_set_current(self, sc: _SetCurrent) -> None:
        self._send([mavlink.MAVLink_mission_set_current_message(sc.sysid, sc.compid, sc.seq)])

    def _on_current(self, msg: object, now_s: float) -> None:
        sc = self._set_current
        if sc is None or msg.get_srcSystem() != sc.sysid:  # type: ignore[attr-defined]
            return
        if int(msg.seq) == sc.seq:  # type: ignore[attr-defined]
            self._set_current = None
            self._result(f"current mission item: {sc.seq}", True, now_s)

    def _tick_set_current(self, now_s: float) -> None:
        sc = self._set_current
        if sc is None or now_s - sc.sent_s < RETRY_S:
            return
        if sc.tries >= SET_CURRENT_TRIES:
            self._set_current = None
            v = self.link.state.vehicles.get(sc.sysid)
            at = v.nav.mission_seq if v is not None else -1
            still = f": the vehicle stays at item {at}" if at >= 0 else ": no MISSION_CURRENT"
            self._result(f"wp set {sc.seq} not taken{still}", False, now_s)
            return
        sc.tries += 1
        sc.sent_s = now_s
        self._send_set_current(sc)

    # ------------------------------------------------------------------ out
    def _send(self, msgs: list[object]) -> None:
        for m in msgs:
            self.link.send(lambda mav, m=m: mav.send(m))

    def _result(self, text: str, ok: bool, now_s: float | None = None) -> None:
        t = self.link.clock() if now_s is None else now_s
        self.results.append(MissionResult(text, ok, t))
        self.result_count += 1

    def new_results(self, seen: int) -> tuple[list[MissionResult], int]:
        fresh = min(self.result_count - seen, len(self.results))
        return (list(self.results)[-fresh:] if fresh > 0 else []), self.result_count


def list_name(mission_type: int) -> str:
    return TYPE_NAMES.get(mission_type, str(mission_type))
