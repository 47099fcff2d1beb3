"""The keyboard sticks in the app (the app fed by hand, frozen clock, no network): the throttle
model shown and followed from the vehicle's mode, the landed auto-disarm countdown, and the
questions `x` and `q` ask in the air — saying who flies the vehicle then."""

from __future__ import annotations

import asyncio

from pymavlink.dialects.v20 import all as m

from gcs.confirm import ConfirmScreen
from gcs.widgets.sticks import Sticks
from protocol.names import QUADPILOT_UID_TAG
from tests.gcs.fed_app import fed_app, vehicle_messages
from tests.gcs.pilot_helpers import wait_for

RC_RECEIVER = 0x10000
SENSORS = 0x1220FC2F  # the fed vehicle's SYS_STATUS bits (no RC receiver among them)
QUADPILOT_UID = (QUADPILOT_UID_TAG << 16) + 1


def _messages(landed: bool = False, mode: int = 2, rc: bool = False, ours: bool = False) -> list:
    """The fed vehicle (armed, ALT_HOLD, flying) changed: on the ground, another mode, an RC
    receiver heard (SYS_STATUS bit, RC_CHANNELS), quadpilot's AUTOPILOT_VERSION."""
    out = []
    for msg in vehicle_messages():
        t = msg.get_type()
        if t == "HEARTBEAT":
            msg.custom_mode = mode
        elif t == "EXTENDED_SYS_STATE" and landed:
            msg = m.MAVLink_extended_sys_state_message(0, m.MAV_LANDED_STATE_ON_GROUND)
        elif t == "SYS_STATUS" and rc:
            bits = SENSORS | RC_RECEIVER
            msg.onboard_control_sensors_present = msg.onboard_control_sensors_health = bits
        out.append(msg)
    if rc:
        out.append(m.MAVLink_rc_channels_message(0, 5, 1500, 1500, 1000, 1500, 1000, *[0] * 13,
                                                 255))  # fmt: skip
    if ours:
        out.append(m.MAVLink_autopilot_version_message(
            0, 0, 0, 0, 0, b"\0" * 8, b"\0" * 8, b"\0" * 8, 0, 0, QUADPILOT_UID))  # fmt: skip
    return out


def _run(app, body) -> None:  # type: ignore[no-untyped-def]
    async def main() -> None:
        async with app.run_test(size=(80, 24)) as pilot:
            await pilot.pause(0.15)  # a few ticks of the stick timer
            await body(pilot)

    asyncio.run(main())


def test_the_sticks_panel_shows_the_model_and_on_the_ground_x_and_q_ask_nothing() -> None:
    for mode, label, throttle in ((2, "climb-rate", 0.5), (0, "manual", 0.0)):
        app = fed_app(_messages(landed=True, mode=mode))

        async def body(pilot, app=app, label=label, throttle=throttle) -> None:  # type: ignore[no-untyped-def]
            await pilot.press("s")  # take the sticks: at idle for the mode
            now = app.link.clock()
            assert app.sticks.throttle(now + 1.0) == throttle
            await wait_for(pilot, lambda: label in app.screen.query_one(Sticks).render().plain,
                           2.0, f"{label} on the sticks panel")  # fmt: skip
            assert app.sticks.model_label == f"thr: {label}"
            await pilot.press("x")  # on the ground: handed back, no question
            assert not isinstance(app.screen, ConfirmScreen) and not app.sticks.active
            await pilot.press("q")  # on the ground: quits at once
            await wait_for(pilot, lambda: not app.is_running, 2.0, "the app to quit")

        _run(app, body)


def test_x_in_the_air_asks_and_says_nobody_will_fly_it_without_a_receiver() -> None:
    app = fed_app(_messages())  # flying; no RC receiver in SYS_STATUS

    async def body(pilot) -> None:  # type: ignore[no-untyped-def]
        await pilot.press("right")  # take the sticks
        await pilot.press("x")
        assert isinstance(app.screen, ConfirmScreen)
        assert "Hand the sticks back" in app.screen.question
        assert "Nobody will fly it" in app.screen.detail
        assert "RC-loss failsafe" in app.screen.detail
        await pilot.press("x")  # asked already: not twice
        assert len(app.screen_stack) == 3  # (default, flight, the one question)
        await pilot.press("n")
        assert not isinstance(app.screen, ConfirmScreen) and app.sticks.active
        await pilot.press("x")
        assert isinstance(app.screen, ConfirmScreen)
        await pilot.press("y")
        assert not app.sticks.active

    _run(app, body)


