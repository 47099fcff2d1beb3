"""The message line and the messages log of the app (a mixin of :class:`gcs.app.GcsApp`):
command results with the vehicle's reason (:mod:`gcs.results`), parameter echoes on the screen
that shows, mission transfer results, the pre-arm re-ask (:mod:`gcs.ready`), and long answers
paged in the log (README "Answers where they were asked")."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from rich.text import Text

from gcs.ready import RUN_PREARM_CHECKS
from gcs.results import REASON_GRACE_S, ShownResult, result_line
from protocol.ground.state import StatusLine

SEVERITY_NOTICE = 5


class MessageLine:
    """See module. The app provides the link, the mission sync, the echo and re-ask state."""

    link: Any
    missions: Any
    param_echoes: Any
    prearm_asker: Any
    size: Any
    report_from: int
    _message: Text
    _message_s: float
    _open_result: ShownResult | None
    _results_seen: int
    _mission_results_seen: int
    ui_clock: Callable[[], float]  # gcs.replay.ReplayControls: the recorded clock in a replay

    def _collect_results(self, now: float) -> None:
        with self.link.lock:
            fresh, self._results_seen = self.link.new_results(self._results_seen)
            mission, self._mission_results_seen = self.missions.new_results(
                self._mission_results_seen
            )
            v = self.link.state.vehicle
            echoes = self.param_echoes.fresh()
            if not self.link.read_only and self.prearm_asker.due(v, now):
                self.link.command(RUN_PREARM_CHECKS, label="pre-arm checks")
            shown = self._open_result
            if shown is not None:  # a refusal's reason may follow its ACK
                line, final = result_line(v, shown.result)
                if final or now > shown.until_s:
                    self._open_result = None
                if final and self._message.plain == shown.line:  # still on the line: complete it
                    self.say(line, ok=False)
            lines = []
            for r in fresh:
                if r.command == RUN_PREARM_CHECKS and v is not None:
                    self.prearm_asker.on_result(v.sysid, r)
                    continue  # its answer is the panel's reasons, not a message
                line, final = result_line(v, r)
                lines.append((line, r.ok))
                if not r.ok and not final:
                    self._open_result = ShownResult(r, r.t_s + REASON_GRACE_S, line)
        for line, ok in lines:
            self.say(line, ok=ok)
        for text, ok in echoes:  # the screen that asked may be another one
            self.say(text, ok=ok)
        for m in mission:  # their text has the vehicle's MAV_MISSION_RESULT and the item
            self.say(m.text, ok=m.ok)

    def note(self, text: str) -> None:
        """A line in the messages log (not from the vehicle): stays, unlike :meth:`say`."""
        with self.link.lock:
            self.link.state.add_log(StatusLine(self.link.clock(), SEVERITY_NOTICE, text, 0))

    def report(self, line: str, log_lines: list[str] | None = None, head: str = "",
               ok: bool | None = None, always_log: bool = False) -> None:  # fmt: skip
        """A possibly long answer: ``line`` on the message line when it fits the terminal;
        else (or with ``always_log``) every one of ``log_lines`` (default: ``line``) goes to the
        messages log (the flight screen pages it with PgUp/PgDn) and the message line says
        ``head`` and where the rest is."""
        fits = len(line) <= max(20, self.size.width - 1)
        if fits and not always_log:
            self.say(line, ok=ok)
            return
        self.report_from = self.link.state.log_count  # the screens show it from its start
        for text in log_lines or [line]:
            self.note(text)
        self.say(line if fits else f"{head or line[:40] + '…'} — all in the messages log "
                 "(flight screen, PgUp/PgDn)", ok=ok)  # fmt: skip

    def say(self, text: str, ok: bool | None = None) -> None:
        style = "green" if ok else ("bold red" if ok is False else "default")
        self._message = Text(text, style=style)
        self._message_s = self.ui_clock()
