"""The tuning screen's step tests against an ArduCopter-behaving vehicle over real loopback UDP
(:mod:`tests.gcs.vehicles` with ``attitude_model=True``: RC dead zone, ATTITUDE_TARGET,
CONDITION_YAW ignored outside GUIDED/AUTO, the sim's push refused), in a Pilot run. When a test
ends (at the refusal, at 1 s without response) is tested on a frozen clock in
tests/gcs/test_tuning.py. The tests
start by the screen's actions rather than key presses: a Pilot key press waits for the app to
be idle, which the screen's 25 Hz plot makes take seconds (the keys are tested in
tests/gcs/test_tuning.py)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pytest

from gcs.step_tests import PushResult, StepResult
from gcs.tuning_screen import TuningScreen
from tests.gcs.pilot_helpers import run, settle, wait_for
from tests.gcs.vehicle_attitude import stick_angle_deg

SIZE = (100, 30)
ALT_HOLD, GUIDED = 2, 4


def message(app: Any) -> str:
    return app._message.plain


def result_panel(screen: TuningScreen) -> str:
    return screen._result_text(screen.gcs.link.clock()).plain


def shows(app: Any, mode: int) -> bool:
    with app.link.lock:
        v = app.link.state.vehicle
        return v is not None and v.armed and v.custom_mode == mode


async def open_tuning(pilot: Any, app: Any, make_vehicle: Any, mode: int) -> tuple[Any, Any]:
    veh = make_vehicle("ardupilot", arm_after_s=0.0, attitude_model=True)
    with veh.lock:
        veh.armed, veh.custom_mode = True, mode
    await wait_for(pilot, lambda: app.params.get("ANGLE_MAX") is not None, 10.0, "parameters")
    app.runner.run_line("tune roll")
    await wait_for(pilot, lambda: isinstance(app.screen, TuningScreen), 5.0, "tuning screen")

    def targets() -> int:
        with app.link.lock:
            v = app.link.state.vehicle
            return len(v.history["roll_target_deg"].t_s) if v is not None else 0

    await wait_for(pilot, lambda: targets() >= 20, 5.0, "ATTITUDE_TARGET streaming")
    await wait_for(pilot, lambda: shows(app, mode), 5.0, "armed, in the mode")
    return veh, app.screen


def test_roll_step_is_judged_against_attitude_target_and_a_refused_push_ends_there(
    make_vehicle: Any, make_app: Any, tmp_path: Path
) -> None:
    async def body() -> None:
        app = make_app()
        async with app.run_test(size=SIZE) as pilot:
            veh, screen = await open_tuning(pilot, app, make_vehicle, ALT_HOLD)

            def gps() -> Any:
                with app.link.lock:
                    v = app.link.state.vehicle
                    return v.gps if v is not None else None

            # the GPS line's data: GPS_RAW_INT asked for and read (the vehicle's fix)
            await wait_for(pilot, lambda: gps() is not None and gps().heard, 5.0, "GPS_RAW_INT")
            assert (gps().fix_type, gps().satellites) == (veh.gps.fix_type, veh.gps.satellites)
            for _ in range(3):  # a 10° roll step: 1/3 stick
                screen.action_stick_step()
                assert screen.test is not None, message(app)
                await wait_for(pilot, lambda: screen.test is None, 10.0, "the step's end")
                if "too little telemetry" not in message(app):
                    break
                # the vehicle here is a thread of this process: a loaded machine can starve it
                # for the window's last 0.5 s, which the GCS rightly refuses to judge; again
            runs = screen.results.get("roll stick")
            assert runs, (message(app), result_panel(screen))
            r = runs[-1]
            assert isinstance(r, StepResult)
            dead_zone = stick_angle_deg(1667, 30.0)  # 9.19°: what ArduCopter flies
            assert r.requested_deg == 10.0
            assert r.target_deg == pytest.approx(dead_zone, abs=0.15)
            assert math.isfinite(r.settling_time_s) and math.isfinite(r.rise_time_s)
            assert r.overshoot_pct < 10.0
            assert f"{r.target_deg:.2f}°" in result_panel(screen)
            assert f"roll step: target {r.target_deg:.2f}° (asked 10.0°)" in message(app)

            screen.action_push()  # the sim's push: ArduCopter does not know the command
            assert screen.test is not None, message(app)
            await wait_for(pilot, lambda: "push: UNSUPPORTED" in message(app), 5.0, "refusal")
            await wait_for(pilot, lambda: screen.test is None, 10.0, "the push's end")
            assert "refused (push: UNSUPPORTED)" in result_panel(screen)
            await settle(pilot, 0.5)  # nothing said after the refusal
            assert message(app).startswith("push: UNSUPPORTED"), message(app)
            assert "too little telemetry" not in result_panel(screen) + message(app)
            assert "push" not in " ".join(screen.results)  # no figures from a refused push

    run(body)


def test_a_yaw_step_the_vehicle_ignores_says_no_response_and_a_push_reads_as_the_scenario(
    make_vehicle: Any, make_app: Any, tmp_path: Path
) -> None:
    async def body() -> None:
        app = make_app()
        async with app.run_test(size=SIZE) as pilot:
            veh, screen = await open_tuning(pilot, app, make_vehicle, ALT_HOLD)
            screen.set_axis("yaw")
            screen.action_stick_step()  # CONDITION_YAW in ALT_HOLD: ACKed, ignored
            assert screen.test is not None, message(app)
            await wait_for(pilot, lambda: screen.test is None, 10.0, "the step's end")
            assert veh.model.yaw_commands_ignored == 1
            text = message(app)
            assert "no response" in text and "GUIDED" in text, text
            assert "overshoot" not in text and "nan" not in text
            assert "no response" in result_panel(screen)
            assert "yaw stick" not in screen.results

            with veh.lock:
                veh.custom_mode = GUIDED  # where ArduCopter flies CONDITION_YAW
            await wait_for(pilot, lambda: shows(app, GUIDED), 5.0, "GUIDED")
            screen.action_stick_step()
            await wait_for(pilot, lambda: screen.test is None, 10.0, "the second step's end")
            runs = screen.results.get("yaw stick")
            assert runs, (message(app), result_panel(screen))
            r = runs[-1]
            assert isinstance(r, StepResult)
            assert abs(r.target_deg - r.requested_deg) < 1.0  # the heading asked was flown
            assert math.isfinite(r.settling_time_s)

            with veh.lock:
                veh.accept_push = True  # a vehicle whose push is flown (as ours relays it)
            screen.set_axis("roll")
            screen.action_push()
            await wait_for(pilot, lambda: screen.test is None, 10.0, "the push's end")
            pushes = screen.results.get("roll push")
            assert pushes, (message(app), result_panel(screen))
            p = pushes[-1]
            assert isinstance(p, PushResult)
            assert 1.0 < p.max_tilt_deg < 20.0 and math.isfinite(p.recovery_time_s)
            panel = result_panel(screen)  # the push scenario's figures, not a step's
            assert "recovery" in panel and "max tilt" in panel and f"{p.max_tilt_deg:.1f}°" in panel
            assert "overshoot" not in panel and "rise" not in panel
            assert "back within ±0.5°" in message(app) and "max tilt" in message(app)
            screen.action_toggle_view()  # the rate view's peak is a rate
            assert f"{p.peak_rate_dps:.0f}°/s" in result_panel(screen)

    run(body)