def test_x_in_the_air_names_the_receiver_when_one_was_heard_and_the_failsafe_setting() -> None:
    app = fed_app(_messages(rc=True))

    async def body(pilot) -> None:  # type: ignore[no-untyped-def]
        await pilot.press("w")  # the receiver was seen before the GCS took over
        await pilot.press("x")
        assert isinstance(app.screen, ConfirmScreen)
        assert "own RC receiver takes over" in app.screen.detail
        assert "throttle was 0 %" in app.screen.detail
        await pilot.press("y")
        assert not app.sticks.active and "receiver" in str(app._message)

    _run(app, body)
    app = fed_app(_messages())
    app.params.on_param_value("FS_THR_ENABLE", 3.0, 2, 1, 0, app.link.clock())

    async def body_fs(pilot) -> None:  # type: ignore[no-untyped-def]
        await pilot.press("w")
        await pilot.press("x")
        assert isinstance(app.screen, ConfirmScreen) and "it flies LAND" in app.screen.detail

    _run(app, body_fs)


def test_q_and_quit_while_flying_ask_and_no_keeps_the_gcs_running() -> None:
    app = fed_app(_messages())

    async def body(pilot) -> None:  # type: ignore[no-untyped-def]
        await pilot.press("q")
        assert isinstance(app.screen, ConfirmScreen)
        assert "Quit while the vehicle is flying?" in app.screen.question
        await pilot.press("n")
        assert app.is_running and "quit cancelled" in str(app._message)
        await pilot.press("colon")  # `:quit` asks the same
        app.screen.query_one("#cmdline").value = "quit"  # type: ignore[attr-defined]
        await pilot.press("enter")
        assert isinstance(app.screen, ConfirmScreen) and "flying" in app.screen.question
        await pilot.press("y")
        await wait_for(pilot, lambda: not app.is_running, 2.0, "the app to quit")

    _run(app, body)


def test_landed_and_armed_the_auto_disarm_countdown_shows_from_disarm_delay() -> None:
    app = fed_app(_messages(landed=True, ours=True))  # quadpilot: mid-stick counts as low

    def ready() -> str:
        return app.screen.query_one("#ready").render().plain  # type: ignore[union-attr]

    async def body(pilot) -> None:  # type: ignore[no-untyped-def]
        await wait_for(pilot, lambda: "auto-disarm in 10 s" in ready(), 2.0, "the default")
        assert "DISARM_DELAY unread: 10 s" in ready()
        with app.link.lock:  # the vehicle's parameter (its PARAM_VALUE)
            app.params.on_param_value("DISARM_DELAY", 8.0, 9, 1, 0, app.link.clock())
        app.link.clock.t_s += 3.0  # type: ignore[attr-defined]  # (the frozen clock)
        await wait_for(pilot, lambda: "auto-disarm in 5 s" in ready(), 2.0, "5 s left")
        assert "DISARM_DELAY 8 s" in ready()
        await pilot.press("w")  # asking to climb: the vehicle would not disarm
        await wait_for(pilot, lambda: "auto-disarm" not in ready(), 2.0, "no countdown")
        app.link.clock.t_s += 1.0  # type: ignore[attr-defined]  # the key springs back
        await wait_for(pilot, lambda: "auto-disarm in 8 s" in ready(), 2.0, "counting again")

    _run(app, body)


def test_q_in_a_replay_of_a_flight_quits_at_once() -> None:
    """Nothing flies in a replay (read-only: nothing is sent), so nothing to ask."""
    app = fed_app(_messages())  # recorded flying
    app.link.read_only = True  # as a replay's link is

    async def body(pilot) -> None:  # type: ignore[no-untyped-def]
        await pilot.press("q")
        await wait_for(pilot, lambda: not app.is_running, 2.0, "the app to quit")

    _run(app, body)
