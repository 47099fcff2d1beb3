"""protocol.mission_transfer against the vehicle's own side (autopilot.service.mission_server)
in process: every message goes over the wire format (packed by the sender's MAVLink, parsed by
the receiver's), one side's output is the other's input, and the clock is passed by hand —
uploads, downloads, clear, a lost message each way (retry), a refusal, a silent vehicle."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from autopilot.service.mission_server import MissionServer
from protocol import mission as pm
from protocol.mission_transfer import (
    ACCEPTED,
    CANCELLED,
    RETRIES,
    RETRY_S,
    Clear,
    Download,
    Transfer,
    Upload,
)

VEHICLE = (1, 1)
GCS = (255, 190)
LAT, LON = 473977420, 85455940
MAX_STEPS = 1000  # a bound on every exchange below


def _wire(sender: tuple[int, int]) -> tuple[mav.MAVLink, mav.MAVLink]:
    return mav.MAVLink(None, *sender), mav.MAVLink(None)


def wp(seq: int, north_m: float = 0.0, cmd: int = mav.MAV_CMD_NAV_WAYPOINT,
       mtype: int = pm.MISSION) -> pm.MissionItem:  # fmt: skip
    return pm.MissionItem(seq, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, cmd, 0, 1, 0.0, 2.0, 0.0,
                          math.nan, LAT + round(north_m * 90), LON, 10.0, mtype)  # fmt: skip


def square(n: int = 5) -> list[pm.MissionItem]:
    return [wp(0)] + [wp(k, 20.0 * k) for k in range(1, n)]


@dataclass
class Loop:
    """The GCS's transfer and the vehicle's server joined by a lossy in-memory wire."""

    server: MissionServer = field(default_factory=MissionServer)
    now_s: float = 0.0
    drop: set[tuple[str, int]] = field(default_factory=set)  # (type, nth of that type) to lose
    seen: dict[str, int] = field(default_factory=dict)
    to_vehicle: list[str] = field(default_factory=list)  # types the vehicle received

    def __post_init__(self) -> None:
        self.gcs_mav, self.gcs_parse = _wire(GCS)
        self.veh_mav, self.veh_parse = _wire(VEHICLE)

    def _over(self, msg: object, mav_out: mav.MAVLink, parse: mav.MAVLink) -> object | None:
        kind = msg.get_type()  # type: ignore[attr-defined]
        n = self.seen[kind] = self.seen.get(kind, 0) + 1
        if (kind, n) in self.drop:
            return None
        return parse.decode(bytearray(msg.pack(mav_out)))  # type: ignore[attr-defined]

    def to_server(self, msgs: list[object]) -> list[object]:
        replies: list[object] = []
        for m in msgs:
            got = self._over(m, self.gcs_mav, self.veh_parse)
            if got is not None:
                self.to_vehicle.append(got.get_type())
                sender = (got.get_srcSystem(), got.get_srcComponent())
                replies += self.server.handle(got, sender, "gcs", self.now_s)
        return replies

    def run(self, t: Transfer, advance_s: float = 0.25) -> Transfer:
        """Until ``t`` finishes: messages both ways, the clock moved on when both are quiet."""
        out = t.start(self.now_s)
        for _ in range(MAX_STEPS):
            if t.finished:
                self.to_server(out)  # the last ACK of a download reaches the vehicle too
                return t
            replies = self.to_server(out)
            out = []
            for r in replies:
                got = self._over(r, self.veh_mav, self.gcs_parse)
                if got is not None:
                    out += t.on_message(got, self.now_s)
            if not out and not replies:
                self.now_s += advance_s
                out = t.tick(self.now_s)
                out_v = [m for _, m in self.server.tick(self.now_s)]
                for r in out_v:
                    got = self._over(r, self.veh_mav, self.gcs_parse)
                    if got is not None:
                        out += t.on_message(got, self.now_s)
        raise AssertionError(f"{t.label} did not finish in {MAX_STEPS} steps")


def test_upload_then_download_gives_the_same_list() -> None:
    loop = Loop()
    up = loop.run(Upload(VEHICLE, items=square()))
    assert up.result is not None and up.result.ok, up.result
    assert (up.done, up.total) == (5, 5)
    assert [it.x for it in loop.server.lists[pm.MISSION]] == [it.x for it in square()]
    down = loop.run(Download(VEHICLE))
    assert down.result is not None and down.result.ok and (down.done, down.total) == (5, 5)
    assert [(it.seq, it.x, it.y, it.z, it.command) for it in down.items] == [
        (it.seq, it.x, it.y, it.z, it.command) for it in square()
    ]
    assert loop.to_vehicle[-1] == "MISSION_ACK"  # the download was closed with our ACK
    assert loop.now_s == 0.0  # nothing was lost: no timer ran


def test_progress_counts_the_items_the_vehicle_took() -> None:
    loop = Loop()
    up = Upload(VEHICLE, items=square(4))
    out = up.start(0.0)
    seen: list[tuple[int, int]] = [(up.done, up.total)]
    for _ in range(20):
        replies = loop.to_server(out)
        out = [r for m in replies for r in up.on_message(loop._over(m, loop.veh_mav,
                                                                      loop.gcs_parse), 0.0)]  # fmt: skip
        seen.append((up.done, up.total))
        if up.finished:
            break
    assert seen == [(0, 4), (0, 4), (1, 4), (2, 4), (3, 4), (4, 4)]


def test_fence_and_rally_lists_are_their_own() -> None:
    loop = Loop()
    vertex = mav.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
    fence = [replace(wp(k, 100.0 * k, vertex, pm.FENCE), param1=4.0) for k in range(4)]
    up = loop.run(Upload(VEHICLE, pm.FENCE, items=fence))
    assert up.result is not None and up.result.ok, up.result
    assert loop.server.lists[pm.MISSION] == [] and len(loop.server.lists[pm.FENCE]) == 4
    assert loop.run(Download(VEHICLE)).items == []  # the mission: still empty
    down = loop.run(Download(VEHICLE, pm.FENCE))
    assert [it.command for it in down.items] == [mav.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION] * 4
    assert down.label == "download fence"


def test_a_lost_request_is_re_sent_after_the_timeout() -> None:
    """The vehicle's MISSION_REQUEST_INT for item 2 is lost: the vehicle asks again when its
    own timer runs out, or we re-send item 1 (it is answered by asking for item 2 again)."""
    loop = Loop(drop={("MISSION_REQUEST_INT", 3)})
    up = loop.run(Upload(VEHICLE, items=square()))
    assert up.result is not None and up.result.ok, up.result
    assert RETRY_S <= loop.now_s < 2 * RETRY_S + 0.5  # one timeout, not more
    assert len(loop.server.lists[pm.MISSION]) == 5


def test_a_lost_item_is_re_sent_after_the_timeout() -> None:
    """Our MISSION_ITEM_INT 3 is lost: after RETRY_S of silence it goes again."""
    loop = Loop(drop={("MISSION_ITEM_INT", 4)})
    up = Upload(VEHICLE, items=square())
    loop.run(up)
    assert up.result is not None and up.result.ok, up.result
    assert loop.to_vehicle.count("MISSION_ITEM_INT") == 5  # each taken once; the lost one again
    assert loop.seen["MISSION_ITEM_INT"] >= 6
    assert loop.now_s >= RETRY_S


def test_a_lost_download_item_is_asked_for_again() -> None:
    loop = Loop()
    assert loop.run(Upload(VEHICLE, items=square())).result.ok  # type: ignore[union-attr]
    loop.drop = {("MISSION_ITEM_INT", 3)}  # the vehicle's answer to our request for item 2
    loop.seen.clear()
    t0 = loop.now_s
    down = loop.run(Download(VEHICLE))
    assert down.result is not None and down.result.ok and len(down.items) == 5
    assert [it.seq for it in down.items] == [0, 1, 2, 3, 4]
    assert loop.now_s - t0 >= RETRY_S
    assert loop.seen["MISSION_REQUEST_INT"] == 6  # five items, one asked for twice


def test_a_refused_item_ends_the_upload_with_the_vehicles_reason() -> None:
    loop = Loop()
    assert loop.run(Upload(VEHICLE, items=square())).result.ok  # type: ignore[union-attr]
    bad = square()
    bad[3] = wp(3, 60.0, cmd=mav.MAV_CMD_DO_SET_SERVO)
    up = loop.run(Upload(VEHICLE, items=bad))
    assert up.result is not None and not up.result.ok
    assert up.result.result == mav.MAV_MISSION_UNSUPPORTED
    assert up.result.text.startswith("MAV_MISSION_UNSUPPORTED: item 3 (DO_SET_SERVO")
    assert up.done == 3  # items 0–2 taken, 3 refused
    assert len(loop.server.lists[pm.MISSION]) == 5  # the list in force: the old one
    assert loop.server.lists[pm.MISSION][3].command == mav.MAV_CMD_NAV_WAYPOINT


def test_a_vehicle_busy_with_another_upload_says_denied() -> None:
    loop = Loop()
    other = (250, 1)
    loop.server.handle(mav.MAVLink_mission_count_message(1, 1, 3, 0), other, "them", 0.0)
    up = loop.run(Upload(VEHICLE, items=square()))
    assert up.result is not None and up.result.result == mav.MAV_MISSION_DENIED
    assert "refused the 5-item mission" in up.result.text


def test_a_silent_vehicle_ends_the_transfer_after_the_retries() -> None:
    for t in (Upload(VEHICLE, items=square()), Download(VEHICLE), Clear(VEHICLE)):
        sent = t.start(0.0)
        now = 0.0
        for _ in range(MAX_STEPS):
            if t.finished:
                break
            now += 0.25  # exact in binary: the timeouts fall on steps
            sent += t.tick(now)
        assert t.result is not None and t.result.result == CANCELLED, t.label
        assert "no answer" in t.result.text
        kinds = [m.get_type() for m in sent]
        assert len(kinds) == 1 + RETRIES + 1 and kinds[-1] == "MISSION_ACK", (t.label, kinds)
        assert len(set(kinds[:-1])) == 1  # the first message, re-sent
        assert now == pytest.approx((RETRIES + 1) * RETRY_S)


def test_clear_and_an_empty_upload() -> None:
    loop = Loop()
    assert loop.run(Upload(VEHICLE, items=square())).result.ok  # type: ignore[union-attr]
    clear = loop.run(Clear(VEHICLE))
    assert clear.result is not None and clear.result.ok and loop.server.lists[pm.MISSION] == []
    assert loop.run(Upload(VEHICLE, items=square())).result.ok  # type: ignore[union-attr]
    empty = loop.run(Upload(VEHICLE, items=[]))
    assert empty.result is not None and empty.result.ok and loop.server.lists[pm.MISSION] == []
    down = loop.run(Download(VEHICLE))
    assert down.result is not None and down.result.ok and (down.done, down.total) == (0, 0)


def test_messages_for_another_system_or_list_are_not_taken() -> None:
    up = Upload(VEHICLE, items=square())
    up.start(0.0)
    veh = mav.MAVLink(None, 2, 1)  # another vehicle
    parse = mav.MAVLink(None)

    def heard(msg: object, sender: mav.MAVLink = veh) -> object:
        return parse.decode(bytearray(msg.pack(sender)))  # type: ignore[attr-defined]

    assert up.on_message(heard(mav.MAVLink_mission_request_int_message(255, 190, 0, 0)), 0.0) == []
    mine = mav.MAVLink(None, *VEHICLE)
    other_gcs = mav.MAVLink_mission_request_int_message(250, 1, 0, 0)
    assert up.on_message(heard(other_gcs, mine), 0.0) == []
    fence = mav.MAVLink_mission_request_int_message(255, 190, 0, pm.FENCE)
    assert up.on_message(heard(fence, mine), 0.0) == []
    ok = up.on_message(heard(mav.MAVLink_mission_request_int_message(255, 190, 0, 0), mine), 0.0)
    assert [m.get_type() for m in ok] == ["MISSION_ITEM_INT"]


def test_a_legacy_request_gets_a_float_item() -> None:
    up = Upload(VEHICLE, items=square())
    up.start(0.0)
    mine, parse = mav.MAVLink(None, *VEHICLE), mav.MAVLink(None)
    ask = parse.decode(bytearray(mav.MAVLink_mission_request_message(255, 190, 2, 0).pack(mine)))
    (item,) = up.on_message(ask, 0.0)
    assert item.get_type() == "MISSION_ITEM"  # type: ignore[attr-defined]
    assert item.x == pytest.approx((LAT + 40 * 90) * 1e-7)  # type: ignore[attr-defined]


def test_cancel_tells_the_vehicle() -> None:
    up = Upload(VEHICLE, items=square())
    up.start(0.0)
    (ack,) = up.cancel()
    assert ack.get_type() == "MISSION_ACK" and ack.type == CANCELLED  # type: ignore[attr-defined]
    assert up.finished and up.tick(100.0) == [] and up.cancel() == []
    assert ACCEPTED == 0
