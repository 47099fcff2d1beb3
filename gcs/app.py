"""``quadpilot gcs``: the terminal ground station (Textual).

The app owns a :class:`protocol.ground.link.GcsLink` (the link thread), the keyboard sticks and the
parameter client, and refreshes the screens from the link's state on a timer (``REFRESH_HZ``);
no widget ever waits for the link. Keys are the app's, so they work on every screen; the ":"
command line (:mod:`gcs.cmdline`) and Textual's command palette (ctrl+p) reach every action.
A replay (``--replay FILE``) is read-only and has its own keys (:mod:`gcs.replay`).
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import signal
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import ClassVar

from rich.text import Text
from textual.app import App, ScreenStackError
from textual.binding import Binding, BindingType
from textual.css.query import NoMatches
from textual.screen import ModalScreen
from textual.widgets import Input

from gcs import layout
from gcs.app_messages import MessageLine
from gcs.commands import CommandRunner
from gcs.flight_screen import FlightScreen
from gcs.palette import GcsCommands
from gcs.ready import PrearmAsker
from gcs.replay import BINDINGS as REPLAY_BINDINGS
from gcs.replay import ReplayControls, refused_keys
from gcs.results import ParamEchoes, ShownResult
from gcs.stick_control import StickControl
from gcs.sticks import SEND_HZ, KeyboardSticks
from protocol.ground.link import GcsLink, mavlink
from protocol.ground.mission_sync import MissionSync
from protocol.ground.mode_tables import ModeEntry, assign_keys, table_for
from protocol.ground.param_client import ParamClient

REFRESH_HZ = 10.0
PARAM_TICK_HZ = 10.0
MESSAGE_HOLD_S = 8.0
TERMINAL_LOST_EXIT_S = 2.0
VERSION_WAIT_S = 1.5  # wait this long for AUTOPILOT_VERSION before the parameter download
ARDUPILOT = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA


class GcsApp(ReplayControls, MessageLine, App):
    """The ground station (see module)."""

    TITLE = "quadpilot gcs"
    COMMANDS = App.COMMANDS | {GcsCommands}
    CSS = layout.APP_CSS
    HORIZONTAL_BREAKPOINTS = layout.HORIZONTAL_BREAKPOINTS  # the screens' size classes
    VERTICAL_BREAKPOINTS = layout.VERTICAL_BREAKPOINTS
    # the footer's order (gcs/widgets/footer.py): most important first, quit always shown
    FOOTER_PRIORITY = (*(b.action for b in REPLAY_BINDINGS),  # only in a replay: lead then
                       "arm", "disarm", "mode_list", "throttle(1)", "release_sticks",
                       "command_line", "params", "tuning", "map")  # fmt: skip
    BINDINGS: ClassVar[list[BindingType]] = [
        *REPLAY_BINDINGS,  # shown and active only in a replay (first: they lead the footer)
        Binding("A", "arm", "arm", key_display="A"),
        Binding("D", "disarm", "disarm", key_display="D"),
        Binding("w", "throttle(1)", "throttle", key_display="w/s"),
        Binding("s", "throttle(-1)", "throttle", show=False),
        Binding("a", "stick('yaw', -1)", "yaw", show=False),
        Binding("d", "stick('yaw', 1)", "yaw", show=False),
        Binding("up", "stick('pitch', -1)", "pitch", show=False),
        Binding("down", "stick('pitch', 1)", "pitch", show=False),
        Binding("left", "stick('roll', -1)", "roll", show=False),
        Binding("right", "stick('roll', 1)", "roll", show=False),
        Binding("space", "centre", "centre", show=False),
        Binding("x", "release_sticks", "release"),
        Binding("m", "mode_list", "modes"),
        # priority: the line opens as ":" arrives, so the keys typed right after are its text
        # (not sticks or screens); in a text field ":" is text (check_action)
        Binding("colon", "command_line", "command", key_display=":", priority=True),
        Binding("p", "params", "params"),
        Binding("t", "tuning", "tune"),
        Binding("g", "map", "map"),
        Binding("v", "pick_vehicle", "vehicle", show=False),
        Binding("q", "quit", "quit"),
        *(Binding(str(n), f"mode_key('{n}')", show=False) for n in range(1, 10)),
    ]

    def __init__(self, link: GcsLink, logs_note: str = "") -> None:
        super().__init__()
        self.link = link
        self.sticks = KeyboardSticks()
        self.stick_control = StickControl(self)  # throttle model, countdown, x / q questions
        self.params = ParamClient()
        self.runner = CommandRunner(self)
        self.missions = MissionSync(link)  # a link listener: transfers run in its loop
        self._mission_results_seen = 0
        self.logs_note = logs_note
        self._message: Text = Text(logs_note, style="dim")
        # the message line's hold runs on the wall clock in a replay (paused, 10×, seeks)
        self.ui_clock: Callable[[], float] = time.monotonic if link.read_only else link.clock
        self._message_s = self.ui_clock()
        self._results_seen = 0
        self._open_result: ShownResult | None = None  # refused, its reason not yet heard
        self.prearm_asker = PrearmAsker()  # "why not ready?" asks the vehicle again
        self.param_echoes = ParamEchoes()
        self.report_from = -1  # the log count of a long answer's first line (report)
        self._sticks_sent_active = False
        self._param_vehicle: int | None = None
        self.watchers: list[Callable[[], None]] = []  # called on the refresh timer
        link.listeners.append(self._on_link_message)
        link.reset_listeners.append(self._on_link_reset)

    # ------------------------------------------------------------------ lifecycle
    def on_mount(self) -> None:
        self.push_screen(FlightScreen())
        self.set_interval(1.0 / REFRESH_HZ, self.refresh_view)
        self.set_interval(1.0 / SEND_HZ, self.send_sticks)
        self.set_interval(1.0 / PARAM_TICK_HZ, self.tick_params)
        self.set_interval(1.0 / PARAM_TICK_HZ, self.tick_missions)
        if not self.link._thread.is_alive():
            self.link.start()
        # Textual sets no SIGHUP handler: a lost terminal (an SSH drop) would kill the process
        # with the sticks still overridden. Release them first, then quit as usual.
        with contextlib.suppress(NotImplementedError, RuntimeError, ValueError):
            asyncio.get_running_loop().add_signal_handler(signal.SIGHUP, self._terminal_lost)

    def _terminal_lost(self) -> None:
        """The sticks go back first; then quit. Textual's shutdown writes to the terminal that
        is gone and can hang there: if it has not finished in TERMINAL_LOST_EXIT_S, close the
        link (the .tlog is flushed) and end the process."""
        self.release_sticks_now()
        self.exit()

        def force_exit() -> None:
            self.link.stop()
            os._exit(0)

        timer = threading.Timer(TERMINAL_LOST_EXIT_S, force_exit)
        timer.daemon = True  # a clean exit does not wait for it
        timer.start()

    def on_unmount(self) -> None:
        self.release_sticks_now()
        self.link.stop()

    # ------------------------------------------------------------------ link → model
    def _on_link_message(self, msg: object, now_s: float) -> None:
        """In the link thread (lock held): parameters go to the client."""
        if msg.get_type() != "PARAM_VALUE":  # type: ignore[attr-defined]
            return
        v = self.link.state.vehicle
        if v is None or msg.get_srcSystem() != v.sysid:  # type: ignore[attr-defined]
            return
        m = msg
        self.params.on_param_value(m.param_id, m.param_value, m.param_type, m.param_count,  # type: ignore[attr-defined]
                                   m.param_index, now_s)  # type: ignore[attr-defined]  # fmt: skip

    def _on_link_reset(self) -> None:
        """In the link thread (lock held): a replay went back; its parameters come again."""
        self.params = ParamClient()

    def tick_params(self) -> None:
        if self.link.read_only:
            return  # a replay asks nothing: its parameters are the recorded PARAM_VALUEs
        now = self.link.clock()
        with self.link.lock:
            v = self.link.state.vehicle
            if v is None:
                return
            if self._param_vehicle != v.sysid:  # a new vehicle: fetch its parameters
                if not v.version_known and now - v.first_heartbeat_s < VERSION_WAIT_S:
                    return  # who it is decides what we know about its parameters
                self._param_vehicle = v.sysid
                self.params = ParamClient(self.runner.known_params(v))
                self.runner.send_param_requests(self.params.start_download(now))
                return
            requests = self.params.tick(now)
        self.runner.send_param_requests(requests)

    def tick_missions(self) -> None:
        self.missions.tick(self.link.clock())

    # ------------------------------------------------------------------ model → screen
    def refresh_view(self) -> None:
        for watch in self.watchers:
            watch()
        now = self.link.clock()
        self._collect_results(now)
        if self.ui_clock() - self._message_s > MESSAGE_HOLD_S:
            self._message = Text("")
        message = self._message
        with self.link.lock:
            running = self.missions.progress()
        if running is not None:
            message = transfer_text(*running)
        try:
            screen = self.screen
        except ScreenStackError:  # quitting: the screens are gone, the timer not yet
            return
        self.stick_control.tick(now)
        shown = [screen]
        if isinstance(screen, ModalScreen) and len(self.screen_stack) > 1:
            shown.insert(0, self.screen_stack[-2])  # a dialog's edges show the screen under it
        sticks = (*self.sticks.values(now), self.sticks.active, self.sticks.model_label)
        url = self.replay_text() or self.link.url  # a replay: its bar (gcs.replay)
        for s in shown:
            update = getattr(s, "update_view", None)
            if update is None:
                continue
            with self.link.lock, contextlib.suppress(NoMatches):  # a screen torn down: nothing
                update(self.link.state, url, self.link.status, sticks, now, message)

    # ------------------------------------------------------------------ sticks
    def send_sticks(self) -> None:
        now = self.link.clock()
        self.stick_control.tick(now)
        if self.sticks.active:
            self.runner.send_sticks(self.sticks, now)
            self._sticks_sent_active = True
        elif self._sticks_sent_active:
            self.release_sticks_now()

    def release_sticks_now(self) -> None:
        """Hand channels 1–4 back to the vehicle's own RC (sent once; also on quit)."""
        self.sticks.release()
        self.runner.send_sticks(self.sticks, self.link.clock())
        self._sticks_sent_active = False

    def action_stick(self, axis: str, direction: float) -> None:
        now = self.link.clock()
        self.stick_control.tick(now)  # the throttle model of the mode flown now
        self.sticks.press(axis, direction, now)

    def action_throttle(self, steps: int) -> None:
        now = self.link.clock()
        self.stick_control.tick(now)
        self.sticks.throttle_by(steps, now)

    def action_centre(self) -> None:
        self.sticks.centre()

    def action_release_sticks(self) -> None:
        self.stick_control.release()  # in the air: asks first

    async def action_quit(self) -> None:
        self.stick_control.quit()  # armed in the air: asks first

    # ------------------------------------------------------------------ vehicle actions
    def action_arm(self) -> None:
        self.runner.arm(force=False)

    def action_disarm(self) -> None:
        self.runner.disarm(force=False)

    def mode_entries(self) -> list[ModeEntry]:
        with self.link.lock:
            v = self.link.state.vehicle
            if v is None:
                return []
            if v.modes.complete:
                return assign_keys(v.modes.entries())
            return assign_keys(table_for(v.autopilot, v.mav_type))

    def action_mode_key(self, key: str) -> None:
        for e in self.mode_entries():
            if e.key == key:
                self.runner.set_mode(e)
                return
        self.say(f"no mode on key {key}")

    def action_mode_list(self) -> None:
        from gcs.picker import ModePicker

        entries = self.mode_entries()
        if not entries:
            self.say("this vehicle offers no mode list")
            return
        with self.link.lock:
            v = self.link.state.vehicle
            current = v.mode_name if v is not None else ""

        def picked(name: str | None) -> None:
            entry = next((e for e in entries if e.name == name), None)
            if entry is not None:
                self.runner.set_mode(entry)

        self.push_screen(ModePicker(entries, current), picked)

    def check_action(self, action: str, parameters: tuple[object, ...]) -> bool | None:
        if action == "command_line" and isinstance(self.focused, Input):
            return None  # ":" typed in a text field is text
        return super().check_action(action, parameters)  # the replay's rules

    def action_command_line(self) -> None:
        self.open_command_line("")

    def open_command_line(self, text: str = "") -> None:
        boxes = self.screen.query("#cmdline")
        if not boxes:
            self.say("the : command line is on the flight and tuning screens (esc: back)")
            return
        box = boxes.first(Input)
        box.add_class("open")
        box.value = text
        box.cursor_position = len(text)
        self.screen.set_focus(box)  # at once: keys typed right after land in the box

    def on_input_submitted(self, event: Input.Submitted) -> None:
        if self.submit_now(event.input, event.value):
            event.stop()

    def submit_now(self, box: Input, value: str) -> bool:
        """The ':' line submitted (its Enter, in order with the keys typed after it)."""
        if box.id != "cmdline":
            return False
        line = value.strip()
        box.remove_class("open")
        box.value = ""
        self._leave_command_line()
        if line:
            self.runner.run_line(line)
        return True

    def on_key(self, event) -> None:  # type: ignore[no-untyped-def]
        # Runs before App's own key handler (the bindings): a pick list drops type-ahead it
        # was not seen for (gcs.picker), whichever screen the key was first sent to.
        refuses = getattr(self.screen, "refuses_key", None)
        if refuses is not None and refuses(event):
            event.prevent_default()
            event.stop()
            return
        if (self.link.read_only and event.key in REFUSED_KEYS
                and event.key not in self.screen.active_bindings):  # fmt: skip
            self.refuse_in_replay(REFUSED_KEYS[event.key])  # a flight key: unbound in a replay
            return
        if event.key == "escape":
            boxes = self.screen.query("#cmdline")
            box = boxes.first(Input) if boxes else None
            if box is not None and box.has_class("open"):
                box.remove_class("open")
                self._leave_command_line()
                event.stop()

    def _leave_command_line(self) -> None:
        """Focus back where the screen wants it (nothing, on the flight screen): keys fly."""
        restore = getattr(self.screen, "restore_focus", None)
        if restore is not None:
            restore()
        else:
            self.screen.set_focus(None)

    def action_params(self) -> None:
        from gcs.params_screen import ParamsScreen

        self.push_screen(ParamsScreen())

    def action_tuning(self) -> None:
        from gcs.tuning_screen import TuningScreen

        if not isinstance(self.screen, TuningScreen):
            self.push_screen(TuningScreen())

    def action_map(self) -> None:
        from gcs.map_screen import MapScreen

        if not isinstance(self.screen, MapScreen):
            self.push_screen(MapScreen())

    def action_pick_vehicle(self) -> None:
        from gcs.picker import VehiclePicker

        with self.link.lock:
            n = len(self.link.state.vehicles)
            picker = VehiclePicker(self.link.state, self.link.clock()) if n > 1 else None
        if picker is None:
            self.say("one vehicle on the link" if n else "no vehicle yet")
            return

        def picked(sysid: str | None) -> None:
            if sysid is not None:
                self.runner.pick_vehicle(int(sysid))

        self.push_screen(picker, picked)


