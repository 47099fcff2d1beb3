"""The ground side of the parameter protocol: pure state-machine tests, then one over a real
socket against the real vehicle process."""

from __future__ import annotations

import math
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest

import protocol.link  # noqa: F401  (MAVLink 2 environment before pymavlink)
from autopilot.params import ParamDecl, all_declarations
from autopilot.service.param_server import f32
from protocol.ground.param_client import (
    CONFIRMED,
    PENDING,
    REFUSED,
    SUPERSEDED,
    TIMED_OUT,
    ParamClient,
    Request,
    RequestList,
    RequestRead,
    SetParam,
)
from protocol.link import open_link
from tests.sitl.conftest import free_udp_port

DECLS = {
    d.name: d
    for d in (
        ParamDecl("ANG_RLL_P", 18.0, 0.0, 40.0, "1/s", "roll angle P"),
        ParamDecl("RAT_RLL_P", 2.0, 0.0, 10.0, "us/(deg/s)", "roll rate P"),
        ParamDecl("RAT_RLL_I", 0.15, 0.0, 10.0, "", "roll rate I"),
        ParamDecl("MOT_SPIN_MIN", 0.1, 0.0, 0.5, "", "motor idle throttle"),
    )
}
NAMES = sorted(DECLS)


def vehicle_values() -> dict[str, float]:
    return {n: d.default for n, d in DECLS.items()}


def feed_all(c: ParamClient, order: list[int], values: dict[str, float], now: float = 0.0) -> None:
    names = sorted(values)
    for i in order:
        c.on_param_value(
            names[i].encode().ljust(16, b"\0"), f32(values[names[i]]), 9, len(names), i, now
        )


def downloaded(known: bool = True) -> ParamClient:
    c = ParamClient(DECLS if known else None)
    c.start_download(0.0)
    feed_all(c, list(range(len(NAMES))), vehicle_values())
    assert c.complete
    return c


def echo(c: ParamClient, name: str, value: float, now: float) -> None:
    c.on_param_value(name, f32(value), 9, len(NAMES), NAMES.index(name), now)


# ---- download ---------------------------------------------------------------------------
def test_download_in_order() -> None:
    c = ParamClient(DECLS)
    assert c.start_download(0.0) == [RequestList()]
    assert c.progress == 0.0 and not c.complete
    feed_all(c, [0, 1], vehicle_values())
    assert c.count == 4 and c.progress == 0.5 and not c.complete
    feed_all(c, [2, 3], vehicle_values())
    assert c.complete and c.progress == 1.0 and len(c) == 4
    info = c.get("RAT_RLL_I")
    assert info is not None
    assert info.value == 0.15  # shortest decimal of the float32, not 0.15000000596...
    assert (info.index, info.default, info.max, info.unit) == (
        NAMES.index("RAT_RLL_I"),
        0.15,
        10.0,
        "",
    )
    assert c.tick(5.0) == []


def test_download_out_of_order_and_duplicates() -> None:
    c = ParamClient(None)
    c.start_download(0.0)
    feed_all(c, [3, 1, 3, 1, 1], vehicle_values())
    assert c.received == {1, 3} and c.progress == 0.5 and len(c) == 2
    feed_all(c, [0, 2], vehicle_values())
    assert c.complete
    info = c.get("ANG_RLL_P")
    assert info is not None and info.default is None and info.description == ""


def test_stall_rerequests_missing_by_index_bounded() -> None:
    many = {f"P{i:03d}": float(i) for i in range(40)}
    c = ParamClient(None)
    c.start_download(0.0)
    feed_all(c, list(range(0, 40, 2)), many, now=0.1)  # every odd index lost
    assert c.tick(0.5) == []  # not stalled yet
    sent: list[Request] = []
    t = 1.2
    for _ in range(200):  # a GCS ticking at 20 Hz for 10 s, the vehicle never answering
        reqs = c.tick(t)
        assert len(reqs) <= 10
        sent += reqs
        t += 0.05
    assert all(isinstance(r, RequestRead) and r.name is None for r in sent)
    assert len(sent) == 3 * 20  # three rounds over the 20 missing, then nothing more
    assert {r.index for r in sent if isinstance(r, RequestRead)} == set(range(1, 40, 2))
    assert c.stalled and not c.complete and c.failed_indices == list(range(1, 40, 2))


