"""A tiny fixed-size character grid used by the widget renderers.

Every renderer in this package paints into a :class:`Canvas` of exactly
``width`` × ``height`` cells and converts it to a :class:`rich.text.Text`
whose lines are each exactly ``width`` cells wide (all glyphs used are
single-cell).
"""

from __future__ import annotations

import math

from rich.style import Style
from rich.text import Text

__all__ = ["Canvas", "finite", "fmt_or_dash"]

DASH = "—"


def finite(value: float | None) -> bool:
    """True when ``value`` is a real, finite number (not None/NaN/inf)."""
    if value is None:
        return False
    try:
        return math.isfinite(float(value))
    except (TypeError, ValueError):
        return False


def fmt_or_dash(value: float | None, fmt: str) -> str:
    """Format ``value`` with ``fmt`` or return an em dash when unknown."""
    return format(float(value), fmt) if finite(value) and value is not None else DASH


class Canvas:
    """A mutable width × height grid of (character, style) cells."""

    def __init__(self, width: int, height: int, style: Style | None = None) -> None:
        self.width = max(0, int(width))
        self.height = max(0, int(height))
        base = style or Style.null()
        self.chars: list[list[str]] = [[" "] * self.width for _ in range(self.height)]
        self.styles: list[list[Style]] = [[base] * self.width for _ in range(self.height)]

    def inside(self, col: int, row: int) -> bool:
        """Whether cell (col, row) lies on the canvas."""
        return 0 <= col < self.width and 0 <= row < self.height

    def set(self, col: int, row: int, char: str, style: Style, keep_bg: bool = True) -> None:
        """Set one cell; with ``keep_bg`` the existing background colour is kept
        unless ``style`` defines its own."""
        if not self.inside(col, row):
            return
        if keep_bg and style.bgcolor is None:
            style = Style(bgcolor=self.styles[row][col].bgcolor) + style
        self.chars[row][col] = char
        self.styles[row][col] = style

    def put(self, col: int, row: int, text: str, style: Style, keep_bg: bool = True) -> None:
        """Write ``text`` left-to-right starting at (col, row), clipped to the canvas."""
        for i, char in enumerate(text):
            self.set(col + i, row, char, style, keep_bg)

    def put_centered(
        self, row: int, text: str, style: Style, keep_bg: bool = True, col0: int = 0, span: int = -1
    ) -> None:
        """Write ``text`` centred within columns [col0, col0 + span) (default: full width),
        truncating it if it does not fit."""
        span = self.width - col0 if span < 0 else span
        text = text[: max(0, span)]
        self.put(col0 + (span - len(text)) // 2, row, text, style, keep_bg)

    def to_text(self) -> Text:
        """Convert to a Rich Text: ``height`` lines of exactly ``width`` cells."""
        out = Text(no_wrap=True, overflow="crop", end="")
        for row in range(self.height):
            if row:
                out.append("\n")
            run_chars: list[str] = []
            run_style: Style | None = None
            for char, style in zip(self.chars[row], self.styles[row], strict=True):
                if style != run_style and run_chars:
                    out.append("".join(run_chars), run_style)
                    run_chars = []
                run_style = style
                run_chars.append(char)
            if run_chars:
                out.append("".join(run_chars), run_style)
        return out
