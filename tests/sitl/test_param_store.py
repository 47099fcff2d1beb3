"""Nothing acknowledged that is not kept (issue 12 point 6): the parameter journal and its
replay, stale temp files, the PARAM_SET echo only after the value is on disk, the mission store,
and SIGKILL trials against a real autopilot (a forked Service on real UDP sockets)."""

from __future__ import annotations

import contextlib
import os
import select
import signal
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from autopilot.params import make_registry, read_parm, write_parm
from autopilot.service.mission_server import MissionServer
from autopilot.service.missions import list_path, open_missions
from autopilot.service.param_store import (
    ParamStore,
    journal_line,
    journal_path,
    load_state,
    read_journal,
    stale_temps,
)
from protocol import mission as pm
from protocol.params import f32
from sim.bench_durable import Gcs, _fork_autopilot, _free_udp_port, _wait_up, sigkill_trials


def _poll_until_released(store: ParamStore, n: int, timeout_s: float = 10.0) -> list:
    out: list = []
    deadline = time.monotonic() + timeout_s
    while len(out) < n and time.monotonic() < deadline:
        released, error = store.poll(time.monotonic())
        assert error == ""
        out += released
        if len(out) < n:
            time.sleep(0.001)
    return out


def test_journal_replayed_on_the_parm_torn_tail_ignored_with_a_warning(tmp_path: Path) -> None:
    parm = tmp_path / "params-1.parm"
    write_parm(parm, {"ANGLE_MAX": 30.0, "RAT_RLL_P": 0.1})
    good = journal_line("ANGLE_MAX", 33.0) + journal_line("RAT_RLL_P", 0.125)
    damaged = b"ANGLE_MAX 99 00000000\n"  # a bad checksum in the middle: skipped, said
    later = journal_line("ANGLE_MAX", 36.5)
    journal_path(parm).write_bytes(good + damaged + later + journal_line("RAT_PIT_P", 0.2)[:9])
    sets, _errors, torn = read_journal(journal_path(parm))
    assert sets == [("ANGLE_MAX", 33.0), ("RAT_RLL_P", 0.125), ("ANGLE_MAX", 36.5)] and torn
    reg = make_registry()
    warnings = ParamStore(parm, reg).open()
    assert reg["ANGLE_MAX"] == 36.5 and reg["RAT_RLL_P"] == 0.125  # last line wins
    assert reg["RAT_PIT_P"] == make_registry()["RAT_PIT_P"]  # the torn set never happened
    assert any("torn last line ignored" in w for w in warnings)
    assert any(":3: damaged line ignored" in w for w in warnings)
    # compacted at start: a plain .parm (what Mission Planner / MAVProxy read), no journal
    values, perrors = read_parm(parm)
    assert perrors == [] and values["ANGLE_MAX"] == 36.5 and values["RAT_RLL_P"] == 0.125
    assert not journal_path(parm).exists()
    assert ParamStore(parm, make_registry()).open() == []  # the next start: nothing to say


def test_a_journal_of_only_a_torn_line_or_garbage_is_never_fatal(tmp_path: Path) -> None:
    parm = tmp_path / "params-1.parm"
    journal_path(parm).write_bytes(b"\x00\xff\xfe garbage")
    reg = make_registry()
    warnings = ParamStore(parm, reg).open()
    assert reg.as_dict() == make_registry().as_dict() and len(warnings) == 1
    assert "torn" in warnings[0]


def test_stale_temps_removed_at_start_only_ours(tmp_path: Path) -> None:
    ours = [tmp_path / "params-1.parm.k3j_x1.tmp", tmp_path / "params-1.parm.a.tmp"]
    other = tmp_path / "params-2.parm.zz.tmp"  # another vehicle's (sysid 2) write in flight
    for p in [*ours, other]:
        p.write_text("ANGLE_MAX 3")
    assert stale_temps(tmp_path / "params-1.parm") == sorted(ours)
    store = ParamStore(tmp_path / "params-1.parm", make_registry())
    assert store.open() == [] and store.removed_temps == 2
    assert not any(p.exists() for p in ours) and other.exists()
    mtmp = tmp_path / "mission-1.waypoints.q9.tmp"
    mtmp.write_text("QGC WPL 110\n0 1 0 16 0 0 0 0 0 0 0 1\n")
    from autopilot.vehicle import Vehicle

    open_missions(tmp_path, 1, Vehicle(), [])
    assert not mtmp.exists() and other.exists()