def test_stall_recovered_by_reads() -> None:
    many = {f"P{i:03d}": float(i) for i in range(25)}
    c = ParamClient(None)
    c.start_download(0.0)
    feed_all(c, list(range(5)), many, now=0.2)
    reqs = c.tick(1.3)
    assert [r.index for r in reqs if isinstance(r, RequestRead)] == list(range(5, 15))
    feed_all(c, list(range(5, 15)), many, now=1.35)  # batch answered → next batch at once
    reqs = c.tick(1.4)
    assert [r.index for r in reqs if isinstance(r, RequestRead)] == list(range(15, 25))
    feed_all(c, list(range(15, 25)), many, now=1.45)
    assert c.complete and not c.stalled and c.tick(5.0) == []


def test_no_answer_to_list_gives_up() -> None:
    c = ParamClient(None)
    c.start_download(0.0)
    sent = [r for k in range(100) for r in c.tick(k * 0.1)]
    assert sent == [RequestList()] * 3 and c.stalled and not c.complete


def test_unsolicited_value_keeps_known_index() -> None:
    c = downloaded()
    c.on_param_value(b"RAT_RLL_P\0\0\0", 3.0, 9, 4, 65535, 1.0)
    info = c.get("RAT_RLL_P")
    assert info is not None and info.value == 3.0 and info.index == NAMES.index("RAT_RLL_P")
    c.on_param_value("NEW_ONE", 1.0, 9, 5, -1, 1.0)
    new = c.get("NEW_ONE")
    assert new is not None and new.index == -1 and c.complete


# ---- sets -------------------------------------------------------------------------------
def test_set_confirmed_by_echo_float32() -> None:
    c = downloaded()
    reqs, reason = c.set("RAT_RLL_I", 0.25, 1.0)
    assert reason is None and reqs == [SetParam("RAT_RLL_I", 0.25, 9)]
    ch = c.last_change()
    assert ch is not None and ch.state is PENDING and ch.old == 0.15 and ch.attempts == 1
    assert c.values()["RAT_RLL_I"] == 0.15  # not shown until the vehicle says so
    c.set("RAT_RLL_P", 0.15, 1.0)
    echo(c, "RAT_RLL_P", 0.15, 1.1)  # the echo carries float32(0.15)
    last = c.last_change()
    assert last is not None and last.state is CONFIRMED and c.values()["RAT_RLL_P"] == 0.15
    assert ch.state is PENDING
    echo(c, "RAT_RLL_I", 0.25, 1.2)
    assert ch.state is CONFIRMED and c.values()["RAT_RLL_I"] == 0.25


def test_set_refused_by_vehicle() -> None:
    c = downloaded(known=False)
    c.set("ANG_RLL_P", 1e6, 1.0)
    echo(c, "ANG_RLL_P", 18.0, 1.1)  # the vehicle kept its old value
    ch = c.last_change()
    assert ch is not None and ch.state is REFUSED and ch.reported == 18.0
    assert c.values()["ANG_RLL_P"] == 18.0


def test_set_timeout_after_three_attempts() -> None:
    c = downloaded()
    c.set("RAT_RLL_P", 3.0, 0.0)
    sent = [r for k in range(1, 100) for r in c.tick(k * 0.1)]
    assert sent == [SetParam("RAT_RLL_P", 3.0, 9)] * 2  # 3 sends in all
    ch = c.last_change()
    assert ch is not None and ch.state is TIMED_OUT and ch.attempts == 3
    echo(c, "RAT_RLL_P", 3.0, 20.0)  # a late echo still updates the value shown
    assert ch.state is TIMED_OUT and c.values()["RAT_RLL_P"] == 3.0


