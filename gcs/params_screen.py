"""The parameter screen: every parameter with a download progress bar, search by name or
description, value / default / range / unit (our vehicle's declarations; other vehicles: name and
value), edit in place → PARAM_SET → confirmed only by the vehicle's PARAM_VALUE echo, the
"changed from default" view, undo of the last change, load/save of ``.parm`` files."""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING, ClassVar

from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal
from textual.screen import Screen
from textual.widgets import DataTable, Input, ProgressBar, Static

from gcs.flight_screen import FlightScreen, last_message, vehicle_line
from gcs.layout import TooSmall
from gcs.widgets.footer import KeyFooter
from gcs.widgets.panel import TextPanel
from protocol.ground.param_client import (
    CONFIRMED,
    PENDING,
    REFUSED,
    TIMED_OUT,
    ParamClient,
    ParamInfo,
    matches,
)

if TYPE_CHECKING:
    from protocol.ground.state import GroundState

STATE_STYLE = {PENDING: "yellow", CONFIRMED: "green", REFUSED: "bold red", TIMED_OUT: "red"}


def _fmt(x: float | None) -> str:
    if x is None or not math.isfinite(x):
        return "" if x is None else str(x)
    return f"{x:.7g}"


def change_text(client: ParamClient) -> Text:
    """The last change and how it went."""
    ch = client.last_change()
    if ch is None:
        return Text("enter: edit · /: search · c: changed only · u: undo · s/l: save/load .parm",
                    style="dim")  # fmt: skip
    t = Text(f"{ch.name}: {_fmt(ch.old)} → {_fmt(ch.requested)}  ")
    t.append(str(ch.state), style=STATE_STYLE.get(ch.state, "default"))
    if ch.state == REFUSED and ch.reported is not None:
        t.append(f" (the vehicle kept {_fmt(ch.reported)})", style="red")
    if ch.state == TIMED_OUT:
        t.append(f" (no echo after {ch.attempts} tries)", style="red")
    return t