def test_echo_held_until_its_line_is_on_disk_and_burst_grouped(tmp_path: Path) -> None:
    parm = tmp_path / "params-1.parm"
    reg = make_registry()
    store = ParamStore(parm, reg)
    store.open()
    assert not store.hold("gcs", "refused-echo")  # nothing waiting: sent at once
    for k in range(100):
        reg.set("ANGLE_MAX", 20.0 + k * 0.25)
        store.record("ANGLE_MAX", reg["ANGLE_MAX"])
        assert store.hold("gcs", k)  # every echo held
    assert not journal_path(parm).exists() or b"ANGLE_MAX" not in journal_path(parm).read_bytes()
    released = _poll_until_released(store, 100)
    assert [m for _, m in released] == list(range(100))  # in order
    sets, _errors, _torn = read_journal(journal_path(parm))
    assert sets[-1] == ("ANGLE_MAX", 44.75) and len(sets) == 100
    assert store.fsyncs <= 3  # the burst is one append (the first poll takes all 100)
    store.compact_idle_s = 0.0  # the sets pause: folded into the .parm, journal emptied
    deadline = time.monotonic() + 10.0
    while store.journal_lines and time.monotonic() < deadline:
        store.poll(time.monotonic())
        time.sleep(0.001)
    assert store.journal_lines == 0 and journal_path(parm).read_bytes() == b""
    assert read_parm(parm)[0]["ANGLE_MAX"] == 44.75
    assert not store.busy() and select.select([store.wake_r], [], [], 0.0)[0] == []  # no spin
    store.close()


def test_journal_compacted_past_its_length_and_at_close(tmp_path: Path) -> None:
    parm = tmp_path / "params-1.parm"
    reg = make_registry()
    store = ParamStore(parm, reg, compact_lines=10)
    store.open()
    for k in range(35):
        reg.set("RAT_RLL_P", 0.05 + k * 0.001)
        store.record("RAT_RLL_P", reg["RAT_RLL_P"])
        store.hold("gcs", k)
        assert len(_poll_until_released(store, 1)) == 1
        assert store.journal_lines <= 10
        assert load_state(parm, make_registry())[0] == []
        got = make_registry()
        load_state(parm, got)
        assert got["RAT_RLL_P"] == reg["RAT_RLL_P"]  # what was echoed is on disk
    reg.set("RAT_RLL_P", 0.2)
    store.record("RAT_RLL_P", 0.2)
    store.hold("gcs", "last")
    assert store.close() == [("gcs", "last")]
    assert read_parm(parm)[0]["RAT_RLL_P"] == 0.2 and journal_path(parm).read_bytes() == b""


def test_a_write_error_is_said_and_the_echo_still_tells_the_truth(tmp_path: Path) -> None:
    blocker = tmp_path / "not-a-dir"
    blocker.write_text("")
    reg = make_registry()
    store = ParamStore(blocker / "params-1.parm", reg)
    reg.set("ANGLE_MAX", 40.0)
    store.record("ANGLE_MAX", 40.0)
    store.hold("gcs", "echo")
    deadline = time.monotonic() + 10.0
    released, error = [], ""
    while not released and time.monotonic() < deadline:
        released, error = store.poll(time.monotonic())
        time.sleep(0.001)
    assert released == [("gcs", "echo")] and error.startswith("Params: not saved:")
    assert store.write_errors == 1
    store.close()


def _upload(srv: MissionServer, items: list[pm.MissionItem]) -> object:
    sender = (255, 190)
    srv.handle(mav.MAVLink_mission_count_message(1, 1, len(items), 0), sender, "gcs", 0.0)
    reply: object = None
    for it in items:
        (reply,) = srv.handle(pm.item_int_message(it, (1, 1)), sender, "gcs", 0.0)
    return reply


def _square() -> list[pm.MissionItem]:
    return [pm.MissionItem(k, 6, 16, 0, 1, 0.0, 0.0, 0.0, 0.0, 473977420 + 900 * k, 85455940,
                           10.0) for k in range(4)]  # fmt: skip


def test_mission_ack_accepted_only_once_the_file_is_on_disk(tmp_path: Path) -> None:
    from autopilot.vehicle import Vehicle

    srv = open_missions(tmp_path, 1, Vehicle(), [])
    path = list_path(tmp_path, 1, pm.MISSION)
    ack = _upload(srv, _square())
    assert ack.type == mav.MAV_MISSION_ACCEPTED  # type: ignore[attr-defined]
    assert pm.from_wpl(path.read_text(), pm.MISSION)[0] == srv.lists[pm.MISSION]  # already
    assert not list(tmp_path.glob("*.tmp"))
    # the disk refuses (the file's name taken by a directory): MAV_MISSION_ERROR, never
    # ACCEPTED, and the list in force is still the old one
    old = srv.lists[pm.MISSION]
    path.unlink()
    path.mkdir()
    (path / "x").write_text("")
    ack = _upload(srv, _square()[:3])
    assert ack.type == mav.MAV_MISSION_ERROR  # type: ignore[attr-defined]
    assert srv.lists[pm.MISSION] == old
    (clear,) = srv.handle(mav.MAVLink_mission_clear_all_message(1, 1, 0), (255, 190), "g", 0.0)
    assert clear.type == mav.MAV_MISSION_ERROR and srv.lists[pm.MISSION] == old  # type: ignore[attr-defined]
    assert not list(tmp_path.glob("*.tmp"))


