"""The operator's main screen: link, GPS, attitude, flight data, motors, sticks, the STATUSTEXT
log and "why not ready?". Everything is read from :class:`protocol.ground.state.GroundState` on a timer; nothing
here waits for the link."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import ClassVar

from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal, Vertical
from textual.screen import Screen
from textual.widgets import RichLog

from gcs.layout import TooSmall
from gcs.ready import SENSOR_NAMES, not_ready_text, waiting_for_sim  # noqa: F401  (re-exported)
from gcs.widgets.footer import KeyFooter
from gcs.widgets.gauges import age_text, battery_text
from gcs.widgets.gps import GpsLine
from gcs.widgets.horizon import NO_ATTITUDE, Horizon
from gcs.widgets.motors import Motors
from gcs.widgets.panel import TextPanel
from gcs.widgets.status_column import HIGH, LOW, MUST, Row, StatusColumn
from gcs.widgets.sticks import Sticks
from gcs.widgets.typed_input import TypedInput
from protocol.ground.gps_state import GpsState
from protocol.ground.link import GCS_COMPID, GCS_SYSID
from protocol.ground.state import GroundState, LinkHealth, StatusLine, VehicleView

SEVERITY_STYLE = {
    0: "bold white on red", 1: "bold red", 2: "bold red", 3: "red", 4: "yellow", 5: "cyan",
    6: "default", 7: "dim",
}  # fmt: skip
AUTOPILOT_NAMES = {3: "ArduPilot", 12: "PX4", 0: "generic", 8: "none"}
BY_US = f" by {GCS_SYSID}/{GCS_COMPID}"  # a vehicle naming who commanded it (README "Signing")
TYPE_NAMES = {2: "quad", 13: "hexa", 14: "octo", 1: "plane", 10: "rover", 3: "coax", 4: "heli"}


def _num(x: float, fmt: str, unit: str = "") -> str:
    return f"{x:{fmt}}{unit}" if isinstance(x, float | int) and math.isfinite(x) else "—"


def link_line(state: GroundState, url: str | Text, status: str, now_s: float) -> Text:
    """The top line: connection (a replay: its bar, :mod:`gcs.replay`), heartbeat age, rate,
    loss, identity."""
    lk = state.link
    v = state.vehicle
    t = Text()
    if isinstance(url, Text):
        t.append_text(url)
    else:
        t.append(f" {url} ", style="bold")
    if v is None:
        t.append(f" {status} · no vehicle yet", style="yellow")
        t.append_text(signing_text(lk))
    else:
        t.append("hb ")
        t.append_text(age_text(v.heartbeat_age_s(now_s)))
        t.append(f" · {lk.rate_hz(now_s):.0f} msg/s · loss {lk.loss_pct:.1f}%")
        t.append_text(signing_text(lk))
        t.append(f" · #{v.sysid} {TYPE_NAMES.get(v.mav_type, f'type {v.mav_type}')}"
                 f" {AUTOPILOT_NAMES.get(v.autopilot, f'ap {v.autopilot}')}")  # fmt: skip
        if len(state.vehicles) > 1:
            t.append(f" · {len(state.vehicles)} vehicles (v: pick)", style="cyan")
    return t


def signing_text(lk: LinkHealth) -> Text:
    """`` · signing: on, 12 rejected`` while the link signs (nothing when it does not)."""
    if not lk.signing:
        return Text("")
    t = Text(" · signing: on", style="green")
    if lk.signing_rejected:
        t.append(f", {lk.signing_rejected} rejected", style="yellow")
    return t


def vehicle_line(state: GroundState, url: str | Text, status: str, now_s: float) -> Text:
    """The top line of the other screens: armed, mode, altitude, battery, then the link (what
    must stay on screen at 60×20, README "The ground station"), most important first; in a
    replay its bar (``url``, :mod:`gcs.replay`) after them."""
    v = state.vehicle
    if v is None:
        return link_line(state, url, status, now_s)
    t = armed_badge(v.armed)
    t.append(f" {v.mode_name}", style="bold")
    t.append(f" · alt {_num(v.alt_m, '.1f', ' m')} · ")
    batt = battery_text(v.battery_v, v.battery_a, v.battery_pct)  # "15.8 V  12.4 A  82 %"
    volts, _, amps_pct = batt.plain.partition("  ")
    t.append(f"{volts} {amps_pct.rpartition('  ')[2]}", style=batt.style)
    t.append(" · hb ")
    t.append_text(age_text(v.heartbeat_age_s(now_s)))
    if isinstance(url, Text):  # a replay: where in the log, rather than the link's figures
        t.append(" ·")
        t.append_text(url)
        return t
    t.append(f" · loss {state.link.loss_pct:.1f}% · #{v.sysid} "
             f"{TYPE_NAMES.get(v.mav_type, f'type {v.mav_type}')}")  # fmt: skip
    return t


def armed_badge(armed: bool) -> Text:
    return (
        Text(" ARMED ", style="bold white on red")
        if armed
        else Text(" DISARMED ", style="bold black on green")
    )


def sticks_row(sticks: tuple) -> Row:
    """The keyboard sticks in one line (the flight column's, when the sticks panel is hidden):
    ``sticks`` as the app passes them (roll, pitch, yaw, throttle 0..1, active[, model])."""
    throttle, active = sticks[3], sticks[4]
    model = f" · {sticks[5]}" if len(sticks) > 5 and sticks[5] else ""
    if not active:
        return Row(HIGH, Text(f"sticks released{model}", style="dim"))
    t = Text("sticks ")
    t.append(" ACTIVE ", style="bold black on bright_green")
    t.append(f" {_num(100.0 * throttle, '.0f', ' %')}{model}")
    return Row(HIGH, t)


def flight_rows(v: VehicleView | None) -> list[Row]:
    """Armed/mode, altitude, climb, heading, speed, throttle, battery: one row a line, each
    with its priority (gcs/widgets/status_column.py: a short panel keeps the MUST rows)."""
    if v is None:
        return [Row(MUST, Text("waiting for a heartbeat…", style="yellow"))]
    head = armed_badge(v.armed)
    head.append(f"  {v.mode_name}", style="bold")
    batt = battery_text(v.battery_v, v.battery_a, v.battery_pct)  # "15.8 V  12.4 A  82 %"
    volts, _, amps_pct = batt.plain.partition("  ")
    volts_row = Text("batt  ")
    volts_row.append(f"{volts:>7}", style=batt.style)
    return [
        Row(MUST, head),
        Row(MUST, Text(f"alt   {_num(v.alt_m, '7.2f', ' m')}")),
        Row(HIGH, Text(f"climb {_num(v.climb_mps, '+7.2f', ' m/s')}")),
        Row(LOW, Text(f"hdg   {_num(v.heading_deg, '7.0f', '°')}")),
        Row(LOW, Text(f"speed {_num(v.groundspeed_mps, '7.1f', ' m/s')}")),
        Row(LOW, Text(f"thr   {_num(v.throttle_pct, '7.0f', ' %')}")),
        Row(MUST, volts_row),
        Row(HIGH, Text("      ").append(amps_pct, style=batt.style)),
    ]


def auto_disarm_text(left_s: float, source: str) -> Text:
    """Landed with the motors armed: the seconds before the vehicle disarms itself."""
    t = Text("auto-disarm in ", style="bold yellow")
    t.append(f"{math.ceil(left_s):.0f} s", style="bold yellow reverse")
    t.append(f"\n(landed; {source})\n" if source else "\n", style="dim")
    return t


def wall_stamp(t_s: float) -> str:
    """Local wall time (HH:MM:SS) of a monotonic time."""
    return time.strftime("%H:%M:%S", time.localtime(time.time() - (time.monotonic() - t_s)))


def recorded_stamp(t_s: float) -> str:
    """Local time (HH:MM:SS) of a time since the epoch (a replay's recorded clock)."""
    return time.strftime("%H:%M:%S", time.localtime(t_s))


def status_line(line: StatusLine, stamp: Callable[[float], str] = wall_stamp) -> Text:
    t = Text(f"{stamp(line.t_s)} ", style="dim")
    text = line.text  # "Mode LOITER by 255/190" (this GCS's ids) → "Mode LOITER by you"
    if BY_US in text:
        text = text.replace(BY_US, " by you")
    t.append(text, style=SEVERITY_STYLE.get(line.severity, "default"))
    return t


def last_message(message: Text | str, state: GroundState,
                 stamp: Callable[[float], str]) -> Text | str:  # fmt: skip
    """The message line of the screens without the log: the GCS's own message while it is held
    (a command's result), else the vehicle's last STATUSTEXT."""
    if str(message) or not state.log:
        return message
    return status_line(state.log[-1], stamp)


class FlightScreen(Screen):
    """The main screen (see module)."""

    AUTO_FOCUS = ""  # nothing focused: every key goes to the app's flight bindings
    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("pageup", "log_page(-1)", "log", key_display="PgUp/PgDn", show=False),
        Binding("pagedown", "log_page(1)", "log", show=False),
    ]
    _log_seen = 0
    _log_width = 0  # the log's width when its lines were written
    _log_state: GroundState | None = None  # a replay's seek back gives the link a new state

    # By priority (gcs/layout.py): the flight column (armed, mode, altitude, battery), the
    # link line, the messages and the message line stay at every size; the motors and sticks
    # go below 80 columns, the attitude below 60, the GPS line below 20 rows, "why not ready?"
    # below 60 columns on short screens.
    DEFAULT_CSS = """
    FlightScreen { layout: vertical; }
    #link { height: 1; background: $boost; }
    #top { height: 3fr; min-height: 13; }
    #horizon { width: 2fr; min-width: 24; border: round $primary; }
    #middle { width: 1fr; min-width: 24; max-width: 48; }
    #motors { height: 1fr; min-height: 8; border: round $primary; }
    #sticks { height: 5; }
    #flight { width: 1fr; min-width: 24; height: 1fr; border: round $primary;
              padding: 0 0 0 1; }  /* inner 21: " DISARMED   STABILIZE" */
    #bottom { height: 2fr; min-height: 4; }
    #log { width: 2fr; border: round $primary; scrollbar-size-vertical: 1; }
    #ready { width: 1fr; min-width: 24; height: 1fr; border: round $primary; padding: 0 1; }
    #message { height: 1; color: $warning; }
    #cmdline { height: 1; border: none; display: none; }
    #cmdline.open { display: block; }
    FlightScreen.-w-medium #middle { display: none; }
    FlightScreen.-w-medium #flight { width: 24; }
    FlightScreen.-w-narrow #horizon, FlightScreen.-w-narrow #middle { display: none; }
    FlightScreen.-w-narrow #ready, FlightScreen.-w-medium #ready { min-width: 18; }
    FlightScreen.-h-medium #top { min-height: 10; }
    FlightScreen.-h-short #top { min-height: 5; }
    FlightScreen.-h-short #bottom { min-height: 3; }
    FlightScreen.-h-short.-w-narrow #ready, FlightScreen.-h-short #gps { display: none; }
    """

    def compose(self) -> ComposeResult:
        yield TextPanel(id="link")
        yield GpsLine(id="gps")
        with Horizontal(id="top"):
            yield Horizon(id="horizon")
            with Vertical(id="middle"):
                yield Motors(id="motors")
                yield Sticks(id="sticks")
            yield StatusColumn(id="flight")
        with Horizontal(id="bottom"):
            yield RichLog(id="log", max_lines=500, wrap=True, markup=False, min_width=20)
            yield TextPanel(id="ready")
        yield TextPanel(id="message")
        yield TypedInput(placeholder=": command (help lists them, esc closes)", id="cmdline")
        yield KeyFooter()
        yield TooSmall()

    def on_mount(self) -> None:
        # the log is read, not navigated: it must not take the arrows (the pitch/roll sticks)
        self.query_one(RichLog).can_focus = False
        self.query_one("#horizon").border_title = "attitude"
        self.query_one("#motors").border_title = "motors"
        self.query_one("#flight").border_title = "flight"
        self.query_one("#log").border_title = "messages"
        self.query_one("#ready").border_title = "why not ready?"
        self._log_seen = 0
        link = getattr(self.app, "link", None)
        if link is not None and link.replay is not None:
            self.stamp = recorded_stamp  # the times the messages were recorded at

    stamp: Callable[[float], str] = staticmethod(wall_stamp)  # tests freeze it

    def action_log_page(self, direction: int) -> None:
        """Page the messages log (long outputs: ``:param show``, ``:mode``, a ``.parm`` load's
        errors); it follows new lines again once paged back to its end."""
        log = self.query_one(RichLog)
        if direction < 0:
            log.auto_scroll = False
            log.scroll_page_up(animate=False)
        else:
            log.scroll_page_down(animate=False)
            log.auto_scroll = log.scroll_y + log.scrollable_content_region.height >= (
                log.virtual_size.height - 1
            )

    def update_view(self, state: GroundState, url: str, status: str, sticks: tuple, now_s: float,
                    message: Text | str) -> None:  # fmt: skip
        """Copy what the widgets show from ``state`` (the caller holds the link's lock)."""
        if not self.is_mounted:
            return
        v = state.vehicle
        self.query_one("#link", TextPanel).update(link_line(state, url, status, now_s))
        self.query_one(GpsLine).show(v.gps if v is not None else GpsState(), now_s)
        hz = self.query_one(Horizon)
        if v is not None:
            hz.roll_deg, hz.pitch_deg, hz.heading_deg = v.roll_deg, v.pitch_deg, v.heading_deg
            hz.no_data_label = "WAITING FOR SIM" if waiting_for_sim(v) else NO_ATTITUDE
            mo = self.query_one(Motors)
            mo.pwm_us, mo.armed = v.servo_pwm_us, v.armed
        st = self.query_one(Sticks)
        st.roll, st.pitch, st.yaw, st.throttle, st.active = sticks[:5]
        st.model = sticks[5] if len(sticks) > 5 else ""
        rows = flight_rows(v)
        if not self.query_one("#middle").display:  # the sticks panel is hidden (narrow)
            rows.append(sticks_row(sticks))
        self.query_one("#flight", StatusColumn).update(rows)
        asker = getattr(self.app, "prearm_asker", None)
        ready = not_ready_text(v, now_s, asker)
        control = getattr(self.app, "stick_control", None)
        left = control.auto_disarm_left_s(now_s) if control is not None else None
        if left is not None:
            ready.append_text(auto_disarm_text(left, control.countdown.source))
        self.query_one("#ready", TextPanel).update(ready)
        log = self.query_one(RichLog)
        width = log.scrollable_content_region.width
        if state is not self._log_state or width != self._log_width:
            # a replay rebuilt its state, or the terminal was resized: write again what the
            # log keeps (wrapped at this width)
            log.clear()
            self._log_state, self._log_width = state, width
            self._log_seen = max(0, state.log_count - len(state.log))
        lines, self._log_seen = state.new_log_lines(self._log_seen)
        first = self._log_seen - len(lines)  # the count of the first of these
        report_from = getattr(self.app, "report_from", -1)  # a long answer's first line
        start_y = None
        for n, line in enumerate(lines, first):
            if n == report_from:
                start_y = len(log.lines)
            log.write(status_line(line, self.stamp), scroll_end=None if start_y is None else False)
        if start_y is not None and len(log.lines) - start_y > log.scrollable_content_region.height:
            # longer than the log shows: from its first line, PgDn for the rest
            log.auto_scroll = False
            log.scroll_to(y=start_y, animate=False, immediate=True)
        self.query_one("#message", TextPanel).update(last_message(message, state, self.stamp))