class ParamsScreen(Screen):
    DEFAULT_CSS = """
    ParamsScreen { layout: vertical; }
    ParamsScreen #vehicle { height: 1; background: $boost; }
    #ptop { height: 1; }
    #pprogress { width: 30; }
    #pcount { width: 1fr; padding-left: 1; }
    #psearch { height: 1; border: none; display: none; }
    #psearch.open { display: block; }
    #ptable { height: 1fr; }
    #pedit { height: 1; border: none; display: none; }
    #pedit.open { display: block; }
    #pchange { height: 1; }
    #pmessage { height: 1; }
    #pprogress Bar { width: 24; }
    """
    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("escape", "back", "back"),
        Binding("slash", "search", "search", key_display="/"),
        Binding("enter", "edit", "edit", show=False),
        Binding("c", "changed", "changed"),
        Binding("u", "undo", "undo"),
        Binding("r", "refetch", "refetch"),
        Binding("s", "save", "save/load .parm", key_display="s/l"),
        Binding("l", "load", "load .parm", show=False),
    ]

    def __init__(self) -> None:
        super().__init__()
        self.filter_text = ""
        self.changed_only = False
        self._shown: list[str] = []
        self._values: dict[str, tuple[str, str]] = {}  # (text, style) of each value cell shown
        self._file_action = ""

    def compose(self) -> ComposeResult:
        yield TextPanel(id="vehicle")
        with Horizontal(id="ptop"):
            yield ProgressBar(total=1.0, show_eta=False, id="pprogress")
            yield Static(id="pcount")
        yield Input(placeholder="search name or description (esc: done)", id="psearch")
        yield DataTable(id="ptable", cursor_type="row", zebra_stripes=True)
        yield Input(id="pedit")
        yield Static(id="pmessage")
        yield Static(id="pchange")
        yield KeyFooter()
        yield TooSmall()

    def on_mount(self) -> None:
        table = self.query_one(DataTable)
        table.add_columns("name", "value", "default", "range", "unit", "description")
        table.focus()

    # ------------------------------------------------------------------ refresh
    def update_view(self, state: GroundState, url: str, status: str, sticks: tuple, now_s: float,
                    message: Text | str) -> None:  # fmt: skip
        client: ParamClient = self.app.params  # type: ignore[attr-defined]
        bar = self.query_one(ProgressBar)
        bar.update(progress=client.progress)
        count = client.count if client.count is not None else "?"
        note = " · download stalled" if client.stalled else ""
        self.query_one("#pcount", Static).update(
            f"{len(client)}/{count} parameters{note}"
            + (f" · filter '{self.filter_text}'" if self.filter_text else "")
            + (" · changed from default" if self.changed_only else "")
        )
        self.query_one("#vehicle", TextPanel).update(vehicle_line(state, url, status, now_s))
        self.query_one("#pmessage", Static).update(last_message(message, state, FlightScreen.stamp))
        self.query_one("#pchange", Static).update(change_text(client))
        self._fill(client)

    def _rows(self, client: ParamClient) -> list[ParamInfo]:
        """What the table shows: one sorted pass, filtered by both the view and the search."""
        return [
            p
            for p in client.all()
            if (not self.changed_only or p.is_default is False)
            and (not self.filter_text or matches(p, self.filter_text))
        ]

    def _fill(self, client: ParamClient) -> None:
        table = self.query_one(DataTable)
        if not table.columns:  # refreshed before on_mount added them
            return
        rows = self._rows(client)
        names = [p.name for p in rows]
        pending = {c.name for c in client.changes if c.state == PENDING}
        if names != self._shown:
            table.clear()
            self._values = {}
            for p in rows:
                cells = self._cells(p, p.name in pending)
                table.add_row(*cells, key=p.name)
                self._values[p.name] = (cells[1].plain, str(cells[1].style))
            self._shown = names
            return
        value_column = table.ordered_columns[1].key
        for p in rows:  # same rows: update changed values in place (keeps the cursor)
            value = self._value_cell(p, p.name in pending)
            shown = (value.plain, str(value.style))  # Text's == ignores its base style
            if shown != self._values.get(p.name):
                table.update_cell(p.name, value_column, value)
                self._values[p.name] = shown

    @staticmethod
    def _value_cell(p: ParamInfo, pending: bool) -> Text:
        return Text(_fmt(p.value), style="yellow" if pending else (
            "bold" if p.default is not None and not p.is_default else ""))  # fmt: skip

    @classmethod
    def _cells(cls, p: ParamInfo, pending: bool) -> tuple:
        rng = f"{_fmt(p.min)}..{_fmt(p.max)}" if p.min is not None else ""
        return (p.name, cls._value_cell(p, pending), _fmt(p.default), rng, p.unit, p.description)

    # ------------------------------------------------------------------ actions
    def action_back(self) -> None:
        for box in self.query(Input):
            if box.has_class("open"):
                box.remove_class("open")
                self.query_one(DataTable).focus()
                return
        self.app.pop_screen()

    def action_search(self) -> None:
        box = self.query_one("#psearch", Input)
        box.add_class("open")
        box.value = self.filter_text
        box.focus()

    def on_input_changed(self, event: Input.Changed) -> None:
        if event.input.id == "psearch":
            self.filter_text = event.value.strip()

    def selected_name(self) -> str | None:
        table = self.query_one(DataTable)
        if not self._shown or table.cursor_row is None:
            return None
        return self._shown[min(table.cursor_row, len(self._shown) - 1)]

    def action_edit(self) -> None:
        name = self.selected_name()
        if name is None or self.app.refuse_in_replay(f"param set {name}"):  # type: ignore[attr-defined]
            return
        p = self.app.params.get(name)  # type: ignore[attr-defined]
        box = self.query_one("#pedit", Input)
        box.placeholder = f"{name} = (enter: send, esc: cancel)"
        box.value = _fmt(p.value) if p is not None else ""
        box.add_class("open")
        box.focus()
        self._file_action = "edit:" + name

    def on_data_table_row_selected(self, event: DataTable.RowSelected) -> None:
        self.action_edit()

    def on_input_submitted(self, event: Input.Submitted) -> None:
        box = event.input
        box.remove_class("open")
        self.query_one(DataTable).focus()
        if box.id != "pedit":
            return
        action, _, arg = self._file_action.partition(":")
        text = event.value.strip()
        runner = self.app.runner  # type: ignore[attr-defined]
        if action == "edit":
            try:
                value = float(text)
            except ValueError:
                self.app.say(f"{arg}: '{text}' is not a number", ok=False)  # type: ignore[attr-defined]
                return
            runner.param_set(arg, value)
        elif action in ("save", "load") and text:
            runner.run_line(f"param {action} {text}")
        event.stop()

    def action_changed(self) -> None:
        self.changed_only = not self.changed_only

    def action_undo(self) -> None:
        self.app.runner.run_line("param undo")  # type: ignore[attr-defined]

    def action_refetch(self) -> None:
        self.app.runner.run_line("param fetch")  # type: ignore[attr-defined]

    def _ask_file(self, action: str) -> None:
        box = self.query_one("#pedit", Input)
        box.placeholder = f"{action} .parm file path (enter: {action}, esc: cancel)"
        box.value = time.strftime("params-%Y%m%d-%H%M%S.parm") if action == "save" else ""
        box.add_class("open")
        box.focus()
        self._file_action = action + ":"

    def action_save(self) -> None:
        self._ask_file("save")

    def action_load(self) -> None:
        self._ask_file("load")
