"""The ground station in a replay (``quadpilot gcs --replay FILE.tlog``), as MAVProxy's and
QGroundControl's log replays behave: read-only (every command is refused with one line; nothing
is sent, nothing waits for an answer), on the recorded clock, with pause, seek, speed, a
progress bar and an end (:mod:`protocol.ground.replay` plays the file).

Keys, none of them bound in a live session (so no key a pilot knows does something else):
``P`` pause/resume, ``<`` ``>`` back/forward 10 s, ``{`` ``}`` slower/faster (0.5, 1, 2, 4, 10 ×),
``M`` the next mode change, ``S`` the next STATUSTEXT; on the command line ``:seek``, ``:speed``
and ``:pause`` (:mod:`gcs.cmdline_replay`). The link line starts with the replay's state, speed,
the recorded time of day, a progress bar and the position / duration.
"""

from __future__ import annotations

import time
from datetime import datetime
from typing import TYPE_CHECKING, Any

from rich.text import Text
from textual.binding import Binding

from gcs.cmdline_replay import Pause, ReplayAction, Seek, Speed
from protocol.ground.replay import SEEK_STEP_S, ReplayPlayer

if TYPE_CHECKING:
    from protocol.ground.link import GcsLink

READ_ONLY = "replay: read-only, nothing is sent"
BINDINGS = [  # short labels: at 80 columns the footer has the app's keys to show too
    Binding("P", "replay_pause", "pause", key_display="P"),
    Binding("less_than_sign", f"replay_seek({-SEEK_STEP_S})", "back 10 s", show=False),
    Binding("greater_than_sign", f"replay_seek({SEEK_STEP_S})", "10s", key_display="<>"),
    Binding("left_curly_bracket", "replay_speed(-1)", "slower", show=False),
    Binding("right_curly_bracket", "replay_speed(1)", "×", key_display="{}"),  # the speed
    Binding("M", "replay_next('mode')", "next", key_display="M/S"),  # the next mode change
    Binding("S", "replay_next('text')", "next text", show=False),  # the next STATUSTEXT
]
REPLAY_ACTIONS = frozenset({"replay_pause", "replay_seek", "replay_speed", "replay_next"})
# the app's key actions that would send something: refused (and not in the footer) in a replay
SENDING_ACTIONS = frozenset({"arm", "disarm", "throttle", "stick", "centre", "release_sticks",
                             "mode_key", "mode_list"})  # fmt: skip
BAR_CELLS = 12


def hms(t_s: float) -> str:
    """``1:23`` (m:ss) or ``1:02:03`` (h:mm:ss) of a duration."""
    s = max(0, int(t_s))
    h, rest = divmod(s, 3600)
    return f"{h}:{rest // 60:02d}:{rest % 60:02d}" if h else f"{rest // 60}:{rest % 60:02d}"


def speed_text(speed: float) -> str:
    return "max" if speed == 0.0 else f"{speed:g}×"


def replay_bar(player: ReplayPlayer) -> Text:
    """``▶ REPLAY 1× 14:03:27 ▕█████░░░░░░░▏ 1:23/5:00``: the head of the link line."""
    now_s = player.now_s()
    pos_s, dur_s = max(0.0, now_s - player.t0_s), player.duration_s
    if player.seeking:
        badge, style = "» SEEKING", "bold black on yellow"
    elif player.at_end:
        badge, style = "■ END OF LOG", "bold white on red"
    elif player.paused:
        badge, style = "⏸ PAUSED", "bold black on yellow"
    else:
        badge, style = "▶ REPLAY", "bold black on green"
    t = Text()
    t.append(f" {badge} ", style=style)
    t.append(f" {speed_text(player.speed)} ", style="bold")
    t.append(time.strftime("%H:%M:%S", time.localtime(now_s)) if player.count else "--:--:--",
             style="bold")  # fmt: skip
    filled = round(BAR_CELLS * pos_s / dur_s) if dur_s > 0 else BAR_CELLS
    t.append(" ▕" + "█" * filled + "░" * (BAR_CELLS - filled) + "▏ ")
    t.append(f"{hms(pos_s)}/{hms(dur_s)} ")
    return t


def refused_keys(bindings: list[Any]) -> dict[str, str]:
    """The keys of the app's sending actions (``bindings``: the app's BINDINGS) → what the
    refusal names (``A: arm``, ``up: pitch``)."""
    keys: dict[str, str] = {}
    for b in bindings:
        name = b.action.split("(")[0] if isinstance(b, Binding) else ""
        if name in SENDING_ACTIONS:
            what = b.description or name.replace("_", " ")
            keys.update((k.strip(), f"{k.strip()}: {what}") for k in b.key.split(","))
    return keys


