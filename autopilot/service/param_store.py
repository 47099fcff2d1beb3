"""The vehicle's parameters on disk, durable before they are acknowledged (docs/architecture.md
§"Parameters and missions on disk").

Two files in the state dir: ``params-<sysid>.parm``, the plain MAVProxy / Mission Planner file
(every value, ``NAME VALUE``, replaced atomically: temp file, fsync, rename, fsync of the
directory), and ``params-<sysid>.parm.journal``, an append-only log of the sets accepted since
(``NAME VALUE CRC32``, one line each). The PARAM_VALUE echo of an accepted PARAM_SET is held
(:meth:`ParamStore.hold`) until its line is fsync'd (:meth:`ParamStore.poll` releases it): what
a ground station has seen acknowledged survives a crash or a power cut.

The writing happens in one writer thread, so the lockstep never waits on a disk: the sets that
arrive while a write is in flight are grouped into the next one (a burst of 100 sets costs a
few fsyncs, not 100). An fsync'd append is ~0.5 ms where the atomic rewrite of the .parm is
~7 ms (``quadpilot bench``: ``param_journal_append_ms``, ``param_atomic_write_ms``), hence
the journal. It is compacted into the .parm (and emptied) once the sets pause for
``COMPACT_IDLE_S``, when it passes ``COMPACT_LINES`` lines, at start and at a clean stop.

At start (:meth:`ParamStore.open`): stale temp files of an interrupted rewrite
(``params-<sysid>.parm.*.tmp``) are removed, the .parm is loaded, the journal replayed on top
of it (a torn last line — a crash in mid-append — is ignored with a warning, never fatal; so is
any other damaged line), and the result compacted.
"""

from __future__ import annotations

import contextlib
import os
import threading
import time
import zlib
from collections import deque
from collections.abc import Hashable
from dataclasses import dataclass, field
from pathlib import Path

from autopilot.params import ParamRegistry, format_value, read_parm, write_parm

COMPACT_IDLE_S = 1.0  # the journal is folded into the .parm once the sets pause this long
COMPACT_LINES = 512  # … or once it is this long
JOURNAL_SUFFIX = ".journal"


def journal_path(parm_path: Path) -> Path:
    return parm_path.with_name(parm_path.name + JOURNAL_SUFFIX)


def stale_temps(parm_path: Path) -> list[Path]:
    """The temp files :func:`protocol.params.write_atomic` leaves when killed mid-write."""
    return sorted(parm_path.parent.glob(parm_path.name + ".*.tmp"))


def journal_line(name: str, value: float) -> bytes:
    body = f"{name} {format_value(value)}"
    return f"{body} {zlib.crc32(body.encode('ascii')):08x}\n".encode("ascii")


