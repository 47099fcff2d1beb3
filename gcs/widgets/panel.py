"""A text panel that repaints without a layout pass (``Static.update`` re-lays the screen out
on every call: at 10 Hz on four panels that was most of the GCS's CPU)."""

from __future__ import annotations

from rich.text import Text
from textual.widget import Widget


def _look(text: Text | str) -> tuple:
    """What a text shows: its characters, base style and spans (``Text ==`` ignores the base
    style, so the same words turning from green to red would not repaint)."""
    if isinstance(text, str):
        return (text,)
    return (text.plain, str(text.style), tuple(text.spans))


class TextPanel(Widget):
    """Shows :attr:`text`; :meth:`update` with something that looks different repaints this
    widget only."""

    DEFAULT_CSS = "TextPanel { height: auto; }"

    def __init__(self, *, id: str | None = None) -> None:
        super().__init__(id=id)
        self.text: Text | str = Text("")
        self._look = _look(self.text)

    def render(self) -> Text | str:
        return self.text

    def update(self, text: Text | str) -> None:
        look = _look(text)
        if look != self._look:
            self.text, self._look = text, look
            self.refresh()
