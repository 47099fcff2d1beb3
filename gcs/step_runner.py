"""The step tests of the tuning screen, run (:class:`StepTestRunner`, a part of
:class:`gcs.tuning_screen.TuningScreen`): start a stick step or a push, watch it — end it at the
vehicle's refusal (its ACK), at "no response" (a stick step whose reported target has not moved
after :data:`gcs.step_tests.NO_RESPONSE_S`) or when its time is up — and judge it
(:mod:`gcs.step_tests`)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from rich.text import Text
from textual.widgets import Static

from gcs import step_tests as st
from gcs import tuning as tn
from gcs.step_tests import NoVerdict, PushResult, StepResult, StepTest
from protocol.ground.link import mavlink
from protocol.hil import CMD_SIM_PUSH

if TYPE_CHECKING:
    from gcs.app import GcsApp

HOLD_S = 2.0
PUSH_TORQUE_NM = 1.0
PUSH_S = 0.1
SETTLE_MARGIN_S = 0.15  # wait this long after a test for its last telemetry


class StepTestRunner:
    """The test half of the tuning screen (state set up by the screen's ``__init__``)."""

    axis: str
    size_deg: float
    test: StepTest | None
    results: dict[str, list[StepResult | PushResult]]
    last_end: Text | None
    ended_s: float
    _own_sticks: bool
    _kind: str
    gcs: GcsApp
    query_one: Any

    def _result_text(self, now_s: float) -> Text:
        raise NotImplementedError

    def start_step(self, size_deg: float | None = None) -> None:
        """A stick step (yaw: a heading step) of ``size_deg`` (default the last size)."""
        if size_deg is not None and math.isfinite(size_deg) and size_deg != 0:
            self.size_deg = float(size_deg)
        self.action_stick_step()

    def _busy(self) -> bool:
        if self.test is not None:
            self.gcs.say("a test is running", ok=False)
            return True
        return False

    def action_stick_step(self) -> None:
        app = self.gcs
        link = app.link
        if app.refuse_in_replay("step test") or self._busy():
            return
        now = self.gcs.link.clock()
        with link.lock:
            v = link.state.vehicle
            angle_max = tn.max_angle_deg(app.params.get)
            initial = getattr(v, f"{self.axis}_deg") if v is not None else math.nan
            why = "no vehicle" if v is None else tn.step_refusal(
                self.axis, v.armed, v.mode_name, initial, angle_max)  # fmt: skip
            mode = v.mode_name if v is not None else ""
        if why is not None:
            app.say(f"no step: {why}", ok=False)
            return
        size = self.size_deg
        with link.lock:
            seen = link.result_count
        command = 0
        if self.axis == "yaw":
            command = mavlink.MAV_CMD_CONDITION_YAW
            link.command(command, abs(size), 0, 1 if size > 0 else -1, 1, label="yaw step")
            target = initial + size
        else:
            assert angle_max is not None  # step_refusal said so
            if not app.sticks.active:
                if mode not in tn.HOLDS_ALTITUDE_MODES:
                    app.say("no step: take the sticks first (w/s throttle): in this mode the "
                            "step would also command the throttle", ok=False)  # fmt: skip
                    return
                app.sticks.set_throttle(0.5, now)  # mid stick: hold altitude
                self._own_sticks = True
            app.sticks.hold(self.axis, size / angle_max, now + HOLD_S, now)
            target = max(-angle_max, min(angle_max, size))
        self.test = StepTest(self.axis, size, now, HOLD_S, initial, target, "stick", command, seen)
        self.last_end = None
        app.say(f"{self.axis} step {size:+g}° for {HOLD_S:g} s…")

    def action_push(self) -> None:
        """A torque kick of PUSH_TORQUE_NM on the axis (the sim's disturbance command)."""
        app = self.gcs
        link = app.link
        if app.refuse_in_replay("push") or self._busy():
            return
        with link.lock:
            v = link.state.vehicle
            before = getattr(v, f"{self.axis}_deg") if v is not None else math.nan
        if v is None or not math.isfinite(before):
            app.say("no push: no vehicle attitude", ok=False)
            return
        torque = [0.0, 0.0, 0.0]
        torque[tn.AXES.index(self.axis)] = PUSH_TORQUE_NM
        with link.lock:
            seen = link.result_count
        link.command(CMD_SIM_PUSH, 0, 0, 0, PUSH_S, *torque, label="push")
        now = self.gcs.link.clock()
        self.test = StepTest(self.axis, 0.0, now, HOLD_S, before, before, "push", CMD_SIM_PUSH,
                             seen)  # fmt: skip
        self.last_end = None
        app.say(f"push {PUSH_TORQUE_NM:g} N·m on {self.axis}…")

    # ------------------------------------------------------------------ a test's end
    def _watch_test(self, now: float) -> None:
        """End the running test: at its refusal (the vehicle's ACK), at "no response" (a stick
        step whose target has not moved after NO_RESPONSE_S), or with its figures."""
        test = self.test
        assert test is not None
        link = self.gcs.link
        with link.lock:
            fresh, _ = link.new_results(test.results_seen)
            v = link.state.vehicle
            target = v.history[test.target_signal].since(test.t0_s - st.PRE_S) if v else ([], [])
        refusal = next((r for r in fresh if r.command == test.command and not r.ok), None)
        if test.command and refusal is not None:
            # the app says the refusal (with the vehicle's reason): that line is the end
            self._end_test(Text(f"{test.kind} {test.axis}: refused ({refusal.text})",
                                style="bold red"))  # fmt: skip
            return
        if (test.kind == "stick" and now >= test.t0_s + st.NO_RESPONSE_S
                and not st.target_moved(test, target)):  # fmt: skip
            self._end_test(*self._no_response_text(test, st.no_response(test, target)))
            return
        if now >= test.t0_s + test.hold_s + SETTLE_MARGIN_S:
            self._finish_test()

    def _no_response_text(self, test: StepTest, verdict: NoVerdict) -> tuple[Text, str]:
        """The panel's line (the whole verdict) and the message line's (short: its reason)."""
        line = f"{test.axis} step: {verdict.why}"
        with self.gcs.link.lock:
            v = self.gcs.link.state.vehicle
            ardupilot = v is not None and v.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
            mode = v.mode_name if v is not None else ""
        short = line
        if test.axis == "yaw" and ardupilot and mode not in ("GUIDED", "AUTO"):
            line += f"; ArduPilot yaws to CONDITION_YAW only in GUIDED or AUTO, not {mode}"
            short = "yaw step: no response (ArduPilot: CONDITION_YAW in GUIDED/AUTO only)"
        return Text(line, style="bold red"), short

    def _end_test(self, line: Text, say: str = "") -> None:
        """Stop the running test without figures; ``line`` stays in the result panel, ``say``
        goes to the message line."""
        self.test = None
        self.last_end = line
        self.ended_s = self.gcs.link.clock()
        if self._own_sticks:
            self._own_sticks = False
            self.gcs.release_sticks_now()
        if say:
            self.gcs.say(say, ok=False)
        self.query_one("#result", Static).update(self._result_text(self.gcs.link.clock()))

    def _finish_test(self) -> None:
        test = self.test
        if test is None:
            return
        link = self.gcs.link
        with link.lock:
            v = link.state.vehicle

            def hist(name: str) -> tuple[list[float], list[float]]:
                return v.history[name].since(test.t0_s - st.PRE_S) if v else ([], [])

            rate = hist(test.rate_signal)
            if test.kind == "push":
                verdict = st.judge_push(test, {a: hist(f"{a}_deg") for a in tn.AXES}, rate)
            else:
                verdict = st.judge_step(test, hist(test.signal), hist(test.target_signal), rate)
        if isinstance(verdict, NoVerdict):
            if verdict.no_response and test.kind == "stick":
                self._end_test(*self._no_response_text(test, verdict))
            else:
                what = f"{test.axis} step" if test.kind == "stick" else f"push {test.axis}"
                line = f"{what}: {verdict.why}"
                self._end_test(Text(line, style="bold red"), say=line)
            return
        self._end_test(Text(""))
        self.last_end = None
        self._kind = test.kind
        runs = self.results.setdefault(f"{test.axis} {test.kind}", [])
        runs.append(verdict)
        del runs[:-10]
        self.gcs.say(st.summary(test.axis, verdict), ok=True)
        self.query_one("#result", Static).update(self._result_text(self.gcs.link.clock()))