def test_newer_set_supersedes() -> None:
    c = downloaded()
    c.set("RAT_RLL_P", 3.0, 0.0)
    c.set("RAT_RLL_P", 4.0, 0.1)
    first, second = c.changes[-2:]
    assert first.state is SUPERSEDED and second.state is PENDING
    echo(c, "RAT_RLL_P", 4.0, 0.2)
    assert second.state is CONFIRMED


@pytest.mark.parametrize(
    ("name", "value", "reason"),
    [
        ("NOPE", 1.0, "unknown parameter 'NOPE'"),
        ("RAT_RLL_P", math.nan, "RAT_RLL_P: NaN refused"),
        ("RAT_RLL_P", math.inf, "RAT_RLL_P: infinite value refused"),
        ("RAT_RLL_P", 12.0, "RAT_RLL_P: 12.0 out of range 0..10"),
        ("RAT_RLL_P", -0.5, "RAT_RLL_P: -0.5 out of range 0..10"),
    ],
)
def test_local_refusals(name: str, value: float, reason: str) -> None:
    c = downloaded()
    reqs, why = c.set(name, value, 0.0)
    assert reqs == [] and why is not None and why.startswith(reason)
    assert c.changes == []


def test_bound_as_float32_is_accepted_and_no_range_without_decls() -> None:
    c = downloaded()
    assert c.set("MOT_SPIN_MIN", f32(0.5), 0.0)[1] is None  # 0.5 is exact, still fine
    assert downloaded(known=False).set("RAT_RLL_P", 12.0, 0.0)[1] is None


def test_undo() -> None:
    c = downloaded()
    assert c.undo(0.0) == ([], "nothing to undo")
    c.set("RAT_RLL_P", 3.0, 0.0)
    assert c.undo(0.1)[1] == "nothing to undo"  # not confirmed yet
    echo(c, "RAT_RLL_P", 3.0, 0.2)
    c.set("ANG_RLL_P", 20.0, 0.3)
    echo(c, "ANG_RLL_P", 20.0, 0.4)
    reqs, reason = c.undo(0.5)
    assert reason is None and reqs == [SetParam("ANG_RLL_P", 18.0, 9)]
    echo(c, "ANG_RLL_P", 18.0, 0.6)
    reqs, _ = c.undo(0.7)  # walks further back
    assert reqs == [SetParam("RAT_RLL_P", 2.0, 9)]
    echo(c, "RAT_RLL_P", 2.0, 0.8)
    assert c.undo(0.9)[1] == "nothing to undo"
    assert len(c.changes) == 4


# ---- queries and files ------------------------------------------------------------------
def test_search() -> None:
    c = downloaded()
    assert [p.name for p in c.search("rll")] == ["ANG_RLL_P", "RAT_RLL_I", "RAT_RLL_P"]
    assert [p.name for p in c.search("RATE p")] == ["RAT_RLL_P"]
    assert [p.name for p in c.search("idle")] == ["MOT_SPIN_MIN"]
    assert c.search("zzz") == []


def test_changed_from_default_with_our_declarations() -> None:
    decls = {d.name: d for d in all_declarations()}
    c = ParamClient(decls)
    c.start_download(0.0)
    names = sorted(decls)
    values = {n: decls[n].default for n in names}
    values["ANG_RLL_P"] = 5.0
    feed_all(c, list(range(len(names))), values)
    assert c.complete
    assert [p.name for p in c.changed_from_default()] == ["ANG_RLL_P"]  # float32 defaults equal
    assert c.get("ANG_RLL_P").unit == "1/s"  # type: ignore[union-attr]
    assert ParamClient(None).changed_from_default() == []


