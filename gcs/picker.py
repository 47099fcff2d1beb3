"""Pick lists over the current screen (enter picks, escape keeps what was): the vehicle picker
(every system heard on the link: the one the screens show and the commands go to) and the
flight-mode list (the vehicle's AVAILABLE_MODES, or the ArduCopter / PX4 table).

Typed text never lands in a list the operator did not see open: keys typed before the list was
first drawn (type-ahead meant for the screen below, e.g. ``:param diff`` after a command that
opened a list) are dropped, not taken as a pick."""

from __future__ import annotations

from typing import TYPE_CHECKING, ClassVar

from textual import events
from textual._time import get_time
from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Vertical
from textual.screen import ModalScreen
from textual.strip import Strip
from textual.widgets import OptionList, Static
from textual.widgets.option_list import Option

if TYPE_CHECKING:
    from protocol.ground.mode_tables import ModeEntry
    from protocol.ground.state import GroundState

AUTOPILOTS = {3: "ArduPilot", 12: "PX4", 0: "generic"}


class SeenOptionList(OptionList):
    """An OptionList that notes when it was first drawn (``drawn_s``, Textual's clock)."""

    drawn_s: float | None = None

    def render_line(self, y: int) -> Strip:
        if self.drawn_s is None:
            self.drawn_s = get_time()
        return super().render_line(y)


class PickList(ModalScreen[str | None]):
    """``rows`` of (id, text); dismisses with the picked id, or None."""

    DEFAULT_CSS = """
    PickList { align: center middle; }
    #pickbox { width: 64; max-width: 95%; height: auto; max-height: 80%;
               border: thick $primary; background: $panel; padding: 0 1; }
    #picklist { height: auto; max-height: 16; }
    PickList.-h-medium #picklist { max-height: 10; }
    PickList.-h-short #picklist { max-height: 5; }
    """
    BINDINGS: ClassVar[list[BindingType]] = [Binding("escape", "cancel", "keep")]

    def __init__(self, title: str, rows: list[tuple[str, str]], current: str | None = None) -> None:
        super().__init__()
        self.title_text = title
        self.rows = rows
        self.current = current

    def compose(self) -> ComposeResult:
        with Vertical(id="pickbox"):
            yield Static(self.title_text)
            yield SeenOptionList(*(Option(text, id=key) for key, text in self.rows),
                                 id="picklist")  # fmt: skip

    def on_mount(self) -> None:
        options = self.query_one(OptionList)
        options.focus()
        keys = [key for key, _ in self.rows]
        if self.current in keys:
            options.highlighted = keys.index(self.current)

    def refuses_key(self, event: events.Key) -> bool:
        """A key typed before the list was drawn (its time is when it was read): the app drops
        it before any binding (the list's enter too) sees it (GcsApp.on_key)."""
        drawn_s = self.query_one(SeenOptionList).drawn_s
        if drawn_s is None or event.time < drawn_s:
            self.app.bell()
            return True
        return False

    def on_option_list_option_selected(self, event: OptionList.OptionSelected) -> None:
        self.dismiss(event.option.id)

    def action_cancel(self) -> None:
        self.dismiss(None)


class VehiclePicker(PickList):
    def __init__(self, state: GroundState, now_s: float) -> None:
        rows = [(str(sysid), text) for sysid, text in describe(state, now_s)]
        current = str(state.selected) if state.selected is not None else None
        super().__init__("Vehicles on the link (enter: talk to it, esc: keep)", rows, current)


class ModePicker(PickList):
    def __init__(self, entries: list[ModeEntry], current_name: str) -> None:
        rows = [(e.name, f"{e.key or ' '}  {e.name}" + ("  (advanced)" if e.advanced else ""))
                for e in entries]  # fmt: skip
        super().__init__("Flight mode (enter: switch, esc: keep)", rows, current_name)


def describe(state: GroundState, now_s: float) -> list[tuple[int, str]]:
    """(sysid, one line) per vehicle, by sysid."""
    rows = []
    for sysid in sorted(state.vehicles):
        v = state.vehicles[sysid]
        mark = "▶" if sysid == state.selected else " "
        armed = "ARMED" if v.armed else "disarmed"
        ap = AUTOPILOTS.get(v.autopilot, f"autopilot {v.autopilot}")
        age = v.heartbeat_age_s(now_s)
        rows.append((sysid, f"{mark} #{sysid:<3} {ap:<9} {v.mode_name:<12} {armed:<8} "
                            f"hb {age:4.1f} s"))  # fmt: skip
    return rows
