"""``quadpilot gcs --replay FILE``: a recorded session played back into the same screens, as
MAVProxy's and QGroundControl's replays do: read-only, on the recorded clock, with pause, seek,
speed, a progress bar and an end; the GCS's own recorded messages are not the vehicle's.

Each test writes its own small .tlog with pymavlink at known times: 30 s from 12:00:00 local
time, ATTITUDE at 10 Hz, the vehicle's 1 Hz HEARTBEAT in ALT_HOLD, LOITER from 10 s, RTL from
20 s, STATUSTEXTs at 4 s and 15 s, an ARM ACK at 2 s, and the GCS's heartbeat and ARM command.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import all as m
from textual.widgets import RichLog

from gcs.app import GcsApp, build_app
from gcs.tuning_screen import TuningScreen
from protocol.ground.replay import ReplayPlayer
from protocol.ground.tlog import TlogWriter
from tests.gcs.fed_app import fed_app
from tests.gcs.pilot_helpers import run, settle, wait_for
from tests.gcs.test_other_vehicles import type_command

ROOT = Path(__file__).resolve().parents[2]
T0_S = time.mktime((2026, 12, 13, 12, 0, 0, 0, 0, -1))  # 12:00:00 local time
LAST_S = 29.9  # the last record's offset
MODES = ((0.0, 2, "ALT_HOLD"), (10.0, 5, "LOITER"), (20.0, 6, "RTL"))  # ArduCopter numbers
TEXTS = {40: "first text", 150: "second text"}  # record step (0.1 s) → STATUSTEXT
ACK_STEP = 20  # COMMAND_ACK(ARM, ACCEPTED) at 2.0 s
ARMED = m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | m.MAV_MODE_FLAG_SAFETY_ARMED
READ_ONLY = "replay: read-only, nothing is sent"


def write_log(logs: Path) -> tuple[Path, int, int]:
    """The log of the module docstring; returns it, its vehicle and its GCS frame counts."""
    vehicle = m.MAVLink(None, srcSystem=1, srcComponent=1)
    gcs = m.MAVLink(None, srcSystem=255, srcComponent=190)
    n_vehicle = n_gcs = 0
    with TlogWriter.open(logs, prefix="") as w:
        for k in range(round(LAST_S * 10) + 1):
            t_us = round((T0_S + k / 10) * 1e6)
            out: list[tuple[m.MAVLink, m.MAVLink_message]] = []
            if k % 10 == 0:
                mode = [n for at, n, _ in MODES if k / 10 >= at][-1]
                out.append((vehicle, m.MAVLink_heartbeat_message(
                    m.MAV_TYPE_QUADROTOR, m.MAV_AUTOPILOT_ARDUPILOTMEGA,
                    ARMED if k >= ACK_STEP else m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode,
                    m.MAV_STATE_ACTIVE, 3)))  # fmt: skip
                out.append((gcs, m.MAVLink_heartbeat_message(
                    m.MAV_TYPE_GCS, m.MAV_AUTOPILOT_INVALID, 0, 0, m.MAV_STATE_ACTIVE, 3)))  # fmt: skip
            out.append((vehicle, m.MAVLink_attitude_message(k * 100, 0.001 * k, 0, 0, 0, 0, 0)))
            if k in TEXTS:
                out.append((vehicle, m.MAVLink_statustext_message(
                    m.MAV_SEVERITY_INFO, TEXTS[k].encode(), 0, 0)))  # fmt: skip
            if k == ACK_STEP - 5:
                out.append((gcs, m.MAVLink_command_long_message(
                    1, 1, m.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)))  # fmt: skip
            if k == ACK_STEP:
                out.append((vehicle, m.MAVLink_command_ack_message(
                    m.MAV_CMD_COMPONENT_ARM_DISARM, m.MAV_RESULT_ACCEPTED)))  # fmt: skip
            for mav, msg in out:
                w.write(bytes(msg.pack(mav)), t_us)
                n_vehicle += mav is vehicle
                n_gcs += mav is gcs
        return w.path, n_vehicle, n_gcs


def replay_app(tmp_path: Path, speed: float = 1.0, paused: bool = True) -> GcsApp:
    """The GCS replaying the test log; ``paused``: at its first record (which is shown)."""
    path, _, _ = write_log(tmp_path / "logs")
    app = build_app("", tmp_path, replay=path, speed=speed)
    if paused:
        player(app).pause()
        player(app).seek_to_s(0.0)
    return app


def player(app: GcsApp) -> ReplayPlayer:
    p = app.link.replay
    assert isinstance(p, ReplayPlayer)
    return p


def head(app: GcsApp) -> str:
    return app.screen.query_one("#link").text.plain  # type: ignore[attr-defined]


def tuning_head(app: GcsApp) -> str:
    return str(app.screen.query_one("#head").render())


def message(app: GcsApp) -> str:
    return app._message.plain


def log_lines(app: GcsApp) -> list[str]:
    return [strip.text.rstrip() for strip in app.screen.query_one("#log", RichLog).lines]


def mode(app: GcsApp) -> str:
    with app.link.lock:
        v = app.link.state.vehicle
        return v.mode_name if v is not None else ""


async def at(pilot: Any, app: GcsApp, offset_s: float) -> None:
    """Wait until the replay stands at ``offset_s`` (a seek done) and the screen shows it."""
    p = player(app)
    await wait_for(pilot, lambda: not p.seeking and abs(p.position_s() - offset_s) < 1e-3,
                   what=f"the replay at {offset_s} s (it is at {p.position_s()} s)")  # fmt: skip
    app.refresh_view()
    await pilot.pause()


# ------------------------------------------------------------------------ read-only
def test_every_command_is_refused_and_a_recorded_ack_answers_nothing(tmp_path: Path) -> None:
    app = replay_app(tmp_path)

    async def body() -> None:
        async with app.run_test(size=(100, 30)) as pilot:
            await at(pilot, app, 0.0)
            assert mode(app) == "ALT_HOLD"
            keys = {"A": "arm", "D": "disarm", "w": "throttle", "s": "throttle", "up": "pitch",
                    "a": "yaw", "space": "centre", "x": "release", "m": "modes",
                    "1": "mode key"}  # fmt: skip
            for key, what in keys.items():
                await pilot.press(key)
                assert message(app) == f"{READ_ONLY} ({key}: {what})", key
            await type_command(pilot, app, "mode ACRO", paste=True)
            assert message(app) == f"{READ_ONLY} (mode ACRO)"
            for line in ("arm", "param set ATC_RAT_RLL_P 0.2", "sticks on", "takeoff 5",
                         "rate ATTITUDE 50", "wp clear", "push", "param fetch"):  # fmt: skip
                app.runner.run_line(line)  # as the ':' line does on Enter
                assert message(app) == f"{READ_ONLY} ({line})", line
            assert not app.sticks.active
            await app.run_palette_action("arm")  # ctrl+p's "Arm"
            assert message(app) == f"{READ_ONLY} (arm)"
            await pilot.press("t")
            await wait_for(pilot, lambda: isinstance(app.screen, TuningScreen), 5.0, "tuning")
            await pilot.press("enter")  # the tuning screen's step test
            assert message(app) == f"{READ_ONLY} (step test)"
            await pilot.press("i")
            assert message(app) == f"{READ_ONLY} (push)"
            await pilot.press("escape")
            assert app.screen.query("#ready")  # back on the flight screen
            # the footer: the replay's keys, none of the sending ones
            shown = app.screen.active_bindings
            assert {"P", "greater_than_sign", "right_curly_bracket", "M", "S"} <= set(shown)
            assert not {"A", "D", "w", "x", "m", "space", "up", "1"} & set(shown)
            # play on past the recorded ARM ACK (2 s): it answers none of the key presses
            app.runner.run_line("seek 5")
            await at(pilot, app, 5.0)
            assert app.link.pending_commands() == [] and list(app.link.results) == []
            await settle(pilot, 0.2)  # a duration: two refreshes that could show a result
            assert "ACCEPTED" not in message(app)
            assert app.link._conn is None  # there never was anything to send on

    run(body)


def test_live_sessions_have_no_replay_keys() -> None:
    app = fed_app()

    async def body() -> None:
        async with app.run_test(size=(100, 30)) as pilot:
            shown = app.screen.active_bindings
            assert "A" in shown and not {"P", "greater_than_sign", "M", "S"} & set(shown)
            await type_command(pilot, app, "seek 5", paste=True)
            assert "work in a replay" in message(app)

    run(body)


# ------------------------------------------------------------------------ recorded clock
def test_times_shown_are_the_recorded_ones(tmp_path: Path) -> None:
    app = replay_app(tmp_path, speed=0.0, paused=False)  # as fast as possible: to the end

    async def body() -> None:
        async with app.run_test(size=(100, 30)) as pilot:
            p = player(app)
            await wait_for(pilot, lambda: p.at_end and "END OF LOG" in head(app), what="the end")
            assert app.link.clock() == pytest.approx(T0_S + LAST_S, abs=1e-6)
            assert "12:00:29" in head(app) and "0:29/0:29" in head(app)
            assert "hb 0.9 s" in head(app)  # the last heartbeat, 29.0 s, on the recorded clock
            lines = log_lines(app)
            assert "12:00:04 first text" in lines and "12:00:15 second text" in lines, lines
            with app.link.lock:
                v = app.link.state.vehicle
                assert v is not None
                assert v.history["roll_deg"].t_s[-1] == pytest.approx(T0_S + LAST_S)
            # back to 0:10, paused: the state is rebuilt as it was then
            await pilot.press("P")
            await type_command(pilot, app, "seek 0:10", paste=True)
            await at(pilot, app, 10.0)
            assert app.link.clock() == pytest.approx(T0_S + 10.0, abs=1e-6)
            await wait_for(pilot, lambda: "⏸ PAUSED  max 12:00:10" in head(app), what="12:00:10")
            lines = log_lines(app)
            assert "12:00:04 first text" in lines and not any("second" in x for x in lines)
            assert mode(app) == "LOITER"
            # the tuning screen's rate and plot run on the same clock: 10 Hz of ATTITUDE then
            # (on the wall clock, none in the last second)
            await pilot.press("t")
            await wait_for(pilot, lambda: "att 1" in tuning_head(app), what="~10 Hz")
            assert "12:00:10" in tuning_head(app) and "att 0 Hz" not in tuning_head(app)

    run(body)


# ------------------------------------------------------------------------ controls
def test_pause_seek_speed_and_the_end(tmp_path: Path) -> None:
    app = replay_app(tmp_path)

    async def body() -> None:
        async with app.run_test(size=(100, 30)) as pilot:
            p = player(app)
            await at(pilot, app, 0.0)
            await pilot.press("greater_than_sign")
            await at(pilot, app, 10.0)
            await pilot.press("less_than_sign")
            await at(pilot, app, 0.0)
            # the next mode change (the HEARTBEATs), twice, then none
            await pilot.press("M")
            await at(pilot, app, 10.0)
            assert mode(app) == "LOITER" and "next mode change at 0:10 (12:00:10)" in message(app)
            await pilot.press("M")
            await at(pilot, app, 20.0)
            assert mode(app) == "RTL"
            await pilot.press("M")
            await wait_for(pilot, lambda: "no mode change after 0:20" in message(app))
            # the next STATUSTEXT
            app.runner.run_line("seek start")
            await at(pilot, app, 0.0)
            await pilot.press("S")
            await at(pilot, app, 4.0)
            await wait_for(pilot, lambda: "12:00:04 first text" in log_lines(app))
            await pilot.press("S")
            await at(pilot, app, 15.0)
            # to a time: m:ss, seconds, a time of day, ± from here
            await type_command(pilot, app, "seek 0:12", paste=True)  # typed once, then as on Enter
            await at(pilot, app, 12.0)
            for line, offset_s in (("seek 7.5", 7.5), ("seek @12:00:21", 21.0), ("seek +2", 23.0),
                                   ("seek -5", 18.0)):  # fmt: skip
                app.runner.run_line(line)
                await at(pilot, app, offset_s)
            app.runner.run_line("seek @13:00:00")
            assert "13:00:00 is not in this log (12:00:00–12:00:29)" in message(app)
            # the progress bar: 18 of 29.9 s
            assert "▕███████░░░░░▏ 0:18/0:29" in head(app)
            # speed: up to 10×, down to 0.5×, no further either way
            for key, speed in (("right_curly_bracket", 2.0), ("right_curly_bracket", 4.0),
                               ("right_curly_bracket", 10.0), ("right_curly_bracket", 10.0),
                               ("left_curly_bracket", 4.0)):  # fmt: skip
                await pilot.press(key)
                assert p.speed == speed and message(app) == f"replay speed {speed:g}×"
            for speed in (2.0, 1.0, 0.5, 0.5):
                assert p.step_speed(-1) == speed
            await wait_for(pilot, lambda: " 0.5× " in head(app), what="0.5× on the head")
            # the end: stays on the last frame, says so, can go back
            await pilot.press("greater_than_sign", "greater_than_sign")
            await at(pilot, app, LAST_S)
            await wait_for(pilot, lambda: "■ END OF LOG" in head(app), what="END OF LOG")
            assert p.at_end and "▕████████████▏ 0:29/0:29" in head(app)
            await pilot.press("P")  # playing at the end: nothing more comes, it stays
            await settle(pilot, 0.3)  # a duration: what must not move meanwhile
            assert p.position_s() == pytest.approx(LAST_S) and "END OF LOG" in head(app)
            await pilot.press("P", "less_than_sign")
            await at(pilot, app, LAST_S - 10.0)
            assert not p.at_end and mode(app) == "LOITER"
            # pause and resume
            await pilot.press("P")
            await wait_for(pilot, lambda: p.position_s() > LAST_S - 10.0 + 0.05, what="playing")
            await wait_for(pilot, lambda: "▶ REPLAY" in head(app), what="▶ REPLAY on the head")
            await pilot.press("P")
            frozen_s = p.position_s()
            await settle(pilot, 0.3)  # a duration: paused, nothing moves
            assert p.position_s() == frozen_s and p.paused

    run(body)


# ------------------------------------------------------------------------ both directions
def test_the_gcs_own_recorded_messages_are_not_the_vehicles(tmp_path: Path) -> None:
    app = replay_app(tmp_path, speed=0.0, paused=False)
    counted, n_vehicle, n_gcs = write_log(tmp_path / "counts")

    async def body() -> None:
        async with app.run_test(size=(100, 30)) as pilot:
            await wait_for(pilot, lambda: player(app).at_end, what="the end of the log")
            with app.link.lock:
                assert list(app.link.state.vehicles) == [1]
                assert app.link.state.link.received == n_vehicle  # the vehicle's frames only
            assert app.link.replay_gcs_frames == n_gcs > 0

    run(body)
    assert sorted(tmp_path.rglob("*.tlog")) == sorted([player(app).path, counted])  # no new log


def test_replay_of_a_missing_file_is_a_clear_error(tmp_path: Path) -> None:
    r = subprocess.run(
        [sys.executable, "-m", "quadpilot.cli", "gcs", "--replay", str(tmp_path / "no.tlog")],
        capture_output=True, text=True, timeout=60, cwd=ROOT, check=False,
    )  # fmt: skip
    assert r.returncode == 2
    assert "no such log file" in r.stderr and "Traceback" not in r.stderr
