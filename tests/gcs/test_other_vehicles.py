"""The GCS against vehicles that are not ours (:mod:`tests.gcs.vehicles`: ArduPilot, PX4 and a
generic old autopilot over real loopback UDP), driven with Textual's Pilot like an operator.

Each test starts the app (``udpin``), then its vehicle(s) (``udpout``, as ArduPilot SITL
connects); fixtures stop every vehicle thread and the GCS link even when a test fails, every
wait is bounded, and every test ends with the .tlog the GCS recorded being checked."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import all as mav
from textual import events
from textual.pilot import Pilot
from textual.widgets import Input, Static

from gcs.confirm import ConfirmScreen
from gcs.picker import VehiclePicker
from protocol.ground.mode_tables import assign_keys, find_mode, table_for
from protocol.ground.param_client import CONFIRMED, REFUSED
from protocol.ground.state import VehicleView
from tests.gcs.pilot_helpers import open_list, poll, run, settle, wait_for
from tests.gcs.vehicles import PREARM_TEXT, TestVehicle, f32

SIZE = (80, 24)
ARM = mav.MAV_CMD_COMPONENT_ARM_DISARM
SET_MODE = mav.MAV_CMD_DO_SET_MODE
INTERVAL = mav.MAV_CMD_SET_MESSAGE_INTERVAL
RELEASE = (0, 0, 0, 0, 65535, 65535, 65535, 65535)
AUTOPILOT = {
    "ardupilot": (mav.MAV_AUTOPILOT_ARDUPILOTMEGA, "ArduPilot", "STABILIZE"),
    "px4": (mav.MAV_AUTOPILOT_PX4, "PX4", "Position"),
    "generic": (mav.MAV_AUTOPILOT_GENERIC, "generic", "STABILIZE"),  # from the base_mode flags
}
MakeVehicle = Callable[..., TestVehicle]
MakeApp = Callable[[], Any]


def view(app: Any, sysid: int | None = None) -> VehicleView | None:
    with app.link.lock:
        state = app.link.state
        return state.vehicle if sysid is None else state.vehicles.get(sysid)


def shown(app: Any, selector: str) -> str:
    """The text one widget of the current screen shows (a Static, or a panel with ``text``)."""
    node = app.screen.query_one(selector)
    if isinstance(node, Static):
        content: object = node.content
    else:
        content = getattr(node, "text", None)
        if content is None:
            content = node.render()
    return getattr(content, "plain", str(content))


def message(app: Any) -> str:
    return app._message.plain


async def seen(pilot: Pilot[Any], app: Any, sysid: int = 1) -> VehicleView:
    await wait_for(pilot, lambda: view(app, sysid) is not None, 5.0, f"vehicle {sysid} heard")
    v = view(app, sysid)
    assert v is not None
    return v


async def type_command(pilot: Pilot[Any], app: Any, line: str, paste: bool = False) -> None:
    """Open the ':' line, type ``line`` key by key (a key costs the Pilot ~0.1 s: ``paste``
    pastes it instead), submit it."""
    await pilot.press("colon")
    box = app.screen.query_one("#cmdline", Input)
    await wait_for(pilot, lambda: box.has_focus and box.has_class("open"), 2.0, ": line open")
    if paste:
        box.post_message(events.Paste(line))
        await wait_for(pilot, lambda: box.value == line, 2.0, "pasted")
    else:
        await pilot.press(*("space" if ch == " " else ch for ch in line))
    assert box.value == line
    await pilot.press("enter")
    await wait_for(pilot, lambda: not box.has_class("open"), 2.0, ": line closed")


def assert_tlog(tmp_path: Path) -> None:
    logs = list((tmp_path / "logs").glob("*/*.tlog"))
    assert len(logs) == 1, logs
    assert logs[0].stat().st_size > 0, f"{logs[0]} is empty"


# --------------------------------------------------------------------------- identity, streams


@pytest.mark.parametrize("identity", ["ardupilot", "px4", "generic"])
def test_sees_vehicle_asks_streams_and_names_mode(
    identity: str, make_vehicle: MakeVehicle, make_app: MakeApp, tmp_path: Path
) -> None:
    autopilot, ap_name, mode = AUTOPILOT[identity]

    async def body() -> None:
        app = make_app()
        async with app.run_test(size=SIZE) as pilot:
            veh = make_vehicle(identity, arm_after_s=0.0)
            v = await seen(pilot, app)
            assert (v.autopilot, v.mav_type) == (autopilot, mav.MAV_TYPE_QUADROTOR)
            await wait_for(pilot, lambda: ap_name in shown(app, "#link"), 3.0, "link line")
            # the streams the screens need were asked for, the way this vehicle understands
            if identity == "generic":
                await wait_for(pilot, lambda: veh.count("REQUEST_DATA_STREAM") >= 1, 5.0,
                               "REQUEST_DATA_STREAM fallback")  # fmt: skip
                asked = veh.last_of("REQUEST_DATA_STREAM")
                assert asked.target_system == veh.sysid
            else:
                await wait_for(pilot, lambda: len(veh.commands_of(INTERVAL)) >= 5, 3.0,
                               "SET_MESSAGE_INTERVAL")  # fmt: skip
                asked_us = {int(p[0]): p[1] for p in veh.commands_of(INTERVAL)}
                assert asked_us[mav.MAVLINK_MSG_ID_ATTITUDE] == pytest.approx(50_000)
                assert mav.MAVLINK_MSG_ID_SYS_STATUS in asked_us
                assert mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT in asked_us
            # the vehicle streams what it was asked, and the values reach the state
            await wait_for(pilot, lambda: abs(v.roll_deg - 5.7296) < 0.01, 5.0, "ATTITUDE")
            assert v.pitch_deg == pytest.approx(-2.8648, abs=0.01)
            await wait_for(pilot, lambda: v.battery_v == pytest.approx(12.3), 5.0, "battery")
            await wait_for(pilot, lambda: v.alt_m == pytest.approx(0.0), 5.0, "position")
            with veh.lock:
                att_s = veh.intervals.get(mav.MAVLINK_MSG_ID_ATTITUDE)
            assert att_s == pytest.approx(0.05), "ATTITUDE not streamed at 20 Hz"
            # the mode shown
            assert v.mode_name == mode
            await wait_for(pilot, lambda: mode in shown(app, "#flight"), 3.0, "mode on screen")
            if identity != "generic":  # refused streams only fall back; accepted ones do not
                # a duration: nothing re-requested over the first 2 s (asserted as absent)
                await settle(pilot, max(0.0, 2.0 - veh.uptime_s()))
                assert veh.count("REQUEST_DATA_STREAM") == 0
            await pilot.press("q")
        assert_tlog(tmp_path)

    run(body)


def test_silent_vehicle_gets_the_legacy_streams(
    make_vehicle: MakeVehicle, make_app: MakeApp, tmp_path: Path
) -> None:
    """SET_MESSAGE_INTERVAL never answered: REQUEST_DATA_STREAM after STREAM_ANSWER_S."""

    async def body() -> None:
        app = make_app()
        async with app.run_test(size=SIZE) as pilot:
            veh = make_vehicle("generic", arm_after_s=0.0, answer_intervals=False)
            v = await seen(pilot, app)
            await wait_for(pilot, lambda: veh.count("REQUEST_DATA_STREAM") >= 1, 15.0,
                           "REQUEST_DATA_STREAM after no answer")  # fmt: skip
            with veh.lock:  # a load delays the fallback, never brings it forward
                gap_s = veh.first_at["REQUEST_DATA_STREAM"] - veh.first_at[f"COMMAND_LONG {INTERVAL}"]
            assert gap_s > 1.0, "fell back before the answer could come"
            assert len(veh.commands_of(INTERVAL)) >= 5
            await wait_for(pilot, lambda: abs(v.roll_deg - 5.7296) < 0.01, 3.0, "ATTITUDE")
        assert_tlog(tmp_path)

    run(body)


def test_generic_without_params_does_not_hang(
    make_vehicle: MakeVehicle, make_app: MakeApp, tmp_path: Path
) -> None:
    """A vehicle that never answers PARAM_REQUEST_LIST: a bounded number of retries, then the
    download gives up, and the UI answers all along (no mode table: clear messages)."""

    async def body() -> None:
        app = make_app()
        async with app.run_test(size=SIZE) as pilot:
            veh = make_vehicle("generic", arm_after_s=0.0)
            await seen(pilot, app)
            await pilot.press("m")
            assert message(app) == "this vehicle offers no mode list"
            await pilot.press("1")
            assert message(app) == "no mode on key 1"
            await type_command(pilot, app, "mode LOITER")
            assert message(app).startswith("unknown mode LOITER")
            await wait_for(pilot, lambda: app.params.stalled, 10.0, "parameter download given up")
            assert len(app.params) == 0
            assert 1 <= veh.count("PARAM_REQUEST_LIST") <= 4
            assert veh.commands_of(SET_MODE) == []
            await pilot.press("A")  # still flies: a command goes out and is answered
            await wait_for(pilot, lambda: veh.armed, 3.0, "armed")
        assert_tlog(tmp_path)

    run(body)


# --------------------------------------------------------------------------- arming


@pytest.mark.parametrize("identity", ["ardupilot", "px4", "generic"])
def test_arm_refused_until_the_vehicle_is_ready(
    identity: str, make_vehicle: MakeVehicle, make_app: MakeApp, tmp_path: Path
) -> None:
    async def body() -> None:
        app = make_app()
        async with app.run_test(size=SIZE) as pilot:
            veh = make_vehicle(identity, arm_after_s=None)  # ready when the test says so
            v = await seen(pilot, app)
            await pilot.press("A")
            await wait_for(pilot, lambda: PREARM_TEXT in message(app), 3.0, "arm refusal")
            assert message(app).startswith("arm: ")
            assert "ACCEPTED" not in message(app)
            assert not veh.armed and not v.armed
            await wait_for(pilot, lambda: PREARM_TEXT in shown(app, "#message"), 2.0)
            await wait_for(pilot, lambda: "Gyros not calibrated" in shown(app, "#ready"), 2.0,
                           "why-not-ready panel")  # fmt: skip
            veh.make_ready()
            await pilot.press("A")
            await wait_for(pilot, lambda: veh.armed and v.armed, 3.0, "armed")
            await wait_for(pilot, lambda: message(app) == "arm: ACCEPTED", 2.0, "arm accepted")
            assert len(veh.commands_of(ARM)) == 2  # answered at once: no retries
        assert_tlog(tmp_path)

    run(body)


# --------------------------------------------------------------------------- modes

MODE_CASES = [
    # identity, mode by key, params the vehicle gets, mode by ":mode", params it gets
    ("ardupilot", "ALT_HOLD", (1.0, 2.0), "LOITER", (1.0, 5.0)),
    ("px4", "Hold", (1.0, 4.0, 3.0), "Mission", (1.0, 4.0, 4.0)),
]


@pytest.mark.parametrize(("identity", "key_mode", "key_params", "cmd_mode", "cmd_params"),
                         MODE_CASES)  # fmt: skip
def test_mode_change_by_key_and_command_line(
    identity: str,
    key_mode: str,
    key_params: tuple[float, ...],
    cmd_mode: str,
    cmd_params: tuple[float, ...],
    make_vehicle: MakeVehicle,
    make_app: MakeApp,
    tmp_path: Path,
) -> None:
    autopilot = AUTOPILOT[identity][0]
    entry = find_mode(assign_keys(table_for(autopilot, mav.MAV_TYPE_QUADROTOR)), key_mode)
    assert entry is not None and entry.key is not None

    async def body() -> None:
        app = make_app()
        async with app.run_test(size=SIZE) as pilot:
            veh = make_vehicle(identity, arm_after_s=0.0)
            v = await seen(pilot, app)
            await pilot.press(entry.key)
            await wait_for(pilot, lambda: v.mode_name == key_mode, 3.0, f"mode {key_mode}")
            sent = veh.commands_of(SET_MODE)
            assert [p[: len(key_params)] for p in sent] == [key_params]
            await wait_for(pilot, lambda: message(app) == f"mode {key_mode}: ACCEPTED", 2.0)
            await type_command(pilot, app, f"mode {cmd_mode}")
            await wait_for(pilot, lambda: v.mode_name == cmd_mode, 3.0, f"mode {cmd_mode}")
            assert veh.commands_of(SET_MODE)[-1][: len(cmd_params)] == cmd_params
            assert veh.mode_name == cmd_mode
            if identity == "ardupilot":  # a mode the GCS knows but this vehicle does not
                await type_command(pilot, app, "mode FLIP", paste=True)
                await wait_for(pilot, lambda: message(app) == "mode FLIP: DENIED", 3.0)
                assert v.mode_name == cmd_mode
        assert_tlog(tmp_path)

    run(body)


# --------------------------------------------------------------------------- sticks


@pytest.mark.parametrize("identity", ["ardupilot", "px4", "generic"])
def test_keyboard_sticks_reach_the_vehicle(
    identity: str, make_vehicle: MakeVehicle, make_app: MakeApp, tmp_path: Path
) -> None:
    async def body() -> None:
        app = make_app()
        async with app.run_test(size=SIZE) as pilot:
            veh = make_vehicle(identity, arm_after_s=0.0)
            await seen(pilot, app)
            n0 = veh.stick_count()
            await pilot.press("w", "left", "d")
            # streamed, not sent once: ~1 s of the 25 Hz stream (how fast is the bench's)
            await wait_for(pilot, lambda: veh.stick_count() >= n0 + 25, 15.0, "25 stick messages")
            if identity == "ardupilot":
                with veh.lock:
                    hist = list(veh.rc_history)
                assert veh.count("MANUAL_CONTROL") == 0
                assert hist[-1][2] == 1050  # throttle one step up, kept
                assert any(h[0] == 1250 for h in hist), "roll left never sent"
                assert any(h[3] == 1750 for h in hist), "yaw right never sent"
                assert all(h[4:] == (65535,) * 4 for h in hist)  # 5–8 left alone
                await pilot.press("x")
                await wait_for(pilot, lambda: veh.rc_history[-1] == RELEASE, 2.0, "release")
            else:
                # PX4 in Position: the throttle a climb rate that springs back to mid (hold);
                # the generic vehicle's mode is unknown: a manual throttle, one step up, kept
                z = 500 if identity == "px4" else 50
                await wait_for(pilot, lambda: veh.last_of("MANUAL_CONTROL").z == z, 5.0,
                               f"throttle z {z}")  # fmt: skip
                assert veh.last_of("MANUAL_CONTROL").target == veh.sysid
                if identity == "px4":
                    with veh.lock:
                        assert any(z == 800 for _, _, z, _ in veh.mc_history), "no climb"
                with veh.lock:
                    assert any(y == -500 for _, y, _, _ in veh.mc_history), "no roll left"
                    assert any(r == 500 for _, _, _, r in veh.mc_history), "no yaw right"
                assert veh.count("RC_CHANNELS_OVERRIDE") == 0
                await pilot.press("x")
                await settle(pilot, 0.3)  # durations: no MANUAL_CONTROL over 0.5 s after
                n = veh.count("MANUAL_CONTROL")
                await settle(pilot, 0.5)
                assert veh.count("MANUAL_CONTROL") == n, "MANUAL_CONTROL still sent"
            assert "released" in message(app)
        assert_tlog(tmp_path)

    run(body)


@pytest.mark.parametrize("identity", ["ardupilot", "px4"])
def test_pitch_keys_reach_the_vehicle(
    identity: str, make_vehicle: MakeVehicle, make_app: MakeApp, tmp_path: Path
) -> None:
    async def body() -> None:
        app = make_app()
        async with app.run_test(size=SIZE) as pilot:
            veh = make_vehicle(identity, arm_after_s=0.0)
            await seen(pilot, app)
            await pilot.press("up")

            def sent(ap_pitch_us: int, mc_x: int) -> bool:
                with veh.lock:
                    if identity == "ardupilot":
                        return any(h[1] == ap_pitch_us for h in veh.rc_history)
                    return any(x == mc_x for x, _, _, _ in veh.mc_history)

            await poll(pilot, lambda: sent(1250, 500), 2.0)  # bounded; asserted below
            with veh.lock:
                if identity == "ardupilot":  # forward: nose down, pitch channel low
                    assert any(h[1] == 1250 for h in veh.rc_history), "pitch never sent"
                else:  # MANUAL_CONTROL x: forward positive
                    assert any(x == 500 for x, _, _, _ in veh.mc_history), "pitch never sent"
            await pilot.press("down")
            await poll(pilot, lambda: sent(1750, -500), 2.0)
            with veh.lock:
                if identity == "ardupilot":
                    assert any(h[1] == 1750 for h in veh.rc_history), "pitch back never sent"
                else:
                    assert any(x == -500 for x, _, _, _ in veh.mc_history), "pitch back"
        assert_tlog(tmp_path)

    run(body)


def test_quit_releases_active_sticks(
    make_vehicle: MakeVehicle, make_app: MakeApp, tmp_path: Path
) -> None:
    holder: dict[str, TestVehicle] = {}

    async def body() -> None:
        app = make_app()
        async with app.run_test(size=SIZE) as pilot:
            veh = holder["v"] = make_vehicle("ardupilot", arm_after_s=0.0)
            await seen(pilot, app)
            await pilot.press("w", "w")
            await wait_for(pilot, lambda: veh.rc_history and veh.rc_history[-1][2] == 1100, 2.0)
            await pilot.press("q")
        assert not app.link._thread.is_alive()

    run(body)
    veh = holder["v"]
    deadline = time.monotonic() + 2.0
    while veh.rc_history[-1] != RELEASE and time.monotonic() < deadline:
        time.sleep(0.02)
    assert veh.rc_history[-1] == RELEASE, "no release sent on quit"
    assert_tlog(tmp_path)


# --------------------------------------------------------------------------- parameters


@pytest.mark.parametrize(("identity", "name", "before", "good", "bad"), [
    ("ardupilot", "ATC_RAT_RLL_P", 0.135, 0.2, 5.0),
    ("px4", "MC_ROLLRATE_P", 0.15, 0.2, 5.0),
])  # fmt: skip
def test_params_download_set_and_refusal(
    identity: str,
    name: str,
    before: float,
    good: float,
    bad: float,
    make_vehicle: MakeVehicle,
    make_app: MakeApp,
    tmp_path: Path,
) -> None:
    async def body() -> None:
        app = make_app()
        async with app.run_test(size=SIZE) as pilot:
            veh = make_vehicle(identity, arm_after_s=0.0)
            await seen(pilot, app)
            await wait_for(pilot, lambda: app.params.complete, 5.0, "parameter download")
            assert len(app.params) == len(veh.params)
            info = app.params.get(name)
            assert info is not None and info.value == pytest.approx(before)
            await type_command(pilot, app, f"param set {name} {good:g}")
            ch = app.params.last_change()
            assert ch is not None and ch.name == name
            await wait_for(pilot, lambda: ch.state is CONFIRMED, 3.0, "set confirmed")
            assert veh.param_value(name) == f32(good)
            assert app.params.get(name).value == pytest.approx(good)
            await type_command(pilot, app, f"param set {name} {bad:g}", paste=True)
            ch2 = app.params.last_change()
            assert ch2 is not None and ch2 is not ch
            await wait_for(pilot, lambda: ch2.state is REFUSED, 3.0, "set refused")
            assert ch2.reported == pytest.approx(good)
            assert veh.param_value(name) == f32(good)
            assert app.params.get(name).value == pytest.approx(good)
        assert_tlog(tmp_path)

    run(body)


# --------------------------------------------------------------------------- disarm in the air


@pytest.mark.parametrize("identity", ["ardupilot", "px4"])
def test_disarm_in_the_air_asks_first(
    identity: str, make_vehicle: MakeVehicle, make_app: MakeApp, tmp_path: Path
) -> None:
    async def body() -> None:
        app = make_app()
        async with app.run_test(size=SIZE) as pilot:
            veh = make_vehicle(identity, arm_after_s=0.0)
            v = await seen(pilot, app)
            await pilot.press("A")
            await wait_for(pilot, lambda: v.armed, 3.0, "armed")
            veh.landed_state = mav.MAV_LANDED_STATE_IN_AIR
            await wait_for(pilot, lambda: v.in_air, 3.0, "EXTENDED_SYS_STATE in air")
            await pilot.press("D")
            await wait_for(pilot, lambda: isinstance(app.screen, ConfirmScreen), 2.0, "confirm")
            await pilot.press("n")
            await wait_for(pilot, lambda: not isinstance(app.screen, ConfirmScreen), 2.0)
            await settle(pilot, 0.3)  # a duration: no disarm is sent meanwhile
            assert [p[0] for p in veh.commands_of(ARM)] == [1.0], "disarm sent anyway"
            assert veh.armed and v.armed
            assert message(app) == "disarm cancelled"
            await pilot.press("D")
            await wait_for(pilot, lambda: isinstance(app.screen, ConfirmScreen), 2.0, "confirm")
            await pilot.press("y")
            await wait_for(pilot, lambda: not veh.armed and not v.armed, 3.0, "disarmed")
            assert [p[0] for p in veh.commands_of(ARM)] == [1.0, 0.0]
        assert_tlog(tmp_path)

    run(body)


# --------------------------------------------------------------------------- two vehicles


def test_two_vehicles_on_one_port_and_the_picker(
    make_vehicle: MakeVehicle, make_app: MakeApp, tmp_path: Path
) -> None:
    async def body() -> None:
        app = make_app()
        async with app.run_test(size=SIZE) as pilot:
            first = make_vehicle("ardupilot", sysid=1, arm_after_s=0.0)
            await seen(pilot, app, 1)
            second = make_vehicle("px4", sysid=2, arm_after_s=0.0)
            await seen(pilot, app, 2)
            with app.link.lock:
                assert sorted(app.link.state.vehicles) == [1, 2]
                assert app.link.state.selected == 1
            await wait_for(pilot, lambda: "2 vehicles" in shown(app, "#link"), 2.0, "count")
            await open_list(pilot, "v")  # the picker lists both, the current one (#1) highlighted
            assert isinstance(app.screen, VehiclePicker)
            await pilot.press("down", "enter")
            assert app.link.state.selected == 2
            assert message(app) == "vehicle 2"
            await wait_for(pilot, lambda: "PX4" in shown(app, "#link"), 2.0, "PX4 shown")
            await open_list(pilot, "v")
            await pilot.press("up", "enter")  # the current one is highlighted
            assert app.link.state.selected == 1
            await wait_for(pilot, lambda: "ArduPilot" in shown(app, "#link"), 2.0, "AP shown")
            await open_list(pilot, "v")
            await pilot.press("escape")  # escape keeps the current one
            assert app.link.state.selected == 1 and not isinstance(app.screen, VehiclePicker)
            await open_list(pilot, "v")
            await pilot.press("down", "enter")  # commands go to the selected vehicle only
            await pilot.press("A")
            await wait_for(pilot, lambda: second.armed, 3.0, "vehicle 2 armed")
            await settle(pilot, 0.2)
            assert not first.armed and first.commands_of(ARM) == []
            assert first.ignored > 0  # it heard the command, addressed to system 2
        assert_tlog(tmp_path)

    run(body)


# --------------------------------------------------------------------------- a long session


def test_results_still_shown_after_fifty_commands(
    make_vehicle: MakeVehicle, make_app: MakeApp, tmp_path: Path
) -> None:
    """More command results than the link keeps (50): the newest is still shown."""

    async def body() -> None:
        app = make_app()
        async with app.run_test(size=SIZE) as pilot:
            veh = make_vehicle("ardupilot", arm_after_s=0.0)
            await seen(pilot, app)
            entries = assign_keys(table_for(mav.MAV_AUTOPILOT_ARDUPILOTMEGA, 2))
            loiter, stabilize = find_mode(entries, "LOITER"), find_mode(entries, "STABILIZE")
            assert loiter is not None and stabilize is not None
            for i in range(52):  # one at a time, each answered (a long session's worth)
                app.runner.set_mode(loiter if i % 2 else stabilize)
                await wait_for(pilot, lambda: not app.link.pending_commands(), 2.0, "ACK")
            assert len(veh.commands_of(SET_MODE)) == 52
            await settle(pilot, 0.3)
            alt_hold = find_mode(entries, "ALT_HOLD")
            assert alt_hold is not None and alt_hold.key is not None
            await pilot.press(alt_hold.key)
            await wait_for(pilot, lambda: veh.mode_name == "ALT_HOLD", 2.0, "ALT_HOLD")
            await wait_for(pilot, lambda: message(app) == "mode ALT_HOLD: ACCEPTED", 2.0,
                           "the 53rd result shown")  # fmt: skip
        assert_tlog(tmp_path)

    run(body)
