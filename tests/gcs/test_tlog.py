"""protocol.ground.tlog: the standard MAVLink telemetry log (8-byte BE µs timestamp + raw frame)."""

from __future__ import annotations

import struct
from pathlib import Path

import pytest

from protocol.ground.tlog import TlogReplay, TlogWriter, frame_length, read_tlog
from protocol.link import mavutil  # MAVLink 2, ardupilotmega dialect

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
    assert w.path.parent.is_dir() and w.path.suffix == ".tlog"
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
    import time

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
    for _ in range(3):
        w = TlogWriter.open(tmp_path, prefix="gcs")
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
        _ = TlogReplay(missing).count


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


class FakeClock:
    def __init__(self) -> None:
        self.now_s = 100.0
        self.sleeps: list[float] = []

    def __call__(self) -> float:
        return self.now_s

    def sleep(self, dt_s: float) -> None:
        self.sleeps.append(dt_s)
        self.now_s += dt_s


def test_replay_pacing_with_fake_clock(tmp_path: Path) -> None:
    frames = _frames(3)
    path = _write(tmp_path, frames, dt_us=200_000)
    replay = TlogReplay(path, speed=2.0)
    assert replay.count == 6
    assert replay.duration_s == pytest.approx(1.0)
    clk = FakeClock()
    times = []
    for fr in replay.frames(clock=clk, sleep=clk.sleep):
        times.append(clk.now_s - 100.0)
        assert fr in frames
    assert times == pytest.approx([0.0, 0.1, 0.2, 0.3, 0.4, 0.5])
    assert sum(clk.sleeps) == pytest.approx(0.5)


def test_replay_as_fast_as_possible_never_sleeps(tmp_path: Path) -> None:
    frames = _frames(3)
    path = _write(tmp_path, frames)
    clk = FakeClock()
    assert list(TlogReplay(path, speed=0).frames(clock=clk, sleep=clk.sleep)) == frames
    assert clk.sleeps == []


def test_replay_slow_consumer_does_not_sleep(tmp_path: Path) -> None:
    path = _write(tmp_path, _frames(2), dt_us=100_000)
    clk = FakeClock()
    for _ in TlogReplay(path, speed=1.0).frames(clock=clk, sleep=clk.sleep):
        clk.now_s += 1.0  # the consumer is slower than the recording
    assert clk.sleeps == []


def test_replay_pause_does_not_count(tmp_path: Path) -> None:
    path = _write(tmp_path, _frames(1), dt_us=1_000_000)
    replay = TlogReplay(path, speed=1.0, pause_poll_s=0.5)
    clk = FakeClock()
    gen = replay.frames(clock=clk, sleep=clk.sleep)
    next(gen)
    replay.pause()
    polls = 0

    def sleeper(dt_s: float) -> None:
        nonlocal polls
        clk.sleep(dt_s)
        if replay.paused:
            polls += 1
            if polls == 4:
                replay.resume()

    gen = replay.frames(clock=clk, sleep=sleeper)
    replay.resume()
    next(gen)
    replay.pause()
    start = clk.now_s
    next(gen)  # paused 2 s (4 polls), then 1 s of recorded pace
    assert polls == 4
    assert clk.now_s - start == pytest.approx(3.0)


def test_replay_rejects_negative_speed(tmp_path: Path) -> None:
    with pytest.raises(ValueError):
        TlogReplay(tmp_path / "x.tlog", speed=-1.0)


def test_replay_stops_when_sleep_returns_true(tmp_path: Path) -> None:
    import threading

    path = _write(tmp_path, _frames(3), dt_us=100_000)
    stop = threading.Event()
    stop.set()
    assert len(list(TlogReplay(path).frames(sleep=stop.wait))) == 1
    replay = TlogReplay(path)
    replay.pause()
    assert list(replay.frames(sleep=stop.wait)) == []
