"""Tests of the tuning logic (gcs.tuning) and of the tuning screen (a Textual run, no network)."""

from __future__ import annotations

import asyncio
import math
import time
from collections.abc import Callable

import pytest
from pymavlink.dialects.v20 import all as m

from gcs.app import GcsApp
from gcs.step_tests import (
    NoVerdict,
    PushResult,
    StepResult,
    StepTest,
    format_comparison,
    judge_push,
    judge_step,
)
from gcs.tuning import (
    GAIN_SETS,
    decimate,
    family_of,
    gain_panel,
    gains_for,
    max_angle_deg,
    plot_signals,
    rate_hz,
    step_gain,
    step_refusal,
)
from gcs.tuning_screen import TuningScreen
from protocol.ground.link import CommandResult, GcsLink
from protocol.ground.param_client import CONFIRMED, PENDING, REFUSED, PendingChange
from protocol.hil import CMD_SIM_PUSH
from tests.gcs.fed_app import NOW_S, fed_app
from tests.gcs.pilot_helpers import poll

# --------------------------------------------------------------------- gain sets


def test_gain_sets_per_family() -> None:
    assert GAIN_SETS["quadpilot"]["roll"] == ("ANG_RLL_P", "RAT_RLL_P", "RAT_RLL_I", "RAT_RLL_D")
    assert GAIN_SETS["ardupilot"]["pitch"] == (
        "ATC_ANG_PIT_P", "ATC_RAT_PIT_P", "ATC_RAT_PIT_I", "ATC_RAT_PIT_D",
    )  # fmt: skip
    assert GAIN_SETS["px4"]["yaw"] == ("MC_YAW_P", "MC_YAWRATE_P", "MC_YAWRATE_I", "MC_YAWRATE_D")
    assert GAIN_SETS["px4"]["roll"][1] == "MC_ROLLRATE_P"


def test_gains_for_keeps_only_present_names_in_order() -> None:
    ours = {"RAT_RLL_D", "ANG_RLL_P", "RAT_RLL_P", "ANGLE_MAX", "RAT_PIT_P"}
    assert gains_for("roll", ours) == ["ANG_RLL_P", "RAT_RLL_P", "RAT_RLL_D"]
    ardu = [f"ATC_{n}" for n in ("ANG_YAW_P", "RAT_YAW_P", "RAT_YAW_I", "RAT_YAW_D")]
    assert gains_for("yaw", {*ardu, "ANGLE_MAX"}) == ardu
    px4 = {"MC_PITCH_P", "MC_PITCHRATE_P", "MC_PITCHRATE_I", "MC_PITCHRATE_D", "MC_ROLL_P"}
    assert gains_for("pitch", px4) == ["MC_PITCH_P", "MC_PITCHRATE_P", "MC_PITCHRATE_I",
                                       "MC_PITCHRATE_D"]  # fmt: skip
    assert family_of(px4) == "px4"
    assert gains_for("roll", {"FOO", "BAR"}) == []
    with pytest.raises(ValueError):
        gains_for("throttle", ours)


def test_max_angle_deg_per_family() -> None:
    ours = {"ANGLE_MAX": 30.0, "ANG_RLL_P": 0.4}
    ardu = {"ANGLE_MAX": 4500.0, "ATC_ANG_RLL_P": 4.5}
    px4 = {"MPC_MAN_TILT_MAX": 35.0, "MC_ROLL_P": 6.5}
    assert max_angle_deg(ours.get) == 30.0
    assert max_angle_deg(ardu.get) == 45.0
    assert max_angle_deg({"ANGLE_MAX": 3000.0}.get) == 30.0  # only centidegrees can be > 90
    assert max_angle_deg(px4.get) == 35.0
    assert max_angle_deg({}.get) is None
    assert max_angle_deg({"ANGLE_MAX": math.nan}.get) is None


# --------------------------------------------------------------------- gain steps


