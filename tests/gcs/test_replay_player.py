"""protocol.ground.replay.ReplayPlayer: a tlog on its recorded clock, paced by a wall clock the
test holds (no sleeps, no real time)."""

from __future__ import annotations

from pathlib import Path

import pytest
from pymavlink.dialects.v20 import all as m

from protocol.ground.replay import KEEP_BEFORE_S, Poll, ReplayPlayer
from protocol.ground.tlog import TlogWriter, frame_ids

T0_US = 1_765_000_000_000_000
MAV = m.MAVLink(None, srcSystem=1, srcComponent=1)


class Wall:
    def __init__(self) -> None:
        self.t_s = 50.0

    def __call__(self) -> float:
        return self.t_s


def write(tmp_path: Path, seconds: int, hz: int = 10) -> Path:
    """``seconds`` of ATTITUDE at ``hz`` and a HEARTBEAT every second."""
    with TlogWriter.open(tmp_path, prefix="") as w:
        for k in range(seconds * hz):
            t_us = T0_US + k * 1_000_000 // hz
            if k % hz == 0:
                w.write(bytes(m.MAVLink_heartbeat_message(2, 3, 0, k // hz, 4, 3).pack(MAV)), t_us)
            w.write(bytes(m.MAVLink_attitude_message(k, 0, 0, 0, 0, 0, 0).pack(MAV)), t_us)
        return w.path


def times(p: Poll) -> list[float]:
    return [(t - T0_US) / 1e6 for t, _ in p.records]


def test_paced_by_the_recorded_times_at_speed(tmp_path: Path) -> None:
    wall = Wall()
    player = ReplayPlayer(write(tmp_path, 2), speed=2.0, wall=wall)
    assert player.count == 22 and player.duration_s == pytest.approx(1.9)
    first = player.poll()
    assert times(first) == [0.0, 0.0]  # heartbeat and attitude at 0
    assert first.wait_s == pytest.approx(0.05)  # the next is due 0.1 s later / 2
    wall.t_s += 0.25  # 0.5 s of recorded time
    assert times(player.poll()) == pytest.approx([0.1, 0.2, 0.3, 0.4, 0.5])
    assert player.now_s() == pytest.approx(T0_US / 1e6 + 0.5)
    wall.t_s += 0.02  # between records: the clock runs on, up to the next one only
    assert player.now_s() == pytest.approx(T0_US / 1e6 + 0.54)
    wall.t_s += 10.0  # the replay thread was late: the clock waits for the records
    assert player.now_s() == pytest.approx(T0_US / 1e6 + 0.6)
    assert len(player.poll().records) == 22 - 7 and not player.at_end  # not fed yet
    assert player.poll().records == [] and player.at_end  # the next poll: they were
    assert player.position_s() == pytest.approx(1.9)  # END: stays on the last record


def test_pause_freezes_the_clock(tmp_path: Path) -> None:
    wall = Wall()
    player = ReplayPlayer(write(tmp_path, 2), wall=wall)
    player.poll()
    wall.t_s += 0.3
    player.poll()
    player.pause()
    wall.t_s += 5.0
    assert player.poll().records == [] and player.position_s() == pytest.approx(0.3)
    player.resume()
    wall.t_s += 0.2
    assert times(player.poll()) == pytest.approx([0.4, 0.5])
    player.set_speed(0.5)
    wall.t_s += 0.2  # 0.1 s of recorded time at half speed
    assert times(player.poll()) == pytest.approx([0.6])


def test_a_seek_back_rebuilds_from_the_start_skipping_old_telemetry(tmp_path: Path) -> None:
    player = ReplayPlayer(write(tmp_path, 60), speed=0.0, wall=Wall())
    while not player.at_end:
        player.poll()
    assert player.seek_to_s(45.0) == 45.0
    polls = []
    while player.seeking:
        polls.append(player.poll())
    assert polls[0].reset and not any(p.reset for p in polls[1:])
    got = [(t, frame_ids(f)[2]) for p in polls for t, f in p.records]
    keep_from_us = T0_US + round((45.0 - KEEP_BEFORE_S) * 1e6)
    old = [msgid for t, msgid in got if t < keep_from_us]
    assert old and set(old) == {m.MAVLINK_MSG_ID_HEARTBEAT}  # ATTITUDE passed over unparsed
    assert next(t for t, msgid in got if msgid == m.MAVLINK_MSG_ID_ATTITUDE) == keep_from_us
    assert got[-1][0] == T0_US + 45_000_000 and player.position_s() == 45.0
    # a seek forward goes on from there, with no reset
    player.pause()
    player.seek_by(2.0)
    p = player.poll()
    assert not p.reset and times(p)[0] == pytest.approx(45.1) and times(p)[-1] == 47.0


def test_next_mode_change(tmp_path: Path) -> None:
    player = ReplayPlayer(write(tmp_path, 3), wall=Wall())  # custom_mode 0, 1, 2
    player.pause()
    index = player.next_mode_change(1, 0)
    assert index is not None and player.seek_to_index(index) == 1.0
    while player.seeking:
        player.poll()
    assert player.next_mode_change(1, 1) == 2 * 11 and player.next_mode_change(7, None) is None