def read_journal(path: Path) -> tuple[list[tuple[str, float]], list[str], bool]:
    """The journal's sets in order, the problems, and whether the last line was torn (a crash
    in mid-append: no newline or a bad checksum at the very end)."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return [], [], False
    sets: list[tuple[str, float]] = []
    errors: list[str] = []
    torn = False
    lines = data.split(b"\n")
    for lineno, raw in enumerate(lines, 1):
        last = lineno == len(lines)
        if not raw:
            continue
        parts = raw.split(b" ")
        ok = len(parts) == 3 and not last  # the final chunk has no newline: torn
        if ok:
            body = parts[0] + b" " + parts[1]
            try:
                ok = int(parts[2], 16) == zlib.crc32(body)
                value = float(parts[1])
            except ValueError:
                ok = False
        if not ok:
            if last or (lineno == len(lines) - 1 and not lines[-1]):
                torn = True
                errors.append(f"{path.name}:{lineno}: torn last line ignored (a crash mid-write)")
            else:
                errors.append(f"{path.name}:{lineno}: damaged line ignored")
            continue
        sets.append((parts[0].decode("ascii", "replace"), value))
    return sets, errors, torn


def load_state(parm_path: Path, reg: ParamRegistry) -> tuple[list[str], int]:
    """Apply the .parm, then the journal, to ``reg`` (read only: nothing is written or removed).
    Returns the problems and the number of journal lines (valid or not)."""
    errors: list[str] = []
    if parm_path.exists():
        errors += reg.load_parm(parm_path)
    sets, jerrors, _torn = read_journal(journal_path(parm_path))
    errors += jerrors
    for name, value in sets:
        r = reg.set(name, value)
        if not r.ok:
            errors.append(f"{journal_path(parm_path).name}: {r.reason}")
    return errors, len(sets) + len(jerrors)


@dataclass
class _Job:
    """One write for the thread: journal lines to append, or a snapshot to compact into the
    .parm; ``seq`` is the number of sets it makes durable."""

    seq: int
    lines: bytes = b""
    snapshot: dict[str, float] | None = None
    error: str = ""
    done: bool = False


@dataclass
class ParamStore:
    """The .parm + journal of one vehicle; echoes held until durable."""

    parm_path: Path
    registry: ParamRegistry
    compact_idle_s: float = COMPACT_IDLE_S
    compact_lines: int = COMPACT_LINES
    recorded: int = 0  # sets recorded
    durable: int = 0  # sets on disk (their echoes may go out)
    journal_lines: int = 0  # lines in the journal file (compacted away at COMPACT_LINES)
    write_errors: int = 0
    fsyncs: int = 0
    removed_temps: int = 0
    _pending: list[bytes] = field(default_factory=list)
    _held: deque[tuple[int, Hashable, object]] = field(default_factory=deque)
    _job: _Job | None = None
    _last_record_s: float = 0.0
    _fd: int = -1
    _thread: threading.Thread | None = None
    _cond: threading.Condition = field(default_factory=threading.Condition)
    _closing: bool = False
    _failing: bool = False

    def __post_init__(self) -> None:
        self.journal = journal_path(self.parm_path)
        self.wake_r, self._wake_w = os.pipe()  # the thread's "done": the loop's select wakes
        os.set_blocking(self.wake_r, False)
        os.set_blocking(self._wake_w, False)

    # ------------------------------------------------------------------ start
    def open(self) -> list[str]:
        """Remove stale temps, load .parm + journal into the registry, compact; the problems
        (for STATUSTEXTs at boot)."""
        msgs: list[str] = []
        for tmp in stale_temps(self.parm_path):
            try:
                tmp.unlink()
                self.removed_temps += 1
            except OSError as exc:
                msgs.append(f"cannot remove stale {tmp.name}: {exc}")
        errors, n_lines = load_state(self.parm_path, self.registry)
        msgs += errors
        if n_lines:
            try:  # fold the journal in now: the .parm on disk is what is in force
                write_parm(self.parm_path, self.registry.as_dict())
                self.journal.unlink(missing_ok=True)
                _fsync_dir(self.parm_path.parent)
            except OSError as exc:
                msgs.append(f"cannot compact {self.journal.name}: {exc}")
                self.journal_lines = n_lines
        return msgs

    # ------------------------------------------------------------------ the loop's side
    def record(self, name: str, value: float) -> None:
        """An accepted set (the registry already holds it): queued for the next append."""
        self._pending.append(journal_line(name, value))
        self.recorded += 1
        self._last_record_s = time.monotonic()

    def hold(self, reply_to: Hashable, msg: object) -> bool:
        """Hold ``msg`` (a PARAM_SET's echo) until every set recorded so far is durable.
        False when nothing is waiting: the caller sends it now."""
        if self.durable >= self.recorded and not self._held:
            return False
        self._held.append((self.recorded, reply_to, msg))
        return True

    def busy(self) -> bool:
        return bool(self._pending or self._held or self._job is not None)

    def poll(self, now_s: float) -> tuple[list[tuple[Hashable, object]], str]:
        """Once per loop iteration: collect a finished write, start the next one; the echoes
        now durable (in order) and a write error ("" when none) to report."""
        error = ""
        job = self._job
        if job is not None and job.done:
            self._job = None
            _drain(self.wake_r)
            self.durable = job.seq
            if job.error:  # the echoes go out with a STATUSTEXT; compacting is retried
                self.write_errors += 1
                error = "" if self._failing else job.error
                self.journal_lines = max(self.journal_lines, 1)
                self._last_record_s = now_s
            self._failing = bool(job.error)
            if job.snapshot is not None and not job.error:
                self.journal_lines = 0
        if self._job is None:
            if self._pending and self.journal_lines + len(self._pending) <= self.compact_lines:
                lines = b"".join(self._pending)
                self.journal_lines += len(self._pending)
                self._pending.clear()
                self._start(_Job(self.recorded, lines=lines))
            elif self._pending or (
                self.journal_lines and now_s - self._last_record_s >= self.compact_idle_s
            ):
                self._pending.clear()  # the snapshot holds them
                self._start(_Job(self.recorded, snapshot=self.registry.as_dict()))
        released: list[tuple[Hashable, object]] = []
        held = self._held
        while held and held[0][0] <= self.durable:
            _, reply_to, msg = held.popleft()
            released.append((reply_to, msg))
        return released, error

    def close(self) -> list[tuple[Hashable, object]]:
        """At a clean stop: let the thread finish, compact what is left; the last echoes."""
        with self._cond:
            self._closing = True
            self._cond.notify()
        if self._thread is not None:
            self._thread.join(timeout=10.0)
        job = self._job
        if job is not None and not job.done and not (self._thread and self._thread.is_alive()):
            self._run(job)
            job.done = True
        if job is not None and job.done:
            self.durable = job.seq
            self._job = None
        if self._job is None and (self._pending or self.journal_lines):
            snap = _Job(self.recorded, snapshot=self.registry.as_dict())
            self._run(snap)
            snap.done = True
            if not snap.error:
                self.durable = snap.seq
                self._pending.clear()
                self.journal_lines = 0
        released = [(r, m) for seq, r, m in self._held if seq <= self.durable]
        self._held.clear()  # the rest were not saved: unanswered, the GCS sends them again
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1
        if not (self._thread is not None and self._thread.is_alive()):
            for fd in (self.wake_r, self._wake_w):
                os.close(fd)
            self.wake_r = self._wake_w = -1
        return released

    # ------------------------------------------------------------------ the writer thread
    def _start(self, job: _Job) -> None:
        self._job = job
        if self._thread is None:
            self._thread = threading.Thread(target=self._writer, name="param-store", daemon=True)
            self._thread.start()
        with self._cond:
            self._cond.notify()

    def _writer(self) -> None:
        while True:
            with self._cond:
                while not self._closing and (self._job is None or self._job.done):
                    self._cond.wait()
                job = self._job
                if job is None or job.done:
                    return  # closing
            self._run(job)
            with contextlib.suppress(OSError):  # a full pipe: the loop is waking anyway
                os.write(self._wake_w, b"!")  # before ``done``: poll() drains it once done
            job.done = True

    def _run(self, job: _Job) -> None:
        """Append + fsync, or compact: rewrite the .parm atomically, then empty the journal."""
        try:
            if job.snapshot is not None:
                write_parm(self.parm_path, job.snapshot)
                fd = self._journal_fd()
                os.ftruncate(fd, 0)
                os.fsync(fd)
            else:
                fd = self._journal_fd()
                os.write(fd, job.lines)
                os.fsync(fd)
            self.fsyncs += 1
        except OSError as exc:
            job.error = f"Params: not saved: {exc}"

    def _journal_fd(self) -> int:
        if self._fd < 0:
            new = not self.journal.exists()
            self._fd = os.open(self.journal, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
            if new:
                _fsync_dir(self.journal.parent)  # the journal's name is durable too
        return self._fd


def _drain(fd: int) -> None:
    try:
        while os.read(fd, 64):
            pass
    except (BlockingIOError, OSError):
        pass


def _fsync_dir(path: Path) -> None:
    try:
        dir_fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(dir_fd)
    except OSError:
        pass
    finally:
        os.close(dir_fd)


__all__ = ["ParamStore", "journal_path", "load_state", "read_journal", "read_parm", "stale_temps"]