REFUSED_KEYS = refused_keys(GcsApp.BINDINGS)


def transfer_text(label: str, done: int, total: int, width_cells: int = 20) -> Text:
    """``upload mission ▕██████░░░░▏ 12/40``: a transfer's progress for the message line."""
    filled = round(width_cells * done / total) if total > 0 else 0
    t = Text(f"{label} ", style="bold")
    t.append("▕" + "█" * filled + "░" * (width_cells - filled) + "▏")
    t.append(f" {done}/{total}" if total > 0 else " …")
    return t


def build_app(url: str, state_dir: Path, replay: Path | None = None, speed: float = 1.0,
              signing_key: bytes | None = None) -> GcsApp:  # fmt: skip
    """The GCS on ``url`` (or replaying ``replay``), recording a .tlog unless replaying;
    ``signing_key``: MAVLink 2 signing from the start (README "Signing")."""
    from protocol.ground.replay import ReplayPlayer
    from protocol.ground.tlog import TlogWriter

    if replay is not None:
        link = GcsLink(url=f"replay {replay}", replay=ReplayPlayer(replay, speed))
        note = f"replaying {replay} (read-only)"
    else:
        tlog = TlogWriter.open(Path(state_dir) / "logs" / time.strftime("%Y-%m-%d"), prefix="")
        link = GcsLink(url=url, tlog=tlog, signing_key=signing_key)
        note = f"recording {tlog.path}"
    return GcsApp(link, note)


def run_app(url: str, state_dir: Path, replay: Path | None = None, speed: float = 1.0,
            signing_key: bytes | None = None) -> int:  # fmt: skip
    build_app(url, state_dir, replay, speed, signing_key).run()
    return 0