def test_mission_save_failure_is_an_error_ack_not_accepted() -> None:
    said: list[str] = []

    def full_disk(t: int, items: list) -> None:
        raise OSError(28, "No space left on device")

    srv = MissionServer(save=full_disk, notify=said.append)
    ack = _upload(srv, _square())
    assert ack.type == mav.MAV_MISSION_ERROR and srv.lists[pm.MISSION] == []  # type: ignore[attr-defined]
    assert any("cannot save" in s and "No space" in s for s in said)


# ---------------------------------------------------------------------- real processes
@pytest.fixture
def forked(tmp_path: Path) -> Iterator[Callable[[], tuple[int, Gcs]]]:
    """An autopilot (the real Service, forked) on real UDP sockets; SIGKILLed by PID."""
    pids: list[int] = []
    sim_port, gcs_port = _free_udp_port(), _free_udp_port()

    def start() -> tuple[int, Gcs]:
        gcs = Gcs(gcs_port)
        pid = _fork_autopilot(tmp_path, sim_port, gcs_port, 512)
        pids.append(pid)
        assert _wait_up(gcs, pid, 20.0), "the autopilot did not come up"
        return pid, gcs

    yield start
    for pid in pids:
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)
        with contextlib.suppress(ChildProcessError):
            os.waitpid(pid, 0)


def test_killed_the_moment_its_echo_arrives_the_value_is_kept(
    forked: Callable[[], tuple[int, Gcs]], tmp_path: Path
) -> None:
    """The echo means "on disk": a SIGKILL sent as soon as it is received loses nothing. (With
    the old 0.1 s save delay, every one of these was lost.)"""
    parm = tmp_path / "params-1.parm"
    for k, (name, value) in enumerate([("ANGLE_MAX", 31.5), ("RAT_RLL_P", 0.0875),
                                       ("RAT_PIT_I", 0.3125), ("ANGLE_MAX", 42.25)]):  # fmt: skip
        pid, gcs = forked()
        try:
            gcs.param_set(name, value)
            deadline = time.monotonic() + 10.0
            echo = None
            while echo is None and time.monotonic() < deadline:
                for m in gcs.recv(0.05):
                    if m.get_type() == "PARAM_VALUE" and m.param_id == name:
                        echo = m
                        break
            assert echo is not None and f32(echo.param_value) == f32(value)
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
        finally:
            gcs.close()
        reg = make_registry()
        errors, _ = load_state(parm, reg)
        assert [e for e in errors if "torn" not in e] == []
        assert reg[name] == value, f"set {k}: acknowledged {value}, reloaded {reg[name]}"


def test_sigkill_trials_nothing_acknowledged_is_lost(tmp_path: Path) -> None:
    """A small-count version of ``quadpilot bench --sigkill-trials 200``."""
    res = sigkill_trials(12, seed=5, state_dir=tmp_path, max_kill_s=0.12)
    assert res.problems == []
    assert (res.corrupt, res.acked_lost, res.temps_left) == (0, 0, 0)
    assert res.trials == 12 and res.acked >= 12  # the trials did acknowledge sets
    assert res.killed_at_start >= 1  # and some crashed a start (replay, compaction)


def test_killed_the_moment_a_mission_is_accepted_the_mission_is_kept(
    forked: Callable[[], tuple[int, Gcs]], tmp_path: Path
) -> None:
    """MISSION_ACK ACCEPTED means "on disk": a SIGKILL right after it loses nothing."""
    from protocol import mission_client as mc
    from protocol.link import open_link

    pid, gcs = forked()
    port = gcs.dest[1]
    gcs.close()
    link = open_link(f"udpout:127.0.0.1:{port}", 255, 190)
    try:
        items = _square()
        assert mc.upload(link, (1, 1), items) == mav.MAV_MISSION_ACCEPTED
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
    finally:
        link.close()
    path = list_path(tmp_path, 1, pm.MISSION)
    got, errors = pm.from_wpl(path.read_text(), pm.MISSION)
    assert errors == [] and [(i.x, i.y) for i in got] == [(i.x, i.y) for i in items]