def test_step_gain_rules() -> None:
    assert step_gain(0.5, 1, 0.0, 2.0) == 0.55
    assert step_gain(0.55, -1, 0.0, 2.0) == 0.5
    assert step_gain(0.123456, 1, None, None) == 0.1358  # 4 significant digits
    assert step_gain(1.95, 1, 0.0, 2.0) == 2.0  # clamped to the range
    assert step_gain(0.101, -1, 0.1, 2.0) == 0.1
    assert step_gain(0.0, 1, 0.0, 5.0) == 0.05  # 1 % of the range
    assert step_gain(0.0, 1, None, None) == 0.01
    assert step_gain(0.0, -1, None, None) == 0.0
    assert step_gain(4000.0, 1, None, None) == 4400.0
    with pytest.raises(ValueError):
        step_gain(math.nan, 1, None, None)


# --------------------------------------------------------------------- evaluation


def second_order(zeta: float, wn: float, t0: float, n: int, dt: float, a: float, b: float):
    """Times and values of a unit second-order step from ``a`` to ``b`` starting at ``t0``."""
    wd = wn * math.sqrt(1 - zeta * zeta)
    phi = math.acos(zeta)
    times, values = [], []
    for i in range(n):
        t = t0 + i * dt
        tau = t - t0
        x = 1 - math.exp(-zeta * wn * tau) * math.sin(wd * tau + phi) / math.sqrt(1 - zeta**2)
        times.append(t)
        values.append(a + (b - a) * x)
    return times, values


def held(t0: float, n: int, dt: float, before: float, after: float, at: float = 0.0):
    """A reported target: ``before`` until ``t0 + at``, then ``after`` (sampled every ``dt``
    from ``t0 - 0.5``)."""
    times = [t0 - 0.5 + i * dt for i in range(n)]
    return times, [after if t >= t0 + at else before for t in times]


def evaluate(test: StepTest, times, values, target=None):
    """judge_step against a target that jumps to ``test.requested_deg`` at the step (the
    vehicle does what was asked), or ``target``; None when there is no verdict."""
    if target is None:
        target = held(test.t0_s, 200, 0.02, test.initial_deg, test.requested_deg)
    v = judge_step(test, (times, values), target)
    return None if isinstance(v, NoVerdict) else v


@pytest.mark.parametrize("zeta", [0.3, 0.5, 0.7])
def test_evaluate_second_order_overshoot(zeta: float) -> None:
    expected = 100 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta * zeta))
    test = StepTest("roll", 10.0, 100.0, 2.0, 1.0, 11.0)
    times, values = second_order(zeta, 12.0, 100.0, 101, 0.02, 1.0, 11.0)
    r = evaluate(test, times, values)
    assert r is not None
    assert r.overshoot_pct == pytest.approx(expected, abs=1.0)
    assert 0.05 < r.rise_time_s < 0.4
    assert r.settling_time_s > r.rise_time_s
    assert r.peak_deg == pytest.approx(1 + 10 * (1 + expected / 100), abs=0.1)
    assert r.n_samples == 101


def test_evaluate_negative_step_nan_samples_and_pre_step_data() -> None:
    test = StepTest("pitch", -10.0, 5.0, 2.0, 0.0, -10.0)
    times, values = second_order(0.5, 12.0, 5.0, 101, 0.02, 0.0, -10.0)
    values[10] = math.nan
    r = evaluate(test, [4.0, 4.5, *times], [0.0, 0.0, *values])
    assert r is not None
    assert r.overshoot_pct == pytest.approx(16.3, abs=1.0)
    assert r.n_samples == 100


def test_evaluate_yaw_across_the_wrap() -> None:
    test = StepTest("yaw", 20.0, 0.0, 2.0, 170.0, 190.0)
    times, values = second_order(0.5, 12.0, 0.0, 101, 0.02, 170.0, 190.0)
    wrapped = [v - 360 if v > 180 else v for v in values]
    tt, tv = held(0.0, 150, 0.02, 170.0, -170.0)  # the target as reported: wrapped too
    r = evaluate(test, times, wrapped, (tt, tv))
    assert r is not None
    assert r.overshoot_pct == pytest.approx(16.3, abs=1.0)
    assert r.target_deg == pytest.approx(190.0)


