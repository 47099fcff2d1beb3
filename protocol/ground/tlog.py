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
FLUSH_S = 0.5  # a written record reaches the file within this (plus one link loop)


def _now_us() -> int:
    return time.time_ns() // 1000


@dataclass
class TlogWriter:
    """Appends (timestamp, frame) records to one tlog file.

    The file (and its directory) is created on the first record, so a session that never
    heard or sent a message leaves no empty log behind. Writes are buffered, and the buffer is
    flushed to the file at most ``flush_s`` after a record was written: on the next write or
    the owner's :meth:`flush_due` call (the link's loop calls it every few tens of ms), so a
    crash of the process loses at most the last ``flush_s`` of the log (MAVProxy flushes
    about as often)."""

    path: Path
    flush_s: float = FLUSH_S
    clock: Callable[[], float] = time.monotonic  # for the flush timing only
    _file: BinaryIO | None = field(default=None, repr=False)
    _closed: bool = field(default=False, repr=False)
    _unflushed_since_s: float | None = field(default=None, repr=False)
    bytes_written: int = 0

    @classmethod
    def open(cls, logs_dir: Path, prefix: str = "gcs", flush_s: float = FLUSH_S,
             clock: Callable[[], float] = time.monotonic) -> TlogWriter:  # fmt: skip
        """A writer for a new ``PREFIX_YYYY-mm-dd_HH-MM-SS.tlog`` in ``logs_dir`` (local time).

        An empty prefix gives the bare date-time name. If the name exists ``_1``, ``_2``…
        are appended, so an existing log is never overwritten (checked again when the file is
        created on the first record: :attr:`path` may then move on to a free name)."""
        stamp = datetime.now().strftime("%Y-%m-%d_%H-%M-%S")
        stem = f"{prefix}_{stamp}" if prefix else stamp
        return cls(path=_free_name(Path(logs_dir), stem), flush_s=flush_s, clock=clock)

    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def created(self) -> bool:
        """True once the file exists (the first record was written)."""
        return self._file is not None or (self._closed and self.bytes_written > 0)

    def _create(self) -> BinaryIO:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        stem = self.path.stem
        while True:
            try:
                f = open(self.path, "xb", buffering=_BUFFER_BYTES)  # noqa: SIM115 - closed by close()
            except FileExistsError:
                self.path = _free_name(self.path.parent, stem)
                continue
            self._file = f
            return f

    def write(self, frame: bytes, t_us: int | None = None) -> None:
        """Append one frame stamped ``t_us`` (default: now). Ignored after :meth:`close`."""
        if self._closed or not frame:
            return
        f = self._file if self._file is not None else self._create()
        stamp = _now_us() if t_us is None else t_us
        f.write(_TS.pack(stamp & 0xFFFF_FFFF_FFFF_FFFF))
        f.write(frame)
        self.bytes_written += _TS.size + len(frame)
        if self._unflushed_since_s is None:
            self._unflushed_since_s = self.clock()
        self.flush_due()

    def flush_due(self) -> bool:
        """Flush if a record has waited ``flush_s`` or more in the buffer; True if it did."""
        since = self._unflushed_since_s
        if since is None or self.clock() - since < self.flush_s:
            return False
        self.flush()
        return True

    def flush(self) -> None:
        if self._file is not None:
            self._file.flush()
        self._unflushed_since_s = None

    def close(self) -> None:
        f, self._file = self._file, None
        self._closed = True
        if f is not None:
            f.close()

    def __enter__(self) -> TlogWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _free_name(logs_dir: Path, stem: str) -> Path:
    """``logs_dir/STEM.tlog``, or ``STEM_1.tlog``, ``STEM_2.tlog``… the first that is free."""
    n = 0
    while True:
        path = logs_dir / (f"{stem}.tlog" if n == 0 else f"{stem}_{n}.tlog")
        if not path.exists():
            return path
        n += 1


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
    """Yield ``(t_us, frame_bytes)`` for every record of a tlog (see :func:`read_records`)."""
    for _, t_us, frame in read_records(path):
        yield t_us, frame


def read_records(path: Path | str, start: int = 0) -> Iterator[tuple[int, int, bytes]]:
    """Yield ``(offset, t_us, frame_bytes)`` for every record of a tlog from byte ``start``
    (a record's ``offset``: where its timestamp starts in the file).

    Never raises on bad data: a truncated last record ends the iteration; garbage between
    records is skipped by scanning for the next timestamp followed by a MAVLink magic byte
    (for the first 4 KiB of a scan, the timestamp must also be within an hour of the last
    good one). Frames are not CRC-checked: that is the MAVLink parser's job. Raises
    ``FileNotFoundError`` naming the path if the file does not exist."""
    path = Path(path)
    try:
        f = open(path, "rb")  # noqa: SIM115 - closed in the finally below
    except FileNotFoundError:
        raise FileNotFoundError(f"tlog not found: {path}") from None
    try:
        f.seek(start)
        base = start  # the file offset of buf[0]
        buf = bytearray()
        pos = 0
        eof = False
        last_t: int | None = None
        skipped = 0  # garbage bytes since the last good record
        while True:
            if not eof and len(buf) - pos < _TS.size + _MAX_FRAME:
                del buf[:pos]
                base += pos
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
                yield base + pos, t_us, bytes(buf[pos + _TS.size : end])
                last_t = t_us
                skipped = 0
                pos = end
            else:
                pos += 1  # garbage: slide one byte and look again
                skipped += 1
    finally:
        f.close()


def frame_ids(frame: bytes) -> tuple[int, int, int]:
    """``(sysid, compid, msgid)`` from a frame's header, without parsing it; -1s if short."""
    if len(frame) >= 10 and frame[0] == MAGIC_V2:
        return frame[5], frame[6], frame[7] | frame[8] << 8 | frame[9] << 16
    if len(frame) >= 6 and frame[0] == MAGIC_V1:
        return frame[3], frame[4], frame[5]
    return -1, -1, -1
