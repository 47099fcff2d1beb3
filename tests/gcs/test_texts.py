"""Every refusal explained, every change confirmed where it was asked, and the small texts
(issue 11, sections 3 and 6): the fed app (no network, a frozen clock the test moves), fed the
vehicle's answers by hand, refreshed by hand — what the operator reads, line by line."""

from __future__ import annotations

import asyncio
from pathlib import Path

from pymavlink.dialects.v20 import all as m
from textual import events
from textual.widgets import Input, RichLog

from gcs.app import GcsApp
from gcs.flight_screen import FlightScreen
from gcs.picker import ModePicker
from protocol.names import QUADPILOT_UID_TAG
from tests.gcs.fed_app import NOW_S, _msg, fed_app, vehicle_messages
from tests.gcs.pilot_helpers import list_drawn, poll, wait_for

PREARM_BIT = 0x10000000
TAKEOFF = m.MAV_CMD_NAV_TAKEOFF
_seq = [100]


def feed(app: GcsApp, *msgs: m.MAVLink_message, dt_s: float = 0.0) -> None:
    """The vehicle's messages, as the link thread hands them on, ``dt_s`` apart."""
    for msg in msgs:
        app.link.clock.t_s += dt_s  # type: ignore[attr-defined]
        _seq[0] += 1
        app.link._on_message(_msg(msg, _seq[0]))


def later(app: GcsApp, dt_s: float) -> None:
    app.link.clock.t_s += dt_s  # type: ignore[attr-defined]


def text(severity: int, s: str) -> m.MAVLink_message:
    return m.MAVLink_statustext_message(severity, s.encode(), 0, 0)


def ack(command: int, result: int) -> m.MAVLink_message:
    return m.MAVLink_command_ack_message(command, result, 0, 0, 255, 190)


def message(app: GcsApp) -> str:
    app.refresh_view()
    return app._message.plain


def ready_text(app: GcsApp) -> str:
    app.refresh_view()
    return str(app.screen.query_one("#ready").render())


