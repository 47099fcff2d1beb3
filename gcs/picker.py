"""The vehicle picker: every system heard on the link, to choose the one the screens show and
the commands go to (enter picks, escape keeps the current one)."""

from __future__ import annotations

from typing import TYPE_CHECKING, ClassVar

from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Vertical
from textual.screen import ModalScreen
from textual.widgets import OptionList, Static
from textual.widgets.option_list import Option

if TYPE_CHECKING:
    from gcs.state import GroundState

AUTOPILOTS = {3: "ArduPilot", 12: "PX4", 0: "generic"}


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


class VehiclePicker(ModalScreen[int | None]):
    DEFAULT_CSS = """
    VehiclePicker { align: center middle; }
    #pickbox { width: 64; max-width: 95%; height: auto; max-height: 80%;
               border: thick $primary; background: $panel; padding: 0 1; }
    #picklist { height: auto; max-height: 16; }
    """
    BINDINGS: ClassVar[list[Binding]] = [Binding("escape", "cancel", "keep")]

    def __init__(self, rows: list[tuple[int, str]]) -> None:
        super().__init__()
        self.rows = rows

    def compose(self) -> ComposeResult:
        with Vertical(id="pickbox"):
            yield Static("Vehicles on the link (enter: talk to it, esc: keep)")
            yield OptionList(*(Option(text, id=str(sysid)) for sysid, text in self.rows),
                             id="picklist")  # fmt: skip

    def on_mount(self) -> None:
        self.query_one(OptionList).focus()

    def on_option_list_option_selected(self, event: OptionList.OptionSelected) -> None:
        self.dismiss(int(event.option.id or 0))

    def action_cancel(self) -> None:
        self.dismiss(None)