def test_parm_round_trip(tmp_path: Path) -> None:
    c = downloaded()
    path = tmp_path / "sub" / "vehicle.parm"
    assert c.save_parm(path) is None
    text = path.read_text()
    assert "RAT_RLL_I        0.15\n" in text and "ANG_RLL_P        18\n" in text
    assert c.load_parm(path, 0.0) == ([], [])  # nothing differs
    path.write_text(text.replace("0.15", "0.3") + "BOGUS_P 1\nRAT_RLL_P 99\nbroken\n")
    reqs, errors = c.load_parm(path, 1.0)
    assert reqs == [SetParam("RAT_RLL_I", 0.3, 9)]
    assert any("broken" in e for e in errors)
    assert any(e.startswith("BOGUS_P: unknown") for e in errors)
    assert "RAT_RLL_P: 99.0 out of range 0..10" in errors


def test_load_missing_file(tmp_path: Path) -> None:
    reqs, errors = downloaded().load_parm(tmp_path / "nope.parm", 0.0)
    assert reqs == [] and errors == [f"parameter file not found: {tmp_path / 'nope.parm'}"]


# ---- the real vehicle over a socket -----------------------------------------------------
def test_against_real_vehicle(tmp_path: Path) -> None:
    link = open_link("udpin:127.0.0.1:0", source_system=255, source_component=190)
    port = link.port.getsockname()[1]
    cmd = [
        sys.executable,
        "-m",
        "autopilot.service",
        "--sim",
        f"udpin:127.0.0.1:{free_udp_port()}",
        "--out",
        f"udpout:127.0.0.1:{port}",
        "--state-dir",
        str(tmp_path),
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 60.0  # set again once the vehicle is up (read by pump)

    def send(reqs: list[Request]) -> None:
        for r in reqs:
            if isinstance(r, RequestList):
                link.mav.param_request_list_send(1, 1)
            elif isinstance(r, RequestRead):
                name = (r.name or "").encode()
                link.mav.param_request_read_send(1, 1, name, r.index)
            else:
                link.mav.param_set_send(1, 1, r.name.encode(), r.value, r.type)

    def pump(client: ParamClient, done: Callable[[], bool], max_msgs: int = 2000) -> None:
        for _ in range(max_msgs):
            if done() or time.monotonic() > deadline:
                return
            m = link.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.05)
            now = time.monotonic()
            if m is not None:
                send(
                    client.on_param_value(
                        m.param_id, m.param_value, m.param_type, m.param_count, m.param_index, now
                    )
                )
            send(client.tick(now))

    try:
        assert link.wait_heartbeat(timeout=30.0) is not None, "no heartbeat from the vehicle"
        deadline = time.monotonic() + 30.0
        ours = ParamClient({d.name: d for d in all_declarations()})
        send(ours.start_download(time.monotonic()))
        pump(ours, lambda: ours.complete)
        assert ours.complete and not ours.stalled
        assert ours.count == len(all_declarations()) == len(ours)

        reqs, reason = ours.set("ANG_RLL_P", 5.0, time.monotonic())
        assert reason is None
        send(reqs)
        ch = ours.last_change()
        assert ch is not None
        pump(ours, lambda: ch.state is not PENDING)
        assert ch.state is CONFIRMED and ours.values()["ANG_RLL_P"] == 5.0

        reqs, reason = ours.set("ANG_RLL_P", 1e6, time.monotonic())
        assert reqs == [] and reason == "ANG_RLL_P: 1000000.0 out of range 0..40"

        blind = ParamClient(None)  # no declarations: only the vehicle can refuse
        send(blind.start_download(time.monotonic()))
        pump(blind, lambda: blind.complete)
        assert blind.complete and blind.values()["ANG_RLL_P"] == 5.0
        reqs, reason = blind.set("ANG_RLL_P", 1e6, time.monotonic())
        assert reason is None
        send(reqs)
        ch2 = blind.last_change()
        assert ch2 is not None
        pump(blind, lambda: ch2.state is not PENDING)
        assert ch2.state is REFUSED and ch2.reported == 5.0
        assert blind.values()["ANG_RLL_P"] == 5.0
    finally:
        proc.kill()
        proc.wait(timeout=5)
        link.close()
