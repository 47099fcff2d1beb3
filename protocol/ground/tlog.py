"""MAVLink telemetry logs (``.tlog``), the format MAVProxy and QGroundControl write.

A tlog is a plain sequence of records, each an 8-byte big-endian unsigned count of µs since
the Unix epoch followed by one raw MAVLink frame (v1 ``0xFE`` or v2 ``0xFD``) exactly as it
was on the wire. There is no header. pymavlink reads these files natively.
"""

from __future__ import annotations

import struct
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import BinaryIO

MAGIC_V1 = 0xFE
MAGIC_V2 = 0xFD
SIGNED_FLAG = 0x01  # MAVLINK_IFLAG_SIGNED in incompat_flags
SIGNATURE_LEN = 13
_TS = struct.Struct(">Q")
_BUFFER_BYTES = 1 << 16
_CHUNK_BYTES = 1 << 16
_MAX_FRAME = 280  # v2: 10 header + 255 payload + 2 crc + 13 signature
_MAX_GAP_US = 3600 * 1_000_000  # resync: a timestamp this close to the last good one
_RESYNC_STRICT_BYTES = 4096  # ...unless this much garbage was skipped (then any magic will do)


def _now_us() -> int:
    return time.time_ns() // 1000


@dataclass
class TlogWriter:
    """Appends (timestamp, frame) records to one tlog file; buffered, never flushes per write."""

    path: Path
    _file: BinaryIO | None = field(default=None, repr=False)
    bytes_written: int = 0

    @classmethod
    def open(cls, logs_dir: Path, prefix: str = "gcs") -> TlogWriter:
        """Create ``logs_dir`` and a new ``PREFIX_YYYY-mm-dd_HH-MM-SS.tlog`` in it (local time).

        An empty prefix gives the bare date-time name. If the name exists ``_1``, ``_2``…
        are appended, so an existing log is never overwritten."""
        logs_dir = Path(logs_dir)
        logs_dir.mkdir(parents=True, exist_ok=True)
        stamp = datetime.now().strftime("%Y-%m-%d_%H-%M-%S")
        stem = f"{prefix}_{stamp}" if prefix else stamp
        n = 0
        while True:
            path = logs_dir / (f"{stem}.tlog" if n == 0 else f"{stem}_{n}.tlog")
            try:
                f = open(path, "xb", buffering=_BUFFER_BYTES)  # noqa: SIM115 - closed by close()
            except FileExistsError:
                n += 1
                continue
            return cls(path=path, _file=f)

    @property
    def closed(self) -> bool:
        return self._file is None

    def write(self, frame: bytes, t_us: int | None = None) -> None:
        """Append one frame stamped ``t_us`` (default: now). Ignored after :meth:`close`."""
        f = self._file
        if f is None or not frame:
            return
        stamp = _now_us() if t_us is None else t_us
        f.write(_TS.pack(stamp & 0xFFFF_FFFF_FFFF_FFFF))
        f.write(frame)
        self.bytes_written += _TS.size + len(frame)

    def flush(self) -> None:
        if self._file is not None:
            self._file.flush()

    def close(self) -> None:
        f, self._file = self._file, None
        if f is not None:
            f.close()

    def __enter__(self) -> TlogWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def frame_length(buf: bytes | bytearray, pos: int) -> int | None:
    """Length of the MAVLink frame starting at ``buf[pos]``; None if that is no magic byte or
    the header is not complete in ``buf``."""
    if pos >= len(buf):
        return None
    magic = buf[pos]
    if magic == MAGIC_V2:
        if pos + 3 > len(buf):
            return None
        n = buf[pos + 1] + 12
        if buf[pos + 2] & SIGNED_FLAG:
            n += SIGNATURE_LEN
        return n
    if magic == MAGIC_V1:
        if pos + 2 > len(buf):
            return None
        return buf[pos + 1] + 8
    return None


