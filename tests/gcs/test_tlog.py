"""protocol.ground.tlog: the standard MAVLink telemetry log (8-byte BE µs timestamp + raw frame)."""

from __future__ import annotations

import struct
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from protocol.ground.link import GcsLink
from protocol.ground.replay import ReplayPlayer
from protocol.ground.tlog import TlogWriter, frame_ids, frame_length, read_records, read_tlog
from protocol.link import mavutil  # MAVLink 2, ardupilotmega dialect
from tests.gcs.vehicles import TestVehicle

mavlink2 = mavutil.mavlink

T0_US = 1_765_000_000_000_000  # a plausible epoch time (µs)


def _mav() -> mavlink2.MAVLink:
    return mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)


def _frames(n: int = 5) -> list[bytes]:
    mav = _mav()
    out: list[bytes] = []
    for i in range(n):
        hb = mav.heartbeat_encode(2, 3, 81, 0, 4)
        att = mav.attitude_encode(i * 10, 0.1 * i, -0.2, 0.3, 0.01, 0.02, 0.03)
        out += [hb.pack(mav), att.pack(mav)]
    return out


def _write(tmp_path: Path, frames: list[bytes], dt_us: int = 100_000) -> Path:
    w = TlogWriter.open(tmp_path / "logs")
    for i, fr in enumerate(frames):
        w.write(fr, T0_US + i * dt_us)
    w.close()
    return w.path


def _signed_frame() -> bytes:
    """A hand-built MAVLink 2 frame with the signed flag: header, 2-byte payload, crc, 13-byte
    signature (contents need not verify: the reader only frames it)."""
    header = bytes([0xFD, 2, 0x01, 0, 7, 1, 1, 0, 0, 0])
    return header + b"\x01\x02" + b"\xaa\xbb" + bytes(range(13))


def test_round_trip_and_counters(tmp_path: Path) -> None:
    frames = _frames()
    w = TlogWriter.open(tmp_path / "logs", prefix="")
    assert w.path.suffix == ".tlog"
    for i, fr in enumerate(frames):
        w.write(fr, T0_US + i)
    w.flush()
    assert w.bytes_written == sum(8 + len(f) for f in frames)
    w.close()
    assert w.path.stat().st_size == w.bytes_written
    got = list(read_tlog(w.path))
    assert [f for _, f in got] == frames
    assert [t for t, _ in got] == [T0_US + i for i in range(len(frames))]
    raw = w.path.read_bytes()
    assert struct.unpack(">Q", raw[:8])[0] == T0_US  # big-endian µs first


def test_default_timestamp_is_now(tmp_path: Path) -> None:
    w = TlogWriter.open(tmp_path)
    before = time.time() * 1e6
    w.write(_frames(1)[0])
    w.close()
    ((t_us, _),) = list(read_tlog(w.path))
    assert before - 1e6 < t_us < before + 5e6


def test_write_after_close_is_ignored(tmp_path: Path) -> None:
    w = TlogWriter.open(tmp_path)
    w.close()
    w.write(b"\xfe\x00")
    w.flush()
    w.close()
    assert w.bytes_written == 0 and w.closed


def test_names_are_unique(tmp_path: Path) -> None:
    paths = set()
    writers = [TlogWriter.open(tmp_path, prefix="gcs") for _ in range(3)]  # same second
    for w in writers:
        w.write(_frames(1)[0])  # the file is made now: a name taken meanwhile is skipped
        paths.add(w.path)
        w.close()
    assert len(paths) == 3
    assert all(p.name.startswith("gcs_") and p.name.endswith(".tlog") for p in paths)


def test_signed_and_v1_frames_are_framed(tmp_path: Path) -> None:
    signed = _signed_frame()
    assert frame_length(signed, 0) == len(signed) == 2 + 12 + 13
    v1 = bytes([0xFE, 3, 0, 1, 1, 0]) + b"abc" + b"\x00\x00"
    assert frame_length(v1, 0) == len(v1)
    frames = [signed, v1, *_frames(1)]
    assert [f for _, f in read_tlog(_write(tmp_path, frames))] == frames


def test_truncated_tail_stops_cleanly(tmp_path: Path) -> None:
    frames = _frames()
    path = _write(tmp_path, frames)
    raw = path.read_bytes()
    for cut in (3, 8, 9, 12):
        path.write_bytes(raw[:-cut])
        got = [f for _, f in read_tlog(path)]
        assert got == frames[: len(got)] and len(got) >= len(frames) - 1


def test_garbage_is_survived(tmp_path: Path) -> None:
    path = tmp_path / "junk.tlog"
    path.write_bytes(b"this is not a telemetry log at all, just text\n" * 50)
    assert list(read_tlog(path)) == []
    path.write_bytes(b"")
    assert list(read_tlog(path)) == []
    path.write_bytes(b"\x00" * 3)
    assert list(read_tlog(path)) == []


def test_resync_after_garbage_in_the_middle(tmp_path: Path) -> None:
    frames = _frames(4)
    path = _write(tmp_path, frames[:4])
    good = path.read_bytes()
    tail = _write(tmp_path, frames[4:]).read_bytes()
    path.write_bytes(good + b"garbage-bytes-here" + tail)
    got = [f for _, f in read_tlog(path)]
    assert got[:4] == frames[:4]
    assert got[-len(frames[4:]) :] == frames[4:]


def test_missing_file_names_the_path(tmp_path: Path) -> None:
    missing = tmp_path / "nope" / "flight.tlog"
    with pytest.raises(FileNotFoundError, match=r"flight\.tlog"):
        list(read_tlog(missing))
    with pytest.raises(FileNotFoundError, match=str(missing.parent.name)):
        ReplayPlayer(missing)