def test_step_is_judged_against_the_vehicles_target_not_the_request() -> None:
    """ArduCopter's dead zone: asked 10°, its ATTITUDE_TARGET says 9.15° and the attitude
    follows that (ζ 0.7). Against the request it would never settle (the 5 % band around 10°
    starts at 9.5°) and its rise would be late; against the target it settles."""
    test = StepTest("roll", 10.0, 50.0, 2.0, 0.0, 10.0)
    start = 0.04  # the target moves 40 ms after the request (link, stick period)
    times, values = second_order(0.7, 14.0, 50.0 + start, 98, 0.02, 0.0, 9.15)
    target = held(50.0, 150, 0.02, 0.0, 9.15, at=start)
    r = judge_step(test, (times, values), target)
    assert isinstance(r, StepResult)
    assert r.target_deg == pytest.approx(9.15)
    assert r.requested_deg == 10.0
    assert math.isfinite(r.settling_time_s) and r.settling_time_s < 0.6
    assert r.overshoot_pct == pytest.approx(4.6, abs=1.0)  # ζ 0.7
    ideal = second_order(0.7, 14.0, 0.0, 50, 0.005, 0.0, 1.0)
    t10 = next(t for t, x in zip(*ideal, strict=True) if x >= 0.1)
    t90 = next(t for t, x in zip(*ideal, strict=True) if x >= 0.9)
    assert r.rise_time_s == pytest.approx(t90 - t10, abs=0.03)


def test_a_target_that_never_moves_is_no_response() -> None:
    """A CONDITION_YAW that ArduCopter ACKs in ALT_HOLD and ignores: the heading target stays."""
    test = StepTest("yaw", 30.0, 10.0, 2.0, 57.0, 87.0, command=115)
    times = [9.5 + i * 0.02 for i in range(125)]
    flat = [57.0 + 0.05 * math.sin(i) for i in range(125)]
    v = judge_step(test, (times, flat), (times, flat))
    assert isinstance(v, NoVerdict) and v.no_response
    assert "no response" in v.why and "57.0°" in v.why and "87.0°" in v.why
    none = judge_step(test, (times, flat), ([], []))
    assert isinstance(none, NoVerdict) and "no ATTITUDE_TARGET" in none.why


def test_evaluate_push_recovery_as_the_scenario_reports_it() -> None:
    test = StepTest("roll", 0.0, 0.0, 2.0, 0.0, 0.0, kind="push")
    times = [i * 0.02 for i in range(101)]
    roll = [8.0 * (t / 0.1) if t < 0.1 else 8.0 * math.exp(-(t - 0.1) / 0.2) for t in times]
    pitch = [0.0 for _ in times]
    rate = (times, [100.0 if t < 0.1 else -40.0 * math.exp(-(t - 0.1) / 0.2) for t in times])
    r = judge_push(test, {"roll": (times, roll), "pitch": (times, pitch)}, rate)
    assert isinstance(r, PushResult)
    assert r.max_tilt_deg == pytest.approx(8.0)
    assert r.recovery_time_s == pytest.approx(0.1 + 0.2 * math.log(8.0 / 0.5), abs=0.03)
    assert r.peak_rate_dps == pytest.approx(100.0)
    still = judge_push(test, {"roll": (times, pitch), "pitch": (times, pitch)})
    assert isinstance(still, NoVerdict) and still.no_response


def test_evaluate_too_little_data() -> None:
    test = StepTest("roll", 10.0, 0.0, 2.0, 0.0, 10.0)
    assert evaluate(test, [], []) is None
    assert evaluate(test, [0.1, 0.2, 0.3], [1.0, 2.0, 3.0]) is None
    times = [i * 0.02 for i in range(20)]  # 0.4 s of a 2 s test
    assert evaluate(test, times, [5.0] * 20) is None
    assert evaluate(test, [i * 0.1 for i in range(21)], [math.nan] * 21) is None


def test_format_comparison_rows_and_deltas() -> None:
    cur = StepResult(12.3, 0.21, 0.8, 11.2, 100, 95.0, 9.15, 10.0)
    rows = format_comparison(cur, None)
    assert len(rows) == 6
    assert "now" in rows[0] and "prev" in rows[0]
    assert "12.3%" in rows[1] and "—" in rows[1]
    assert rows[4].startswith("target") and "9.15°" in rows[4]
    assert rows[5].startswith("peak") and "11.2°" in rows[5]
    prev = StepResult(15.0, 0.25, math.nan, 11.5, 90, 80.0, 9.15, 10.0)
    rows = format_comparison(cur, prev)
    assert "-2.7%" in rows[1]
    assert "-0.04s" in rows[2]
    assert rows[3].rstrip().endswith("—")  # settling unknown before: no delta
    assert all(len(r) <= 32 for r in rows)


