"""The ground station's entries in Textual's command palette (ctrl+p): every key action, every
flight mode of the vehicle, and the ":" verbs (which open the command line pre-filled)."""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from typing import TYPE_CHECKING

from textual.command import DiscoveryHit, Hit, Hits, Provider

from gcs import cmdline

if TYPE_CHECKING:
    from gcs.app import GcsApp

ACTIONS: tuple[tuple[str, str, str], ...] = (
    ("Arm", "arm", "arm the vehicle (A)"),
    ("Disarm", "disarm", "disarm the vehicle (D; asks in the air)"),
    ("Release sticks", "release_sticks", "hand channels 1-4 back to the vehicle's RC (x)"),
    ("Centre sticks", "centre", "roll, pitch and yaw to centre (space)"),
    ("Parameters", "params", "the parameter screen (p)"),
    ("Tuning", "tuning", "the tuning screen (t)"),
    ("Map", "map", "the mission map (g)"),
    ("Next vehicle", "pick_vehicle", "select the next vehicle on the link (v)"),
    ("Quit", "quit", "quit, releasing the sticks (q)"),
)


class GcsCommands(Provider):
    def _entries(self) -> list[tuple[str, Callable[[], object], str]]:
        app: GcsApp = self.app  # type: ignore[assignment]
        out: list[tuple[str, Callable[[], object], str]] = [
            (name, partial(app.run_palette_action, action), text) for name, action, text in ACTIONS
        ]
        for e in app.mode_entries():
            out.append((f"Mode {e.name}", partial(app.runner.set_mode, e),
                        f"switch to {e.name}" + (f" ({e.key})" if e.key else "")))  # fmt: skip
        for verb, text in cmdline.HELP.items():
            out.append((f":{verb}", partial(app.open_command_line, verb + " "), text))
        return out

    async def discover(self) -> Hits:
        for name, callback, text in self._entries():
            yield DiscoveryHit(name, callback, help=text)

    async def search(self, query: str) -> Hits:
        matcher = self.matcher(query)
        for name, callback, text in self._entries():
            score = max(matcher.match(name), matcher.match(text) * 0.5)
            if score > 0:
                yield Hit(score, matcher.highlight(name), callback, help=text)
