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
from gcs.widgets.typed_input import TypedInput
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


def count_text(client: ParamClient) -> str:
    """``1382/1382 parameters``; during a (re)fetch what this download has received so far
    (``69/1382 received · 1382 known``), so the count agrees with the progress bar."""
    count = client.count if client.count is not None else "?"
    note = " · download stalled" if client.stalled else ""
    if client.downloading and len(client):
        return f"{len(client.received)}/{count} received · {len(client)} known{note}"
    return f"{len(client)}/{count} parameters{note}"


def value_refusal(name: str, text: str) -> str:
    """Why a typed value is not sent ("" when it is a number)."""
    if not text:
        return f"{name}: no value typed — nothing sent"
    try:
        value = float(text)
    except ValueError:
        return f"{name}: '{text}' is not a number — nothing sent"
    if not math.isfinite(value):
        return f"{name}: '{text}' is not a finite number — nothing sent"
    return ""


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
    #peditrow { height: 1; display: none; }
    #peditrow.open { display: block; }
    #peditlabel { width: auto; padding-right: 1; text-style: bold; }
    #pedit { height: 1; width: 1fr; border: none; }
    #pchange { height: 1; }
    #pmessage { height: 1; }
    #pprogress Bar { width: 24; }
    """
    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("escape", "back", "back"),
        # priority: each key acts as it arrives (a widget's own bindings wait until the key has
        # bubbled up, behind the keys typed after it: those would miss the field it opens);
        # while a field has the focus these keys are its text (check_action)
        Binding("slash", "search", "search", key_display="/", priority=True),
        Binding("enter", "edit", "edit", show=False, priority=True),
        Binding("c", "changed", "changed", priority=True),
        Binding("u", "undo", "undo", priority=True),
        Binding("r", "refetch", "refetch", priority=True),
        Binding("s", "save", "save/load .parm", key_display="s/l", priority=True),
        Binding("l", "load", "load .parm", show=False, priority=True),
    ]
    TABLE_ACTIONS = frozenset({"search", "edit", "changed", "undo", "refetch", "save", "load"})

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
        yield TypedInput(placeholder="search name or description (esc: done)", id="psearch")
        yield DataTable(id="ptable", cursor_type="row", zebra_stripes=True)
        with Horizontal(id="peditrow"):  # the label says what the field is for
            yield Static(id="peditlabel")
            yield TypedInput(id="pedit")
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
        self.query_one("#pcount", Static).update(
            count_text(client)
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
                self._close(box)
                return
        self.app.pop_screen()

    def _open(self, box: Input, value: str, label: str = "") -> None:
        """Show ``box`` and focus it at once: keys typed right after (C-u, a value) land in
        it, not in the table or the screen's bindings (Widget.focus() would defer)."""
        box.add_class("open")
        if box.id == "pedit":
            self.query_one("#peditrow").add_class("open")
            self.query_one("#peditlabel", Static).update(label)
        box.value = value
        box.cursor_position = len(value)
        self.set_focus(box)

    def _close(self, box: Input) -> None:
        box.remove_class("open")
        if box.id == "pedit":
            self.query_one("#peditrow").remove_class("open")
        self.set_focus(self.query_one(DataTable))

    def action_search(self) -> None:
        self._open(self.query_one("#psearch", Input), self.filter_text)

    def on_input_changed(self, event: Input.Changed) -> None:
        if event.input.id == "psearch":
            self.filter_text = event.value.strip()

    def selected_name(self) -> str | None:
        table = self.query_one(DataTable)
        if not self._shown or table.cursor_row is None:
            return None
        return self._shown[min(table.cursor_row, len(self._shown) - 1)]

    def check_action(self, action: str, parameters: tuple[object, ...]) -> bool | None:
        if action in self.TABLE_ACTIONS and isinstance(self.focused, Input):
            return None  # typing in a field: the key is the field's
        return True

    def action_edit(self) -> None:
        name = self.selected_name()
        if name is None or self.app.refuse_in_replay(f"param set {name}"):  # type: ignore[attr-defined]
            return
        p = self.app.params.get(name)  # type: ignore[attr-defined]
        box = self.query_one("#pedit", Input)
        box.placeholder = f"{name} = (enter: send, esc: cancel)"
        self._file_action = "edit:" + name
        self._open(box, _fmt(p.value) if p is not None else "", f"set {name} =")

    def on_data_table_row_selected(self, event: DataTable.RowSelected) -> None:
        if not isinstance(self.focused, Input):  # a click on a row
            self.action_edit()

    def on_input_submitted(self, event: Input.Submitted) -> None:
        event.stop()
        self.submit_now(event.input, event.value)

    def submit_now(self, box: Input, value: str) -> bool:
        """A field's Enter (at once: in order with the keys typed after it)."""
        if box.id != "pedit":
            self._close(box)
            return True
        action, _, arg = self._file_action.partition(":")
        text = value.strip()
        runner = self.app.runner  # type: ignore[attr-defined]
        self._close(box)
        if action == "edit":
            refusal = value_refusal(arg, text)
            if refusal:  # said, and nothing is sent
                self.app.say(refusal, ok=False)  # type: ignore[attr-defined]
            else:
                runner.param_set(arg, float(text))
        elif action in ("save", "load") and text:
            runner.run_line(f"param {action} {text}")
        return True

    def action_changed(self) -> None:
        self.changed_only = not self.changed_only

    def action_undo(self) -> None:
        self.app.runner.run_line("param undo")  # type: ignore[attr-defined]

    def action_refetch(self) -> None:
        self.app.runner.run_line("param fetch")  # type: ignore[attr-defined]

    def _ask_file(self, action: str) -> None:
        box = self.query_one("#pedit", Input)
        box.placeholder = f"{action} .parm file path (enter: {action}, esc: cancel)"
        self._file_action = action + ":"
        value = time.strftime("params-%Y%m%d-%H%M%S.parm") if action == "save" else ""
        self._open(box, value, f"{action} file:")

    def action_save(self) -> None:
        self._ask_file("save")

    def action_load(self) -> None:
        self._ask_file("load")