def test_rate_view_shows_the_peak_rate_in_dps() -> None:
    cur = StepResult(12.3, 0.21, 0.8, 11.2, 100, 95.0, 9.15, 10.0)
    rows = format_comparison(cur, None, "rate")
    assert rows[-1].startswith("peak") and "95°/s" in rows[-1] and "11.2" not in rows[-1]


def test_push_is_reported_with_the_scenarios_figures() -> None:
    cur = PushResult(0.42, 3.1, 120.0, 100)
    rows = format_comparison(cur, PushResult(0.5, 3.5, 130.0, 90))
    text = "\n".join(rows)
    assert rows[1].startswith("recovery") and "0.42s" in rows[1] and "-0.08s" in rows[1]
    assert rows[2].startswith("max tilt") and "3.1°" in rows[2]
    assert "overshoot" not in text and "rise" not in text
    rate_rows = format_comparison(cur, None, "rate")
    assert rate_rows[-1].startswith("peak") and "120°/s" in rate_rows[-1]
    assert all(len(r) <= 32 for r in rows + rate_rows)


def test_gain_panel_marks_selection_and_change_states() -> None:
    values = {"RAT_RLL_P": 0.5, "RAT_RLL_I": 0.6, "RAT_RLL_D": 0.07}
    changes = [
        PendingChange("RAT_RLL_P", 0.5, 0.55, 0.0, 1, PENDING),
        PendingChange("RAT_RLL_I", 0.5, 0.6, 0.0, 1, CONFIRMED),
        PendingChange("RAT_RLL_D", 0.07, 0.09, 0.0, 1, REFUSED),
    ]
    lines = gain_panel(list(values), values.get, changes, 1).plain.split("\n")
    assert lines[0].startswith("  RAT_RLL_P") and lines[0].endswith("→0.55")
    assert lines[1].startswith("▶ RAT_RLL_I") and lines[1].endswith("✓")
    assert lines[2].endswith("✗ kept")
    assert all(len(line) <= 32 for line in lines)  # fits the side panel
    assert "no attitude gains" in gain_panel([], values.get, [], 0).plain


def test_step_refusal_rate_and_plot_helpers() -> None:
    assert step_refusal("roll", False, "STABILIZE", 0.0, 30.0) == "the vehicle is not armed"
    assert "not a stick-angle mode" in (step_refusal("roll", True, "LOITER", 0.0, 30.0) or "")
    assert step_refusal("pitch", True, "Position", 0.0, 35.0) is None  # PX4
    assert step_refusal("yaw", True, "GUIDED", 0.0, None) is None  # a heading command
    assert "telemetry" in (step_refusal("roll", True, "ALT_HOLD", math.nan, 30.0) or "")
    assert "max lean angle" in (step_refusal("roll", True, "ALT_HOLD", 0.0, None) or "")
    assert rate_hz([0.0, 9.1, 9.5, 9.9, 10.0], 10.0) == 4.0
    assert plot_signals("pitch", "rate") == ("q_dps", "q_target_dps", "°/s")
    assert plot_signals("yaw", "angle") == ("yaw_deg", "yaw_target_deg", "°")


def test_decimate_keeps_peaks_and_drops_nan() -> None:
    times = [i * 0.001 for i in range(10_000)]
    values = [math.sin(t) for t in times]
    values[5000] = 9.0  # a one-sample spike must survive
    values[7000] = math.nan
    xs, ys = decimate(times, values, 0.0, 10.0, 50)
    assert len(xs) <= 100
    assert 9.0 in ys
    assert all(math.isfinite(y) for y in ys)
    assert xs == sorted(xs)


# --------------------------------------------------------------------- the screen


def _msg(msg: object, sysid: int = 1) -> object:
    msg._header = m.MAVLink_header(msg.id, srcSystem=sysid, srcComponent=1)  # type: ignore[attr-defined]
    return msg