def disarmed_messages(prearm_ok: bool = False, attitude: bool = True) -> list:
    """A disarmed ArduCopter in STABILIZE that reports its pre-arm bit (set or clear)."""
    sensors = 0x0020FC2F | PREARM_BIT
    health = sensors if prearm_ok else sensors & ~PREARM_BIT
    msgs = [
        m.MAVLink_heartbeat_message(
            m.MAV_TYPE_QUADROTOR,
            m.MAV_AUTOPILOT_ARDUPILOTMEGA,
            m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            0,
            3,
            3,
        ),
        m.MAVLink_sys_status_message(sensors, sensors, health, 0, 12600, 0, 90, 0, 0, 0, 0, 0, 0),
        m.MAVLink_extended_sys_state_message(0, m.MAV_LANDED_STATE_ON_GROUND),
    ]
    if attitude:
        msgs.append(m.MAVLink_attitude_message(1000, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    return msgs


async def burst(pilot, app: GcsApp, typed: str) -> None:  # type: ignore[no-untyped-def]
    """Keys faster than the app handles them (one read of the terminal), then a pause."""
    names = {":": "colon", " ": "space", "\r": "enter", ".": "full_stop", "*": "asterisk"}
    for ch in typed:
        app._driver.send_message(events.Key(names.get(ch, ch), ch))  # type: ignore[union-attr]
    await pilot.pause(0.3)


def run(app: GcsApp, body, size: tuple[int, int] = (120, 40)) -> None:  # type: ignore[no-untyped-def]
    async def main() -> None:
        async with app.run_test(size=size) as pilot:
            await body(pilot)

    asyncio.run(main())


# ------------------------------------------------------------------ 3. refusals explained
def test_a_refusal_shows_the_vehicles_reason_sent_for_it_not_an_older_text() -> None:
    app = fed_app()  # its log already has "Battery low: 14.0 V" (a warning) at NOW_S

    async def body(pilot) -> None:  # type: ignore[no-untyped-def]
        later(app, 0.5)
        app.runner.run_line("takeoff 5")
        feed(app, text(4, "Takeoff: refused, mode ALT_HOLD is not GUIDED"), ack(TAKEOFF, 2),
             dt_s=0.05)  # fmt: skip
        assert message(app) == "takeoff: DENIED — Takeoff: refused, mode ALT_HOLD is not GUIDED"
        # no text for this one: the old warning is not its reason
        later(app, 0.5)
        app.runner.run_line("land")
        feed(app, ack(m.MAV_CMD_NAV_LAND, 4), dt_s=0.05)
        assert message(app) == "land: FAILED"
        # a reason that follows the ACK (within REASON_GRACE_S) completes the line
        feed(app, text(4, "Land: refused, not armed"), dt_s=0.3)
        assert message(app) == "land: FAILED — Land: refused, not armed"
        # arming: its PreArm:/Arm: text, though another warning came between
        later(app, 2.0)
        app.runner.run_line("arm")
        feed(app, text(2, "Arm: Accels inconsistent"), text(4, "EKF variance"),
             ack(m.MAV_CMD_COMPONENT_ARM_DISARM, 4), dt_s=0.02)  # fmt: skip
        assert message(app) == "arm: FAILED — Arm: Accels inconsistent"

    run(app, body)


def test_takeoff_outside_guided_on_ardupilot_says_switch_to_guided() -> None:
    app = fed_app()  # ArduCopter in ALT_HOLD: its FAILED comes with no text

    async def body(pilot) -> None:  # type: ignore[no-untyped-def]
        later(app, 3.0)
        app.runner.run_line("takeoff 5")
        feed(app, ack(TAKEOFF, m.MAV_RESULT_FAILED), dt_s=0.05)
        line = message(app)
        assert line.startswith("takeoff: FAILED — in ALT_HOLD: switch to GUIDED first"), line

    run(app, body)


def test_param_set_typed_on_the_flight_screen_gets_its_confirmation() -> None:
    app = fed_app()

    async def body(pilot) -> None:  # type: ignore[no-untyped-def]
        feed(app, m.MAVLink_param_value_message(b"ATC_RAT_RLL_P", 0.135, 9, 1, 0))
        app.runner.run_line("param set ATC_RAT_RLL_P 0.2")
        assert "waiting for the vehicle's echo" in message(app)
        feed(app, m.MAVLink_param_value_message(b"ATC_RAT_RLL_P", 0.2, 9, 1, 0), dt_s=0.1)
        assert isinstance(app.screen, FlightScreen)
        assert message(app) == "ATC_RAT_RLL_P = 0.2: CONFIRMED by the vehicle"
        app.runner.run_line("param set ATC_RAT_RLL_P 0.3")
        feed(app, m.MAVLink_param_value_message(b"ATC_RAT_RLL_P", 0.2, 9, 1, 0), dt_s=0.1)
        assert message(app) == "ATC_RAT_RLL_P → 0.3: REFUSED, the vehicle kept 0.2"

    run(app, body)


def test_push_and_wind_echo_the_values_applied() -> None:
    app = fed_app()

    async def body(pilot) -> None:  # type: ignore[no-untyped-def]
        app.runner.run_line("wind 5")
        feed(app, ack(31011, 0), dt_s=0.05)
        assert message(app) == "wind: ACCEPTED — 5 m/s from 0°, gusts 0 m/s"
        app.runner.run_line("push 2 1 0.3")
        feed(app, ack(31010, 0), dt_s=0.05)
        assert message(app) == ("push: ACCEPTED — roll torque 2 N·m, force 1 N east, for 0.3 s")

    run(app, body)


# ------------------------------------------------------------------ the ready panel
def test_not_ready_without_a_reason_asks_the_vehicle_and_lists_its_answer() -> None:
    app = fed_app(disarmed_messages())  # NOT READY, no reason heard (an auto-disarm's after)

    async def body(pilot) -> None:  # type: ignore[no-untyped-def]
        assert "asking" not in ready_text(app)  # who it is first (AUTOPILOT_VERSION, 2 s)
        assert app.link.pending_commands() == []
        later(app, 2.5)
        panel = ready_text(app)
        assert "NOT READY" in panel and "asking the vehicle why" in panel
        assert app.link.pending_commands() == ["pre-arm checks"]
        with app.link.lock:
            pc = app.link._pending[(1, m.MAV_CMD_RUN_PREARM_CHECKS)][0]
        assert pc.command == 401
        feed(app, text(2, "PreArm: Throttle too high"), ack(401, 0), dt_s=0.05)
        panel = ready_text(app)
        assert "• Throttle too high" in panel and "asking" not in panel
        assert message(app) != "pre-arm checks: ACCEPTED"  # the answer is the panel's
        # ArduCopter's arming-instant refusals are reasons too
        feed(app, text(2, "Arm: Accels inconsistent"), dt_s=0.05)
        assert "• Arm: Accels inconsistent" in ready_text(app)
        # the reasons fade (30 s): asked again, not more often than every 5 s
        later(app, 31.0)
        ready_text(app)
        assert app.link.pending_commands() == ["pre-arm checks"]
        feed(app, ack(401, m.MAV_RESULT_UNSUPPORTED), dt_s=0.05)
        assert "the vehicle gives no reason" in ready_text(app)
        later(app, 10.0)
        ready_text(app)
        assert app.link.pending_commands() == []  # not asked again

    run(app, body)


def test_ready_vehicle_is_not_asked_and_shows_ready() -> None:
    app = fed_app(disarmed_messages(prearm_ok=True))

    async def body(pilot) -> None:  # type: ignore[no-untyped-def]
        feed(app, text(2, "PreArm: Gyros not calibrated"))  # an old reason: it passes now
        panel = ready_text(app)
        assert "ready to arm" in panel and "Gyros" not in panel
        assert app.link.pending_commands() == []

    run(app, body)


def test_waiting_for_the_simulator_instead_of_unhealthy_sensors() -> None:
    sensors = 0x0020FC2F | PREARM_BIT
    msgs = disarmed_messages(attitude=False)
    msgs[1] = m.MAVLink_sys_status_message(sensors, sensors, 0, 0, 12600, 0, 90, 0, 0, 0, 0, 0, 0)
    ours = m.MAVLink_autopilot_version_message(0, 0, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0,
                                               QUADPILOT_UID_TAG << 16 | 1)  # fmt: skip
    app = fed_app([*msgs, ours])

    async def body(pilot) -> None:  # type: ignore[no-untyped-def]
        panel = ready_text(app)
        assert "waiting for the simulator" in panel and "unhealthy" not in panel, panel
        horizon = app.screen.query_one("#horizon")
        assert "WAITING FOR SIM" in str(horizon.render())
        assert app.link.pending_commands() == []  # nothing to ask a vehicle without sensors
        feed(app, m.MAVLink_attitude_message(2000, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
        panel = ready_text(app)
        assert "waiting" not in panel and "gyro unhealthy" in panel
        assert "NO ATTITUDE" not in str(horizon.render())
        feed(app, text(2, "Sim link lost: no HIL_SENSOR for 0.5 s"))
        assert "sim link lost: waiting for the simulator" in ready_text(app)
        feed(app, text(6, "Sim link back after 0.78 s: vehicle clock resumed"))
        assert "waiting" not in ready_text(app)

    run(app, body)


# ------------------------------------------------------------------ .parm errors, lists
def test_parm_load_reports_every_bad_line(tmp_path: Path) -> None:
    app = fed_app()
    path = tmp_path / "bad.parm"
    path.write_text("ATC_RAT_RLL_P 0.2\nA\nB x\nC\nD 1.2.3\nNOT_THERE 1\n")

    async def body(pilot) -> None:  # type: ignore[no-untyped-def]
        feed(app, m.MAVLink_param_value_message(b"ATC_RAT_RLL_P", 0.135, 9, 1, 0))
        seen = app.link.state.log_count
        app.runner.run_line(f"param load {path}")
        line = message(app)
        assert "1 changes sent; 5 problem(s)" in line and "(+4 more)" in line, line
        logged, _ = app.link.state.new_log_lines(seen)
        errors = [x.text for x in logged]
        assert len(errors) == 5, errors
        assert [e.split(":")[2] for e in errors[:4]] == ["2", "3", "4", "5"]
        assert "NOT_THERE" in errors[4]

    run(app, body, size=(80, 24))


def test_mode_alone_prints_the_list_and_typing_goes_on_on_the_command_line() -> None:
    app = fed_app()  # an ArduCopter quad without AVAILABLE_MODES: the table for its type

    async def body(pilot) -> None:  # type: ignore[no-untyped-def]
        # typed in one go, as the operator did: ":mode", enter, ":param diff", enter
        await burst(pilot, app, ":mode\r:param diff\r")
        assert isinstance(app.screen, FlightScreen)  # no list opened to swallow the rest
        assert "defaults" in message(app)  # :param diff ran
        assert app.link.pending_commands() == []  # and no mode was picked
        listed = " ".join(x.text for x in app.link.state.log)  # :mode's list, all of it
        assert "modes: STABILIZE ALT_HOLD ACRO LOITER POSHOLD GUIDED" in listed, listed
        assert "AUTOROTATE" not in listed  # no heli mode on a quad
        app.runner.run_line("mode")
        assert message(app).startswith("modes: STABILIZE") or "messages log" in message(app)
        await pilot.press("m")  # the pick list is m's
        assert isinstance(app.screen, ModePicker)
        ids = [o.id for o in app.screen.query_one("#picklist")._options]
        assert "AUTOROTATE" not in ids and "LOITER" in ids

    run(app, body)


def test_keys_typed_before_a_list_was_drawn_do_not_pick() -> None:
    app = fed_app()

    async def body(pilot) -> None:  # type: ignore[no-untyped-def]
        driver = app._driver
        assert driver is not None
        for key, char in (("m", "m"), ("up", None), ("enter", "\r")):  # one burst, as typed
            driver.send_message(events.Key(key, char))
        await wait_for(pilot, lambda: list_drawn(app), 2.0, "the list drawn")
        assert isinstance(app.screen, ModePicker)
        assert app.link.pending_commands() == []  # the enter did not pick
        await pilot.press("up", "enter")  # seen open: keys pick
        await poll(pilot, lambda: app.link.pending_commands() == ["mode STABILIZE"], 2.0)
        assert app.link.pending_commands() == ["mode STABILIZE"]

    run(app, body)


def test_param_show_lists_every_match_in_the_pageable_log() -> None:
    app = fed_app()
    names = [f"ATC_RAT_RLL_{s}" for s in ("D", "FF", "FLTD", "FLTE", "FLTT", "I", "IMAX", "P",
                                          "SMAX", "PDMX", "D_FF", "NTF", "NEF")]  # fmt: skip

    async def body(pilot) -> None:  # type: ignore[no-untyped-def]
        for i, n in enumerate(names):
            feed(app, m.MAVLink_param_value_message(n.encode(), 0.1 * i, 9, len(names), i))
        log = app.screen.query_one(RichLog)
        for i in range(40):  # a log longer than its panel, shown at its end
            app.note(f"filler {i}")
        app.refresh_view()
        await pilot.pause(0.2)
        end_y = log.max_scroll_y
        assert end_y > 0 and log.scroll_y == end_y
        seen = app.link.state.log_count
        app.runner.run_line("param show ATC_RAT_RLL*")
        line = message(app)
        assert line.startswith("13 match ATC_RAT_RLL*"), line
        logged, _ = app.link.state.new_log_lines(seen)
        assert sorted(x.text.split(" = ")[0] for x in logged) == sorted(names)
        await pilot.pause(0.2)
        # 13 lines do not fit the panel: it shows the first of them, PgDn the rest
        first_y = end_y + log.scrollable_content_region.height  # the line after the fillers
        assert log.scroll_y == first_y and not log.auto_scroll, (log.scroll_y, first_y)
        assert "ATC_RAT_RLL_D = 0" in str(log.lines[int(log.scroll_y)].text)
        await pilot.press("pageup")
        assert log.scroll_y < first_y and not log.auto_scroll
        for _ in range(10):
            await pilot.press("pagedown")
        assert log.scroll_y == log.max_scroll_y and log.auto_scroll  # follows new lines again

    run(app, body, size=(120, 30))


# ------------------------------------------------------------------ the parameter screen
def test_param_edit_field_is_labelled_takes_typed_keys_at_once_and_refuses_empty() -> None:
    app = fed_app()

    async def body(pilot) -> None:  # type: ignore[no-untyped-def]
        feed(app, m.MAVLink_param_value_message(b"ATC_RAT_RLL_P", 0.135, 9, 1, 0))
        await pilot.press("p")
        await pilot.pause(0.3)
        screen = app.screen
        box = screen.query_one("#pedit", Input)
        driver = app._driver
        assert driver is not None

        async def burst(*keys: tuple[str, str | None]) -> None:
            for key, char in keys:  # faster than the screen: one read of the terminal
                driver.send_message(events.Key(key, char))
            await pilot.pause(0.3)

        await burst(("enter", "\r"), ("ctrl+u", None), ("enter", "\r"))
        assert "set ATC_RAT_RLL_P =" in str(screen.query_one("#peditlabel").render())
        assert "no value typed — nothing sent" in app._message.plain
        assert app.params.last_change() is None and not box.has_class("open")
        # the fast Backspace…4 Enter over the proposed 0.135: 4 is sent, not ''
        await burst(("enter", "\r"), *([("backspace", None)] * 5), ("4", "4"), ("enter", "\r"))
        ch = app.params.last_change()
        assert ch is not None and ch.requested == 4.0, (app._message.plain, box.value)
        assert app.link.pending_commands() == []  # '4' was not the mode key
        # C-u and a name right after the save key: all in the box
        await burst(("s", "s"), ("ctrl+u", None), *((c, c) for c in "saved.parm"))
        assert box.value == "saved.parm" and box.has_focus
        assert "save file:" in str(screen.query_one("#peditlabel").render())

    run(app, body)


def test_refetch_header_counts_this_download() -> None:
    from gcs.params_screen import count_text
    from protocol.ground.param_client import ParamClient

    client = ParamClient()
    for i in range(20):
        client.on_param_value(f"P{i}", 1.0, 9, 20, i, NOW_S)
    assert count_text(client) == "20/20 parameters"
    client.start_download(NOW_S)
    client.on_param_value("P0", 1.0, 9, 20, 0, NOW_S)
    assert count_text(client) == "1/20 received · 20 known"


def test_link_says_the_url_once_and_sticks_help_names_what_is_sent() -> None:
    app = fed_app()
    app.link.status = app.link.url  # what the link thread sets on a udpout/tcp link

    async def body(pilot) -> None:  # type: ignore[no-untyped-def]
        app.runner.run_line("link")
        assert message(app) == f"link {app.link.url}"
        app.runner.run_line("help sticks")
        assert "RC_CHANNELS_OVERRIDE" in message(app)

    run(app, body)


def test_fed_vehicle_is_armed_and_ready_panel_says_armed() -> None:
    app = fed_app(vehicle_messages())

    async def body(pilot) -> None:  # type: ignore[no-untyped-def]
        assert ready_text(app).startswith("armed")
        assert app.link.pending_commands() == []

    run(app, body)


# ------------------------------------------------------------------ against an ArduCopter
def test_against_an_arducopter_like_vehicle(make_vehicle, make_app) -> None:  # type: ignore[no-untyped-def]
    """Over real UDP, a test vehicle that behaves as ArduCopter: no AVAILABLE_MODES, an
    arming-instant ``Arm:`` refusal, RUN_PREARM_CHECKS, NAV_TAKEOFF FAILED outside GUIDED."""

    async def main() -> None:
        app = make_app()
        async with app.run_test(size=(120, 40)) as pilot:
            veh = make_vehicle("ardupilot", arm_after_s=None, refusal="Arm: Accels inconsistent")

            def panel() -> str:
                return str(app.screen.query_one("#ready").render())

            # NOT READY with no text heard: the GCS asks, the vehicle's answer is listed
            await wait_for(pilot, lambda: "Arm: Accels inconsistent" in panel(), 10.0,
                           "the Arm: reason in the panel")  # fmt: skip
            assert "NOT READY" in panel()
            assert veh.commands_of(m.MAV_CMD_RUN_PREARM_CHECKS)
            await pilot.press("A")
            await wait_for(pilot, lambda: app._message.plain.startswith("arm: FAILED"), 5.0,
                           "arm refused")  # fmt: skip
            assert app._message.plain == "arm: FAILED — Arm: Accels inconsistent"
            app.runner.run_line("takeoff 5")
            await wait_for(pilot, lambda: app._message.plain.startswith("takeoff: FAILED"), 5.0,
                           "takeoff refused")  # fmt: skip
            assert "in STABILIZE: switch to GUIDED first" in app._message.plain
            names = [e.name for e in app.mode_entries()]
            assert "LOITER" in names and "AUTOROTATE" not in names
            app.runner.run_line("mode AUTOROTATE")
            assert app._message.plain.startswith("unknown mode AUTOROTATE")
            assert veh.commands_of(m.MAV_CMD_DO_SET_MODE) == []

    asyncio.run(main())