def read_tlog(path: Path | str) -> Iterator[tuple[int, bytes]]:
    """Yield ``(t_us, frame_bytes)`` for every record of a tlog.

    Never raises on bad data: a truncated last record ends the iteration; garbage between
    records is skipped by scanning for the next timestamp followed by a MAVLink magic byte
    (for the first 4 KiB of a scan, the timestamp must also be within an hour of the last
    good one). Frames are not CRC-checked: that is the MAVLink parser's job. Raises ``FileNotFoundError`` naming the path if the
    file does not exist."""
    path = Path(path)
    try:
        f = open(path, "rb")  # noqa: SIM115 - closed in the finally below
    except FileNotFoundError:
        raise FileNotFoundError(f"tlog not found: {path}") from None
    try:
        buf = bytearray()
        pos = 0
        eof = False
        last_t: int | None = None
        skipped = 0  # garbage bytes since the last good record
        while True:
            if not eof and len(buf) - pos < _TS.size + _MAX_FRAME:
                del buf[:pos]
                pos = 0
                chunk = f.read(_CHUNK_BYTES)
                if chunk:
                    buf += chunk
                else:
                    eof = True
            if len(buf) - pos < _TS.size + 2:
                return
            n = frame_length(buf, pos + _TS.size)
            t_us = _TS.unpack_from(buf, pos)[0]
            plausible = (
                skipped == 0
                or last_t is None
                or skipped > _RESYNC_STRICT_BYTES
                or abs(t_us - last_t) <= _MAX_GAP_US
            )
            if n is not None and plausible:
                end = pos + _TS.size + n
                if end > len(buf):
                    if eof:
                        return  # truncated tail
                    continue  # need more bytes (read above on the next turn)
                yield t_us, bytes(buf[pos + _TS.size : end])
                last_t = t_us
                skipped = 0
                pos = end
            else:
                pos += 1  # garbage: slide one byte and look again
                skipped += 1
    finally:
        f.close()


@dataclass
class TlogReplay:
    """Replays a tlog's frames at ``speed`` × the recorded pace (0 = as fast as possible)."""

    path: Path
    speed: float = 1.0
    _count: int | None = field(default=None, repr=False)
    _duration_s: float = field(default=0.0, repr=False)
    _paused: bool = field(default=False, repr=False)
    pause_poll_s: float = 0.05

    def __post_init__(self) -> None:
        self.path = Path(self.path)
        if not self.speed >= 0.0:
            raise ValueError(f"replay speed must be >= 0, got {self.speed}")

    def _scan(self) -> None:
        count = 0
        first: int | None = None
        last = 0
        for t_us, _ in read_tlog(self.path):
            if first is None:
                first = t_us
            last = t_us
            count += 1
        self._count = count
        self._duration_s = 0.0 if first is None else max(0, last - first) / 1e6

    @property
    def count(self) -> int:
        """Number of records (the file is scanned once, on first use)."""
        if self._count is None:
            self._scan()
        assert self._count is not None
        return self._count

    @property
    def duration_s(self) -> float:
        """Time from the first to the last record (s, recorded time)."""
        if self._count is None:
            self._scan()
        return self._duration_s

    @property
    def paused(self) -> bool:
        return self._paused

    def pause(self) -> None:
        self._paused = True

    def resume(self) -> None:
        self._paused = False

    def frames(
        self,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], object] = time.sleep,
    ) -> Iterator[bytes]:
        """Yield frames, sleeping so each comes out at its recorded offset from the first
        record divided by ``speed``. Time spent paused is not counted. A ``sleep`` that
        returns True ends the replay, so a ``threading.Event().wait`` can stop it."""
        t0_us: int | None = None
        wall0 = 0.0
        for t_us, frame in read_tlog(self.path):
            if self._paused:
                started = clock()
                while self._paused:
                    if sleep(self.pause_poll_s) is True:
                        return
                wall0 += clock() - started
            if self.speed > 0.0:
                if t0_us is None:
                    t0_us, wall0 = t_us, clock()
                due = wall0 + (t_us - t0_us) / 1e6 / self.speed
                wait_s = due - clock()
                if wait_s > 0.0 and sleep(wait_s) is True:
                    return
            yield frame
