"""``:wp list`` / ``:fence list``: the vehicle's list as last downloaded, one item a line, in a
scrollable table over the current screen (the arrows scroll it, esc closes it). The item the
vehicle flies to is marked ``▶``."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, ClassVar

from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Vertical
from textual.screen import ModalScreen
from textual.widgets import DataTable, Static

from gcs.flight_screen import vehicle_line
from gcs.widgets.panel import TextPanel
from protocol.mission import GLOBAL_FRAMES, MissionItem
from protocol.mission_transfer import command_name

if TYPE_CHECKING:
    from protocol.ground.state import GroundState

COLUMNS = ("", "#", "command", "lat", "lon", "alt m", "params")
FRAME_NAMES = {0: "AMSL", 3: "rel", 5: "AMSL", 6: "rel", 2: "", 10: "terrain", 11: "terrain"}


def _p(x: float) -> str:
    return "—" if math.isnan(x) else f"{x:g}"


def item_row(it: MissionItem, current_seq: int, home_first: bool = True) -> tuple[str, ...]:
    """One line of the table: mark, seq, command (``home`` for a mission's item 0), position
    (or blank), altitude (0.1 m) and frame, the four params."""
    mark = "▶" if it.seq == current_seq else ""
    z = f"{round(it.z, 1):g}"
    if it.frame in GLOBAL_FRAMES and (it.x or it.y):
        lat, lon = f"{it.lat_deg:.7f}", f"{it.lon_deg:.7f}"
        alt = f"{z} {FRAME_NAMES.get(it.frame, '')}".strip()
    else:
        lat = lon = ""
        alt = z if it.z else ""
    params = " ".join(_p(p) for p in (it.param1, it.param2, it.param3, it.param4))
    name = "home" if home_first and it.seq == 0 else command_name(it.command)
    return (mark, str(it.seq), name, lat, lon, alt, params)


def summary(name: str, items: list[MissionItem], current_seq: int) -> str:
    """``mission: 6 items, flying to 3`` (a mission's item 0 is home: not counted)."""
    if not items:
        return f"{name}: empty"
    n = len(items) - 1 if name == "mission" else len(items)
    text = f"{name}: {n} item{'s' if n != 1 else ''}"
    if name == "mission":
        text += " after home"
        if 0 <= current_seq < len(items):
            text += f", flying to {current_seq}"
    return text


class MissionListScreen(ModalScreen[None]):
    DEFAULT_CSS = """
    MissionListScreen { align: center middle; }
    #listbox { width: 100%; max-width: 110; height: auto; max-height: 100%;
               border: thick $primary; background: $panel; margin: 1 0 2 0; }
    #listtitle { padding: 0 1; }
    #listvehicle { height: 1; padding: 0 1; text-wrap: nowrap; text-overflow: ellipsis; }
    #items { height: auto; max-height: 30; }
    MissionListScreen.-h-normal #items { max-height: 16; }
    MissionListScreen.-h-medium #items { max-height: 12; }
    MissionListScreen.-h-short #items { max-height: 4; }
    """
    BINDINGS: ClassVar[list[BindingType]] = [Binding("escape", "close", "close")]

    def __init__(self, name: str, items: list[MissionItem], current_seq: int = -1) -> None:
        super().__init__()
        self.list_name = name
        self.items = list(items)
        self.current_seq = current_seq

    def compose(self) -> ComposeResult:
        with Vertical(id="listbox"):
            yield Static(summary(self.list_name, self.items, self.current_seq)
                         + "  (↑↓ scroll, esc closes)", id="listtitle")  # fmt: skip
            yield TextPanel(id="listvehicle")  # the line the list covers, kept in view
            yield DataTable(id="items", cursor_type="row", zebra_stripes=True)

    def on_mount(self) -> None:
        table = self.query_one(DataTable)
        table.add_columns(*COLUMNS)
        for it in self.items:
            table.add_row(*item_row(it, self.current_seq, self.list_name == "mission"),
                          key=str(it.seq))  # fmt: skip
        table.focus()
        if 0 <= self.current_seq < len(self.items):
            table.move_cursor(row=self.current_seq)

    def update_view(self, state: GroundState, url: str, status: str, sticks: tuple, now_s: float,
                    message: Text | str) -> None:  # fmt: skip
        """The app's refresh (10 Hz): armed, mode, altitude, battery and the link on the box."""
        if self.is_mounted and self.query("#listvehicle"):
            line = vehicle_line(state, url, status, now_s)
            self.query_one("#listvehicle", TextPanel).update(line)

    def action_close(self) -> None:
        self.dismiss(None)
