"""A dot layer for the character-grid renderers: each cell is one braille character with 2 × 4
dots (U+2800…U+28FF, single-cell in every terminal), so lines and circles get twice the
columns and four times the rows of the cell grid. Dot (0, 0) is the top-left dot of cell
(0, 0); x grows right, y down. Lines are clipped to the grid before they are stepped, and a
circle is scanned only across the grid, so a shape far bigger than the screen costs what the
screen costs. Patterns (``SOLID``, ``DASHED``, ``DOTTED``) are dot-on/dot-off runs, readable
without colour.
"""

from __future__ import annotations

import math
from itertools import pairwise

from rich.style import Style

from ._canvas import Canvas

__all__ = ["DASHED", "DOTTED", "SOLID", "Braille"]

BRAILLE_BASE = 0x2800
# bit of each dot in a braille cell, [row][col] (the Unicode braille order)
_BITS = ((0x01, 0x08), (0x02, 0x10), (0x04, 0x20), (0x40, 0x80))
SOLID: tuple[int, ...] = (1,)
DASHED: tuple[int, ...] = (1, 1, 1, 0, 0)
DOTTED: tuple[int, ...] = (1, 0, 0)
_MARGIN_DOTS = 2.0  # lines are clipped this far outside the grid (no end is lost to rounding)


def _clip(x0: float, y0: float, x1: float, y1: float, xmax: float, ymax: float
          ) -> tuple[float, float] | None:  # fmt: skip
    """Liang–Barsky: the parameters (t0, t1) of the part of the segment inside
    [−m, xmax + m] × [−m, ymax + m], or None when it misses the grid."""
    m = _MARGIN_DOTS
    dx, dy = x1 - x0, y1 - y0
    t0, t1 = 0.0, 1.0
    for p, q in ((-dx, x0 + m), (dx, xmax + m - x0), (-dy, y0 + m), (dy, ymax + m - y0)):
        if p == 0.0:
            if q < 0.0:
                return None
            continue
        t = q / p
        if p < 0.0:
            t0 = max(t0, t)
        else:
            t1 = min(t1, t)
        if t0 > t1:
            return None
    return t0, t1


class Braille:
    """``width`` × ``height`` cells of dots, each cell with the style of the last shape that
    set a dot in it."""

    def __init__(self, width: int, height: int) -> None:
        self.width, self.height = max(0, width), max(0, height)
        self.masks = [[0] * self.width for _ in range(self.height)]
        self.styles: list[list[Style | None]] = [[None] * self.width for _ in range(self.height)]

    @property
    def width_dots(self) -> int:
        return 2 * self.width

    @property
    def height_dots(self) -> int:
        return 4 * self.height

    def dot(self, x: int, y: int, style: Style) -> None:
        if 0 <= x < 2 * self.width and 0 <= y < 4 * self.height:
            col, row = x >> 1, y >> 2
            self.masks[row][col] |= _BITS[y & 3][x & 1]
            self.styles[row][col] = style

    def is_set(self, x: int, y: int) -> bool:
        if not (0 <= x < 2 * self.width and 0 <= y < 4 * self.height):
            return False
        return bool(self.masks[y >> 2][x >> 1] & _BITS[y & 3][x & 1])

    def line(self, x0: float, y0: float, x1: float, y1: float, style: Style,
             pattern: tuple[int, ...] = SOLID) -> None:  # fmt: skip
        """A segment between two points in dot coordinates (fractions allowed, anywhere)."""
        if not all(math.isfinite(v) for v in (x0, y0, x1, y1)):
            return
        span = _clip(x0, y0, x1, y1, self.width_dots, self.height_dots)
        if span is None:
            return
        t0, t1 = span
        dx, dy = x1 - x0, y1 - y0
        length = max(abs(dx), abs(dy))
        first = math.floor(t0 * length)  # the dot index along the whole line: dashes stay put
        steps = max(0, math.ceil(t1 * length) - first)
        for i in range(steps + 1):
            k = first + i
            if not pattern[k % len(pattern)]:
                continue
            t = min(t1, max(t0, k / length)) if length else 0.0  # never past either end
            self.dot(math.floor(x0 + dx * t), math.floor(y0 + dy * t), style)

    def polyline(self, points: list[tuple[float, float]], style: Style,
                 pattern: tuple[int, ...] = SOLID, closed: bool = False) -> None:  # fmt: skip
        pts = [*points, points[0]] if closed and points else points
        for (ax, ay), (bx, by) in pairwise(pts):
            self.line(ax, ay, bx, by, style, pattern)

    def circle(self, cx: float, cy: float, r: float, style: Style,
               pattern: tuple[int, ...] = SOLID) -> None:  # fmt: skip
        """A circle of radius ``r`` dots: scanned column by column and row by row across the
        grid only, so its size does not matter."""
        if not (math.isfinite(cx) and math.isfinite(cy) and math.isfinite(r)) or r <= 0.0:
            return

        def on(x: float, y: float) -> bool:
            k = math.floor(math.atan2(y - cy, x - cx) * r)  # dots along the arc
            return bool(pattern[k % len(pattern)])

        for x in range(self.width_dots):
            dx = x + 0.5 - cx
            if abs(dx) <= r:
                dy = math.sqrt(r * r - dx * dx)
                for y in (cy - dy, cy + dy):
                    if on(x + 0.5, y):
                        self.dot(x, math.floor(y), style)
        for y in range(self.height_dots):
            dy = y + 0.5 - cy
            if abs(dy) <= r:
                dx = math.sqrt(r * r - dy * dy)
                for x in (cx - dx, cx + dx):
                    if on(x, y + 0.5):
                        self.dot(math.floor(x), y, style)

    def paint(self, canvas: Canvas) -> None:
        """Every cell with a dot becomes its braille character on ``canvas``."""
        for row in range(min(self.height, canvas.height)):
            for col in range(min(self.width, canvas.width)):
                mask = self.masks[row][col]
                style = self.styles[row][col]
                if mask and style is not None:
                    canvas.set(col, row, chr(BRAILLE_BASE + mask), style)
