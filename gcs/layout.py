"""Terminal sizes (README "The ground station": any size from MIN_COLS × MIN_ROWS up).

Every screen lays itself out by priority with Textual's breakpoints: the app sets one width
class and one height class on each screen as the terminal is resized (``-w-narrow`` …,
``-h-short`` …) and the screens' CSS drops their lower-priority panels at the smaller ones.
Below MIN_COLS × MIN_ROWS a screen shows only :class:`TooSmall` ("terminal too small", with the
size needed); dialogs over it (confirmations, pick lists) stay as they are.

The order of what goes first is README's: armed state, mode, altitude, battery, link and the
last message are on screen at 60×20; ``q quit`` is always in the footer (gcs/widgets/footer.py).
"""

from __future__ import annotations

from rich.text import Text
from textual.widget import Widget

MIN_COLS = 40
MIN_ROWS = 12

# (from this many cells, class): one of each applies (textual.app.App.HORIZONTAL_BREAKPOINTS)
HORIZONTAL_BREAKPOINTS = [(0, "-w-tiny"), (MIN_COLS, "-w-narrow"), (60, "-w-medium"),
                          (80, "-w-normal"), (120, "-w-wide")]  # fmt: skip
VERTICAL_BREAKPOINTS = [(0, "-h-tiny"), (MIN_ROWS, "-h-short"), (20, "-h-medium"),
                        (24, "-h-normal"), (40, "-h-tall")]  # fmt: skip

# The main screens (not the dialogs over them): below the minimum only TooSmall shows.
MAIN_SCREENS = ("FlightScreen", "ParamsScreen", "TuningScreen", "MapScreen")
_TINY = ", ".join(f"{s}.{c} > *" for s in MAIN_SCREENS for c in ("-w-tiny", "-h-tiny"))
_TINY_SHOWN = ", ".join(f"{s}.{c} > TooSmall" for s in MAIN_SCREENS for c in ("-w-tiny", "-h-tiny"))
APP_CSS = f"""
TooSmall {{ display: none; }}
#link, #vehicle, #head, #mapinfo, #message, #pmessage, #pchange {{
    text-wrap: nowrap; text-overflow: ellipsis; }}
{_TINY} {{ display: none !important; }}
{_TINY_SHOWN} {{ display: block !important; width: 1fr; height: 1fr;
                 content-align: center middle; text-align: center; }}
"""


def too_small_text(cols: int, rows: int) -> Text:
    t = Text("terminal too small\n", style="bold red")
    t.append(f"{cols}×{rows}: the GCS needs at least {MIN_COLS}×{MIN_ROWS}\n")
    t.append("(q quits; the keys still work)", style="dim")
    return t


class TooSmall(Widget):
    """What a main screen shows below the minimum size (see module)."""

    def render(self) -> Text:
        return too_small_text(*self.app.size)

    def on_resize(self) -> None:
        self.refresh()
