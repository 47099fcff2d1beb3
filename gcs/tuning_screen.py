"""The tuning screen: one axis's setpoint vs. actual (angle or rate) plotted live, that axis's
gains with ``+``/``-`` steps, and step tests whose figures are shown beside the previous run's
(:mod:`gcs.step_tests`: a stick step is judged against the vehicle's ATTITUDE_TARGET, a push as
the push scenario reports it; :mod:`gcs.step_runner` runs them). A test the vehicle refuses
(its ACK) ends at the refusal; a stick step whose target has not moved after ``NO_RESPONSE_S``
ends as "no response".

While the screen is open ATTITUDE and ATTITUDE_TARGET are asked for at ``PLOT_STREAM_HZ``
(SET_MESSAGE_INTERVAL); closing it restores :data:`protocol.ground.link.STREAMS_HZ`. The plot is redrawn by
the screen's own timer (``PLOT_HZ``); the text panels by the app's ``update_view`` (10 Hz).

Keys: ``[``/``]`` axis, ``g`` angle/rate, ``j``/``k`` pick a gain, ``+``/``=``/``-`` step it,
``enter`` stick step, ``i`` push (sim), ``esc`` back; the app's keys (sticks, modes, ``:``) work.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, ClassVar

from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal, Vertical
from textual.css.query import NoMatches
from textual.screen import Screen
from textual.widgets import Input, Static
from textual_plotext import PlotextPlot

from gcs import step_tests as st
from gcs import tuning as tn
from gcs.flight_screen import FlightScreen, last_message, vehicle_line
from gcs.layout import TooSmall
from gcs.step_runner import StepTestRunner
from gcs.step_tests import PushResult, StepResult, StepTest
from gcs.widgets.footer import KeyFooter
from gcs.widgets.panel import TextPanel
from gcs.widgets.typed_input import TypedInput
from protocol.ground.link import STREAMS_HZ, mavlink
from protocol.ground.param_client import PENDING
from protocol.ground.state import GroundState, VehicleView

if TYPE_CHECKING:
    from gcs.app import GcsApp

PLOT_HZ = 25.0
PLOT_SPAN_S = 10.0
PLOT_STREAM_HZ = 50.0
PLOT_MSGS = (mavlink.MAVLINK_MSG_ID_ATTITUDE, mavlink.MAVLINK_MSG_ID_ATTITUDE_TARGET)
DEFAULT_STEP_DEG = 10.0


class TuningScreen(StepTestRunner, Screen):
    """See the module."""

    DEFAULT_CSS = """
    TuningScreen { layout: vertical; }
    TuningScreen #vehicle { height: 1; background: $boost; }
    #head { height: 1; }
    #main { height: 1fr; }
    #plot { width: 1fr; min-width: 30; border: round $primary; }
    #side { width: 36; }
    #gains { height: auto; border: round $primary; padding: 0 1; }
    #result { height: 1fr; min-height: 7; border: round $primary; padding: 0 1; }
    #message { height: 1; color: $warning; }
    TuningScreen #cmdline { dock: bottom; height: 1; border: none; display: none; }
    TuningScreen #cmdline.open { display: block; }
    TuningScreen.-w-medium #side { width: 30; }
    TuningScreen.-w-narrow #main { layout: vertical; }
    TuningScreen.-w-narrow #plot { width: 1fr; min-width: 0; min-height: 6; }
    TuningScreen.-w-narrow #side { width: 1fr; height: auto; }
    TuningScreen.-w-narrow #result, TuningScreen.-h-short #result { display: none; }
    TuningScreen.-h-short.-w-narrow #plot { display: none; }
    """
    AUTO_FOCUS = "#plot"  # not the hidden command line: it would swallow the keys
    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("escape", "back", "back"),
        Binding("left_square_bracket", "axis(-1)", "axis", show=False),
        Binding("right_square_bracket", "axis(1)", "axis", key_display="[ ]"),
        Binding("g", "toggle_view", "angle/rate"),
        Binding("j", "select(1)", "gain↓", show=False),
        Binding("k", "select(-1)", "gain↑", show=False),
        Binding("plus,equals_sign", "gain(1)", "gain", key_display="+/-"),
        Binding("minus", "gain(-1)", "gain", show=False),
        Binding("enter", "stick_step", "step"),
        Binding("i", "push", "push"),
    ]

    def __init__(self) -> None:
        super().__init__()
        self.axis = "roll"
        self.view = "angle"
        self.selected = 0
        self.size_deg = DEFAULT_STEP_DEG
        self.test: StepTest | None = None
        self.results: dict[str, list[StepResult | PushResult]] = {}  # "roll stick" → runs
        self.last_end: Text | None = None  # how the last test ended when it gave no figures
        self.ended_s = math.nan  # when the last test ended (the link's clock)
        self._own_sticks = False  # the step test turned the keyboard sticks on
        self._gains: list[str] = []
        self._plot_key: tuple = ()
        self._kind = "stick"  # the kind of test whose runs the panel shows
        self.plot_frames = 0  # plot redraws so far (gcs.bench's gcs_plot_fps counts them)

    @property
    def gcs(self) -> GcsApp:
        return self.app  # type: ignore[return-value]

    def compose(self) -> ComposeResult:
        yield TextPanel(id="vehicle")
        yield Static(id="head")
        with Horizontal(id="main"):
            plot = PlotextPlot(id="plot")
            plot.can_focus = True
            yield plot
            with Vertical(id="side"):
                yield Static(id="gains")
                yield Static(id="result")
        yield Static(id="message")
        yield TypedInput(placeholder=": command (help lists them, esc closes)", id="cmdline")
        yield KeyFooter()
        yield TooSmall()

    # ------------------------------------------------------------------ lifecycle
    def on_mount(self) -> None:
        self.query_one("#result").border_title = "step test"
        self._titles()
        for msgid in PLOT_MSGS:
            self._set_interval(msgid, PLOT_STREAM_HZ)
        self.set_interval(1.0 / PLOT_HZ, self.refresh_plot)
        self.refresh_plot()

    def on_unmount(self) -> None:
        for msgid in PLOT_MSGS:
            self._set_interval(msgid, STREAMS_HZ.get(msgid, 10.0))
        if self._own_sticks:
            self.gcs.release_sticks_now()

    def _set_interval(self, msgid: int, hz: float) -> bool:
        """SET_MESSAGE_INTERVAL, sent once and not tracked: the link treats every ACK of
        this command as a stream-setup answer, so a tracked one would end in "no answer"."""
        link = self.gcs.link
        with link.lock:
            v = link.state.vehicle
            if v is None:
                return False
            target = (v.sysid, v.compid)
        return link.send_message_interval(target, msgid, hz)

    def _titles(self) -> None:
        self.query_one("#plot").border_title = f"{self.axis} {self.view}: target vs actual"
        self.query_one("#gains").border_title = f"{self.axis} gains (j/k +/-)"

    # ------------------------------------------------------------------ plot (own timer)
    def refresh_plot(self) -> None:
        """Redraw the plot when new telemetry came (else twice a second, so it still scrolls);
        finish a step test whose time is up."""
        try:
            plot = self.query_one(PlotextPlot)
        except NoMatches:  # the screen is being torn down
            return
        link = self.gcs.link
        now = self.gcs.link.clock()
        actual, target, unit = tn.plot_signals(self.axis, self.view)
        t0, bins = now - PLOT_SPAN_S, max(10, plot.size.width)
        with link.lock:
            v = link.state.vehicle
            ha = v.history[actual] if v is not None else None
            ht = v.history[target] if v is not None else None
            last = (ha.t_s[-1] if ha and ha.t_s else 0.0, ht.t_s[-1] if ht and ht.t_s else 0.0)
            key = (self.axis, self.view, *last, self.test, plot.size, int(now * 2))
            if key == self._plot_key:
                data = None
            else:
                data = [
                    tn.decimate(*h.since(t0), t0, now, bins) if h else ([], []) for h in (ha, ht)
                ]
        if self.test is not None:
            self._watch_test(now)
        if data is None:
            return
        self._plot_key = key
        plt = plot.plt
        plt.clear_data()
        plt.clear_figure()
        finite = data[0][1] + data[1][1]
        for (ts, ys), color, label in zip(data[::-1], ("yellow", "cyan"), ("target", "actual"),
                                          strict=True):  # fmt: skip
            if ts:
                plt.plot([t - now for t in ts], ys, marker="braille", color=color, label=label)
        if self.test is not None:
            plt.vline(self.test.t0_s - now, "red")
        plt.xlim(-PLOT_SPAN_S, 0.0)
        lo, hi = (min(finite), max(finite)) if finite else (-1.0, 1.0)
        pad = max(1.0, 0.1 * (hi - lo))
        plt.ylim(lo - pad, hi + pad)
        plt.xlabel(f"s · {unit}")
        plot.refresh()
        self.plot_frames += 1

    # ------------------------------------------------------------------ panels (app, 10 Hz)
    def update_view(self, state: GroundState, url: str, status: str, sticks: tuple, now_s: float,
                    message: Text | str) -> None:  # fmt: skip
        """Copy what the panels show from ``state`` (the caller holds the link's lock)."""
        v = state.vehicle
        if not self.is_mounted or not self.query("#head"):
            return  # being torn down
        link_url = self.gcs.link.url  # a replay's bar (url) is on the head line, not twice
        self.query_one("#vehicle", TextPanel).update(vehicle_line(state, link_url, status, now_s))
        self.query_one("#head", Static).update(self._head(v, url, status, now_s))
        self.query_one("#gains", Static).update(self._gain_text())
        self.query_one("#result", Static).update(self._result_text(now_s))
        self.query_one("#message", Static).update(last_message(message, state, FlightScreen.stamp))

    def _head(self, v: VehicleView | None, url: str, status: str, now_s: float) -> Text:
        t = Text()
        if v is None:
            return t  # the line above says "no vehicle yet"
        if isinstance(url, Text):  # a replay's bar (gcs.replay); armed and mode: the line above
            t.append_text(url)
        t.append(f" {self.axis.upper()} {self.view} ", style="bold cyan")
        t.append(
            f"· att {tn.rate_hz(v.history['roll_deg'].t_s, now_s):.0f} Hz · step {self.size_deg:g}°"
        )
        return t

    def _gain_text(self) -> Text:
        params = self.gcs.params
        self._gains = names = tn.gains_for(self.axis, params.names())
        if not names and params.downloading:
            return Text(f"parameters: {100 * params.progress:.0f} %…", style="yellow")
        self.selected = min(self.selected, max(0, len(names) - 1))
        return tn.gain_panel(names, params.get, params.changes, self.selected)

    def _result_text(self, now_s: float) -> Text:
        t = Text()
        test = self.test
        if test is not None:
            left = max(0.0, test.t0_s + test.hold_s - now_s)
            t.append(f"{test.kind} {test.axis} running… {left:.1f} s\n", style="bold yellow")
        elif self.last_end is not None:
            t.append_text(self.last_end)
            t.append("\n")
        runs = self.results.get(f"{self.axis} {self._kind}") or next(
            (r for k, r in self.results.items() if k.startswith(self.axis)), []
        )
        if not runs:
            if test is None and self.last_end is None:
                t.append("enter: stick step (armed,\nSTABILIZE/ALT_HOLD-like mode)\n"
                         "i: push (sim)  :step N sets size", style="dim")  # fmt: skip
            return t
        cur = runs[-1]
        prev = runs[-2] if len(runs) > 1 else None
        what = "push" if cur.kind == "push" else "step"
        t.append(f"{what} #{len(runs)} · {cur.n_samples} samples\n", style="bold")
        t.append("\n".join(st.format_comparison(cur, prev, self.view)))
        return t

    # ------------------------------------------------------------------ actions
    def set_axis(self, axis: str) -> None:
        """Show ``axis`` ("roll", "pitch" or "yaw")."""
        if axis not in tn.AXES:
            self.gcs.say(f"unknown axis {axis}", ok=False)
            return
        self.axis = axis
        self.selected = 0
        if self.is_mounted:  # ``tune AXIS`` calls this right after pushing the screen
            self._titles()
            self.refresh_plot()

    def action_axis(self, step: int) -> None:
        self.set_axis(tn.AXES[(tn.AXES.index(self.axis) + step) % len(tn.AXES)])

    def action_toggle_view(self) -> None:
        self.view = "rate" if self.view == "angle" else "angle"
        self._titles()
        self.refresh_plot()

    def action_select(self, step: int) -> None:
        if self._gains:
            self.selected = (self.selected + step) % len(self._gains)
        self.query_one("#gains", Static).update(self._gain_text())

    def action_gain(self, direction: int) -> None:
        app = self.gcs
        params = app.params
        with app.link.lock:
            names = tn.gains_for(self.axis, params.names())
            if not names:
                app.say(f"no {self.axis} gains known for this vehicle", ok=False)
                return
            name = names[min(self.selected, len(names) - 1)]
            info = params.get(name)
            if info is None:  # gains_for names only parameters the vehicle reported
                return
            pending = next((c for c in reversed(params.changes)
                            if c.name == name and c.state is PENDING), None)  # fmt: skip
            base = pending.requested if pending is not None else info.value
            new = tn.step_gain(base, direction, info.min, info.max)
        if new == base:
            app.say(f"{name} is at its limit ({base:g})", ok=False)
            return
        app.runner.param_set(name, new)
        self.query_one("#gains", Static).update(self._gain_text())

    def action_back(self) -> None:
        box = self.query_one("#cmdline", Input)
        if box.has_class("open") or self.focused is box:  # esc closes the command line first
            box.remove_class("open")
            self.query_one("#plot").focus()
            return
        self.gcs.pop_screen()
