"""A text panel that repaints without a layout pass (``Static.update`` re-lays the screen out
on every call: at 10 Hz on four panels that was most of the GCS's CPU)."""

from __future__ import annotations

from rich.text import Text
from textual.reactive import reactive
from textual.widget import Widget


class TextPanel(Widget):
    """Shows :attr:`text`; setting it to something new repaints this widget only."""

    DEFAULT_CSS = "TextPanel { height: auto; }"
    text: reactive[Text | str] = reactive(Text(""), layout=False)

    def render(self) -> Text | str:
        return self.text

    def update(self, text: Text | str) -> None:
        self.text = text