def test_pymavlink_reads_our_file(tmp_path: Path) -> None:
    frames = _frames(3)
    path = _write(tmp_path, frames, dt_us=250_000)
    mlog = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    got = []
    while (m := mlog.recv_match()) is not None:
        got.append(m)
    mlog.close()
    assert [m.get_type() for m in got] == ["HEARTBEAT", "ATTITUDE"] * 3
    assert [bytes(m.get_msgbuf()) for m in got] == frames
    assert got[0]._timestamp == pytest.approx(T0_US / 1e6)
    assert got[-1]._timestamp == pytest.approx((T0_US + 5 * 250_000) / 1e6)
    assert got[3].roll == pytest.approx(0.1)


def test_records_carry_their_offsets(tmp_path: Path) -> None:
    frames = _frames(3)
    path = _write(tmp_path, frames)
    recs = list(read_records(path))
    assert [f for _, _, f in recs] == frames
    offsets = [o for o, _, _ in recs]
    assert offsets[0] == 0 and offsets[1] == 8 + len(frames[0])
    assert [f for _, _, f in read_records(path, offsets[3])] == frames[3:]  # read from there
    assert frame_ids(frames[1]) == (1, 1, 30)  # sysid, compid, ATTITUDE


# ---------------------------------------------------------------------------- the writer
def test_no_file_until_the_first_record(tmp_path: Path) -> None:
    """A session that never heard or sent a message (a failed start) leaves no empty log."""
    logs = tmp_path / "logs" / "2026-12-13"
    w = TlogWriter.open(logs, prefix="")
    w.flush()
    w.close()
    assert not logs.exists() and not w.created
    w = TlogWriter.open(logs, prefix="")
    w.write(_frames(1)[0], T0_US)
    assert w.path.is_file() and w.created
    w.close()
    assert [t for t, _ in read_tlog(w.path)] == [T0_US]


class Clock:
    def __init__(self) -> None:
        self.t_s = 100.0

    def __call__(self) -> float:
        return self.t_s


def test_records_reach_the_file_within_flush_s(tmp_path: Path) -> None:
    """Buffered, but never for more than ``flush_s`` (a crash loses at most that): flushed on
    the next write or the owner's ``flush_due`` once a record has waited that long."""
    clock = Clock()
    w = TlogWriter.open(tmp_path, prefix="", flush_s=0.5, clock=clock)
    frames = _frames(3)
    w.write(frames[0], T0_US)
    clock.t_s += 0.3
    w.write(frames[1], T0_US + 1)
    assert w.path.stat().st_size == 0  # still in the buffer (0.3 s old)
    assert not w.flush_due()
    clock.t_s += 0.2
    assert w.flush_due()  # the first record is 0.5 s old: out it goes, with the second
    assert w.path.stat().st_size == w.bytes_written
    clock.t_s += 5.0
    assert not w.flush_due()  # nothing waiting
    w.write(frames[2], T0_US + 2)
    clock.t_s += 0.6
    w.write(frames[3], T0_US + 3)  # a write after flush_s flushes too
    assert w.path.stat().st_size == w.bytes_written
    w.close()


def _sysids_on_disk(path: Path) -> set[int]:
    return {frame_ids(f)[0] for _, f in read_tlog(path)} if path.exists() else set()


def test_a_live_link_records_both_directions_within_a_second(
    tmp_path: Path, gcs_port: int, make_vehicle: Callable[..., TestVehicle]
) -> None:
    """As MAVProxy's: the GCS's own messages are in the log too, with their times; and what
    was recorded reaches the file while the GCS runs (a crash loses at most FLUSH_S), not
    when 64 KiB have piled up in the buffer or at the exit."""
    tlog = TlogWriter.open(tmp_path / "logs", prefix="")
    link = GcsLink(url=f"udpin:127.0.0.1:{gcs_port}", tlog=tlog, request_streams=False)
    try:
        link.start()
        make_vehicle("ardupilot")  # 1 Hz heartbeats only: streams are not asked for
        deadline = time.monotonic() + 15.0
        while _sysids_on_disk(tlog.path) < {1, 255}:  # the vehicle's and ours, on disk
            assert time.monotonic() < deadline, f"on disk: {_sysids_on_disk(tlog.path)}"
            time.sleep(0.05)
        with link.lock:
            assert tlog.bytes_written < 16 * 1024  # a flush put them there, not a full buffer
    finally:
        link.stop()
    mlog = mavutil.mavlink_connection(str(tlog.path), dialect="all")
    ours = []
    while (m := mlog.recv_match(type="HEARTBEAT")) is not None:
        if m.get_srcSystem() == 255:
            ours.append(m)
    mlog.close()
    assert ours and ours[0].type == mavlink2.MAV_TYPE_GCS
    assert abs(ours[0]._timestamp - time.time()) < 600  # stamped when it was sent


@pytest.mark.parametrize("url", ["nonsense:", "udpin:127.0.0.1:{port}"])
def test_a_gcs_that_never_heard_a_vehicle_leaves_no_log(
    url: str, tmp_path: Path, gcs_port: int
) -> None:
    """A failed start (a bad URL, nobody on the port) leaves no .tlog, empty or of our own
    heartbeats (sent to nobody)."""
    from gcs.app import build_app
    from tests.gcs.pilot_helpers import run, settle, wait_for

    app = build_app(url.format(port=gcs_port), tmp_path)

    async def body() -> None:
        async with app.run_test(size=(80, 24)) as pilot:
            await wait_for(pilot, lambda: app.link.status != "starting", what="the link up")
            await settle(pilot, 1.2)  # a duration: a heartbeat or two of ours go out

    try:
        run(body)
    finally:
        app.link.stop()
    assert list(tmp_path.rglob("*.tlog")) == []