def make_app(custom_mode: int = 5) -> GcsApp:
    """A GcsApp with an armed ArduCopter (LOITER by default) and a few gains, no socket."""
    link = GcsLink(url="udpin:127.0.0.1:0")
    link.start = lambda: link  # type: ignore[method-assign]  # never open a socket
    link.stop = lambda: None  # type: ignore[method-assign]
    app = GcsApp(link)
    now = time.monotonic()
    state = link.state
    state.on_message(_msg(m.MAVLink_heartbeat_message(2, 3, 128 | 1, custom_mode, 4, 3)), now)
    for i in range(50):
        t = now - 5 + i * 0.1
        q = [math.cos(0.05), math.sin(0.05), 0.0, 0.0]
        state.on_message(_msg(m.MAVLink_attitude_message(0, 0.1 * math.sin(i / 5), 0.02, 1.0,
                                                          0.1, 0.0, 0.0)), t)  # fmt: skip
        state.on_message(_msg(m.MAVLink_attitude_target_message(0, 0, q, 0.1, 0.0, 0.0, 0.5)), t)
    app._param_vehicle = 1  # parameters are given below, not downloaded
    for i, (name, value) in enumerate([("ANG_RLL_P", 0.4), ("RAT_RLL_P", 0.5),
                                       ("RAT_RLL_I", 0.6), ("RAT_RLL_D", 0.07),
                                       ("ANG_PIT_P", 0.4), ("ANGLE_MAX", 30.0)]):  # fmt: skip
        app.params.on_param_value(name, value, 9, 6, i, now)
    return app


def screen_text(app: GcsApp) -> str:
    return "\n".join(
        str(w.render()) if not hasattr(w.render(), "plain") else w.render().plain
        for w in app.screen.query("Static")
    )


@pytest.mark.parametrize("size", [(80, 24), (160, 48)])
def test_tuning_screen_renders_and_keys(size: tuple[int, int]) -> None:
    async def run() -> None:
        app = make_app()
        async with app.run_test(size=size) as pilot:
            await pilot.press("t")
            await pilot.pause(0.3)
            screen = app.screen
            assert isinstance(screen, TuningScreen)
            text = screen_text(app)
            assert "ANG_RLL_P" in text and "RAT_RLL_D" in text
            assert "ARMED" in str(screen.query_one("#vehicle").text)  # the line above the head
            plot = str(screen.query_one("#plot").render())
            assert "⠀" in plot or any(0x2800 < ord(c) <= 0x28FF for c in plot)  # braille drawn
            app.save_screenshot(f"/tmp/tuning_{size[0]}x{size[1]}.svg")

            await pilot.press("]")
            assert screen.axis == "pitch"
            await pilot.press("[")
            assert screen.axis == "roll"
            await pilot.press("g")
            assert screen.view == "rate"
            await pilot.press("j")
            await poll(pilot, lambda: screen.selected == 1, 2.0)
            assert screen.selected == 1
            await pilot.press("k")
            await poll(pilot, lambda: screen.selected == 0, 2.0)
            assert screen.selected == 0
            await pilot.press("plus")
            change = app.params.last_change()
            assert change is not None
            assert change.name == "ANG_RLL_P"
            assert change.requested == pytest.approx(0.44)
            assert change.state is PENDING
            await poll(pilot, lambda: "0.44" in screen_text(app), 2.0)  # asserted below
            assert "0.44" in screen_text(app)  # the pending value is shown beside the gain
            await pilot.press("escape")
            assert not isinstance(app.screen, TuningScreen)
            # End on the tuning screen: FlightScreen.update_view can race the app's teardown
            # (a refresh tick after its widgets are gone → NoMatches), not this screen's.
            await pilot.press("t")

    asyncio.run(run())


def test_set_axis_and_step_refusals() -> None:
    async def run() -> None:
        app = make_app()
        async with app.run_test(size=(80, 24)) as pilot:
            app.runner.run_line("tune yaw")
            await pilot.pause(0.1)
            screen = app.screen
            assert isinstance(screen, TuningScreen)
            assert screen.axis == "yaw"
            screen.set_axis("roll")
            screen.start_step(5.0)  # LOITER is not a stick-angle mode: refused
            assert screen.test is None
            assert screen.size_deg == 5.0
            assert "not a stick-angle mode" in str(app._message)

    asyncio.run(run())