class ReplayControls:
    """What :class:`gcs.app.GcsApp` does in a replay (see module); a mixin of the app."""

    if TYPE_CHECKING:
        link: GcsLink

        def say(self, text: str, ok: bool | None = None) -> None: ...
        def run_worker(self, work: Any, **kw: Any) -> Any: ...
        def call_from_thread(self, callback: Any, *args: Any) -> Any: ...
        async def run_action(self, action: str) -> bool: ...

    @property
    def player(self) -> ReplayPlayer | None:
        return self.link.replay  # type: ignore[return-value]

    def check_action(self, action: str, parameters: tuple[object, ...]) -> bool | None:
        """Replay keys only in a replay; the sending keys only live (Textual hides a False)."""
        if action in REPLAY_ACTIONS:
            return self.link.read_only
        return not (self.link.read_only and action in SENDING_ACTIONS)

    def refuse_in_replay(self, what: str = "") -> bool:
        """In a replay: say so (one line) and return True; live: False."""
        if not self.link.read_only:
            return False
        self.say(READ_ONLY + (f" ({what})" if what else ""), ok=False)
        return True

    async def run_palette_action(self, action: str) -> None:
        """The command palette's key actions: refused in a replay as their keys are."""
        if action in SENDING_ACTIONS and self.refuse_in_replay(action.replace("_", " ")):
            return
        await self.run_action(action)

    def replay_text(self) -> Text | None:
        p = self.player
        return replay_bar(p) if p is not None else None

    def _where(self, p: ReplayPlayer, offset_s: float) -> str:
        return f"{hms(offset_s)} ({time.strftime('%H:%M:%S', time.localtime(p.t0_s + offset_s))})"

    # ------------------------------------------------------------------ keys
    def action_replay_pause(self) -> None:
        p = self.player
        if p is None:
            return
        paused = p.toggle_pause()
        at = self._where(p, p.position_s())
        self.say(f"replay paused at {at}" if paused else f"replay playing at "
                 f"{speed_text(p.speed)} from {at}")  # fmt: skip

    def action_replay_seek(self, delta_s: float) -> None:
        p = self.player
        if p is not None:
            self.say(f"replay: to {self._where(p, p.seek_by(delta_s))}")

    def action_replay_speed(self, steps: int) -> None:
        p = self.player
        if p is not None:
            self.say(f"replay speed {speed_text(p.step_speed(steps))}")

    def action_replay_next(self, what: str) -> None:
        """Seek to the next mode change or STATUSTEXT (the file is searched off the UI
        thread; the line says where it went, or that there is none)."""
        p = self.player
        if p is None:
            return
        with self.link.lock:
            v = self.link.state.vehicle
            sysid, mode = (v.sysid, v.custom_mode) if v is not None else (None, None)
        name = "mode change" if what == "mode" else "message"

        def find() -> None:
            index = p.next_mode_change(sysid, mode) if what == "mode" else p.next_statustext()
            if index is None:
                self.call_from_thread(self.say, f"replay: no {name} after "
                                      f"{self._where(p, p.position_s())}", False)  # fmt: skip
                return
            offset_s = p.seek_to_index(index)
            self.call_from_thread(self.say, f"replay: next {name} at {self._where(p, offset_s)}")

        self.run_worker(find, thread=True, group="replay-find", exclusive=True)

    # ------------------------------------------------------------------ the command line
    def replay_command(self, a: ReplayAction) -> None:
        p = self.player
        if p is None:
            self.say("seek, speed and pause work in a replay: quadpilot gcs --replay FILE.tlog",
                     ok=False)  # fmt: skip
            return
        if isinstance(a, Pause):
            self.action_replay_pause()
        elif isinstance(a, Speed):
            p.set_speed(a.speed)
            self.say(f"replay speed {speed_text(a.speed)}")
        elif isinstance(a, Seek):
            if a.kind in ("mode", "text"):
                self.action_replay_next(a.kind)
            elif a.kind == "by":
                self.action_replay_seek(a.value_s)
            elif a.kind == "to":
                self.say(f"replay: to {self._where(p, p.seek_to_s(a.value_s))}")
            else:
                self._seek_clock(p, a.value_s)

    def _seek_clock(self, p: ReplayPlayer, day_s: float) -> None:
        """To a time of day (local, as the message log shows it), on the log's first day or
        the next (a log across midnight)."""
        start = datetime.fromtimestamp(p.t0_s).replace(hour=0, minute=0, second=0, microsecond=0)
        for day in (0, 1):
            t_s = start.timestamp() + day * 86400 + day_s
            if p.t0_s - 0.5 <= t_s <= p.t0_s + p.duration_s + 0.5:
                self.say(f"replay: to {self._where(p, p.seek_to_s(t_s - p.t0_s))}")
                return
        first = time.strftime("%H:%M:%S", time.localtime(p.t0_s))
        last = time.strftime("%H:%M:%S", time.localtime(p.t0_s + p.duration_s))
        self.say(f"replay: {hms(day_s)} is not in this log ({first}–{last})", ok=False)