def test_stick_step_in_alt_hold() -> None:
    async def run() -> None:
        app = make_app(custom_mode=2)  # ALT_HOLD
        async with app.run_test(size=(80, 24)) as pilot:
            await pilot.press("t")
            await pilot.pause(0.1)
            screen = app.screen
            assert isinstance(screen, TuningScreen)
            await pilot.press("enter")
            test = screen.test
            assert test is not None and test.kind == "stick"
            assert test.requested_deg == 10.0
            assert app.sticks.active and app.sticks.throttle(time.monotonic()) == 0.5  # mid: hold
            roll, *_ = app.sticks.values(time.monotonic())
            assert roll == pytest.approx(10.0 / 30.0)
            screen.action_push()  # one test at a time
            assert "running" in str(app._message)

    asyncio.run(run())


class FakeMav:
    def __init__(self) -> None:
        self.sent: list[tuple] = []

    def command_long_send(self, *args: float) -> None:
        self.sent.append(args)

    def __getattr__(self, name: str) -> Callable[..., None]:  # any other *_send: ignored
        return lambda *args: None


def test_streams_raised_while_open_and_restored() -> None:
    async def run() -> None:
        app = make_app()
        mav = FakeMav()
        app.link.send = lambda fn: fn(mav) or True  # type: ignore[method-assign]
        async with app.run_test(size=(80, 24)) as pilot:
            await pilot.press("t")
            await pilot.pause(0.1)
            raised = {(a[4], a[5]) for a in mav.sent if a[2] == 511}
            assert raised == {(30, 20000.0), (83, 20000.0)}  # ATTITUDE, ATTITUDE_TARGET 50 Hz
            mav.sent.clear()
            await pilot.press("escape")
            await pilot.pause(0.1)
            restored = {(a[4], a[5]) for a in mav.sent if a[2] == 511}
            assert restored == {(30, 1e6 / 20.0), (83, 1e6 / 10.0)}  # protocol.ground.link.STREAMS_HZ
            await pilot.press("t")

    asyncio.run(run())


def test_a_test_ends_at_its_refusal_and_at_1_s_without_response() -> None:
    """On a frozen clock (the fed app): a refused push ends when its ACK is in, not after its
    window; a heading step whose reported target stays put ends 1 s after the request."""

    async def run() -> None:
        app = fed_app()  # an armed ArduCopter in ALT_HOLD, no socket, the link's clock frozen
        clock = app.link.clock
        async with app.run_test(size=(80, 24)) as pilot:
            app.runner.run_line("tune roll")
            await pilot.pause(0.2)
            screen = app.screen
            assert isinstance(screen, TuningScreen)
            screen.action_push()
            assert screen.test is not None
            with app.link.lock:
                app.link._result(CommandResult("push", CMD_SIM_PUSH,
                                               m.MAV_RESULT_UNSUPPORTED, clock()))  # fmt: skip
            screen.refresh_plot()
            assert screen.test is None and screen.ended_s == NOW_S  # at once, not at 2 s
            assert "push roll: refused (push: UNSUPPORTED)" in screen._result_text(NOW_S).plain
            assert not screen.results

            v = app.link.state.vehicle
            assert v is not None
            screen.set_axis("yaw")
            screen.action_stick_step()  # CONDITION_YAW: no ACK here, the target never moves
            assert screen.test is not None
            t0 = clock()
            for dt in (0.5, 0.95):
                clock.t_s = t0 + dt
                for i in range(5):
                    v.history["yaw_target_deg"].add(clock.t_s - 0.04 * i, v.yaw_deg)
                screen.refresh_plot()
                assert screen.test is not None  # under 1 s: still waiting for the vehicle
            clock.t_s = t0 + 1.05
            v.history["yaw_target_deg"].add(clock.t_s, v.yaw_deg)
            screen.refresh_plot()
            assert screen.test is None and screen.ended_s == pytest.approx(t0 + 1.05)
            assert "no response" in app._message.plain and "GUIDED/AUTO" in app._message.plain
            assert not screen.results

    asyncio.run(run())
