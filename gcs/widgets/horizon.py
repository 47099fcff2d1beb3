"""Text attitude indicator (artificial horizon).

Geometry (screen rows grow downwards, columns to the right; a terminal cell is
about twice as tall as wide, so one column is ``CELL_ASPECT`` = 0.5 row-heights):

* The aircraft symbol is fixed at the centre; the world moves around it.
* Positive roll (right wing down) tilts the horizon so its RIGHT end is HIGHER
  than its left end: the ground rises on the side the vehicle banks to, as in a
  real attitude indicator and in QGroundControl's (its horizon is turned by −roll).
  The horizon is the line ``y·cos(roll) + x·sin(roll) = offset`` (x right, y down).
* Positive pitch (nose up) moves the horizon DOWN, perpendicular to itself, by
  ``pitch_deg * height / (2 * pitch_span_deg)`` rows (default: the full height
  spans ±30°).
* Upside down (|roll| > 90°) the ground is drawn above the line.

:func:`horizon_rows` gives the sky/ground boundary per column (in fractional
rows from the top edge); :func:`render_horizon` draws from it with half-block
characters so the line has two vertical steps per cell.
"""

from __future__ import annotations

import math

from rich.style import Style
from rich.text import Text
from textual.reactive import reactive
from textual.widget import Widget

from ._canvas import Canvas, finite

__all__ = [
    "CELL_ASPECT",
    "GROUND",
    "SKY",
    "Horizon",
    "horizon_rows",
    "is_inverted",
    "render_horizon",
    "rows_per_deg",
]

CELL_ASPECT = 0.5  # cell width / cell height
DEFAULT_PITCH_SPAN_DEG = 30.0  # half the pitch range covered by the full height
_ROW_LIMIT = 1.0e4  # boundary rows are clamped to ±this

SKY = "#2f6fb0"
GROUND = "#7a4f26"
_SKY_STYLE = Style(bgcolor=SKY)
_GROUND_STYLE = Style(bgcolor=GROUND)
_EDGE_STYLE = Style(color=GROUND, bgcolor=SKY)  # half block: ground-coloured half
_LADDER = Style(color="white")
_AIRCRAFT = Style(color="#ffd000", bold=True)
_READOUT = Style(color="white", bgcolor="grey15", bold=True)
_NO_ATT = Style(color="red", bgcolor="grey19", bold=True)


def _center_row(height: int) -> float:
    """Row coordinate of the aircraft symbol: the middle of row ``height // 2``."""
    return height // 2 + 0.5


def rows_per_deg(height: int, pitch_span_deg: float = DEFAULT_PITCH_SPAN_DEG) -> float:
    """Pitch scale: screen rows per degree of pitch."""
    return height / (2.0 * pitch_span_deg)


def is_inverted(roll_deg: float) -> bool:
    """True when the aircraft is upside down (ground drawn above the line)."""
    return math.cos(math.radians(roll_deg)) < 0.0


def _line_rows(width: int, height: int, roll_deg: float, offset_rows: float) -> list[float]:
    """Rows where a line parallel to the horizon, displaced ``offset_rows`` below
    the aircraft (perpendicular to itself), crosses the centre of each column."""
    roll = math.radians(roll_deg)
    sin_r, cos_r = math.sin(roll), math.cos(roll)
    if abs(cos_r) < 1e-6:
        cos_r = math.copysign(1e-6, cos_r)
    cy = _center_row(height)
    rows: list[float] = []
    for col in range(width):
        x = (col + 0.5 - width / 2.0) * CELL_ASPECT  # in row-heights, right positive
        y = (offset_rows - x * sin_r) / cos_r  # downwards from the centre
        rows.append(min(_ROW_LIMIT, max(-_ROW_LIMIT, cy + y)))
    return rows


def horizon_rows(
    width: int,
    height: int,
    roll_deg: float,
    pitch_deg: float,
    pitch_span_deg: float = DEFAULT_PITCH_SPAN_DEG,
) -> list[float]:
    """Sky/ground boundary for each column, in rows from the top edge (fractional).

    Smaller = higher on screen. With roll +20° the right entries are smaller than
    the left ones; pitch +10° increases every entry (horizon moves down).
    """
    offset = pitch_deg * rows_per_deg(height, pitch_span_deg)
    return _line_rows(width, height, roll_deg, offset)


NO_ATTITUDE = "NO ATTITUDE"


def _no_attitude(width: int, height: int, label: str = NO_ATTITUDE) -> Text:
    canvas = Canvas(width, height, Style(bgcolor="grey19"))
    label = label if width >= len(label) else "NO ATT"
    mid = height // 2
    canvas.put_centered(mid, label, _NO_ATT)
    for row in range(height):  # a faint cross so the panel is obviously "dead"
        if row == mid:
            continue
        col = round((row + 0.5) / max(height, 1) * (width - 1))
        canvas.set(col, row, "╲", Style(color="grey35"))
        canvas.set(width - 1 - col, row, "╱", Style(color="grey35"))
    return canvas.to_text()


def _draw_ladder(
    canvas: Canvas, roll_deg: float, pitch_deg: float, pitch_span_deg: float, used_rows: set[int]
) -> None:
    """Pitch-ladder marks at ±10°/±20° (nose-down marks dashed).

    Marks are short horizontal segments centred where the rotated ladder line
    crosses the aircraft's vertical axis; a staircase of rotated text segments
    reads badly, so marks are only drawn within 30° of wings-level (or inverted),
    and only when they land on a free row.
    """
    roll = math.radians(roll_deg)
    if abs(math.sin(roll)) > 0.5:
        return
    width, height = canvas.width, canvas.height
    scale = rows_per_deg(height, pitch_span_deg)
    half_len = max(1, width // 10)
    cx, cy = width / 2.0, _center_row(height)
    for mark_deg in (10, -10, 20, -20):
        d_rows = (pitch_deg - mark_deg) * scale  # perpendicular offset, downwards
        col_c = cx + d_rows * math.sin(roll) / CELL_ASPECT  # along the line's normal
        row = math.floor(cy + d_rows * math.cos(roll))
        if row in used_rows or not 0 <= row < height:
            continue
        used_rows.add(row)
        dash = "─" if mark_deg > 0 else "╌"
        label = f"{abs(mark_deg)}"
        first = round(col_c - half_len)
        canvas.put(first, row, dash * (2 * half_len), _LADDER)
        canvas.put(first + 2 * half_len, row, label, _LADDER)
        if width >= 30:
            canvas.put(first - len(label), row, label, _LADDER)


def _readout(roll_deg: float, pitch_deg: float, width: int) -> str:
    full = f" R {roll_deg:+5.1f}°  P {pitch_deg:+5.1f}° "
    if len(full) <= width:
        return full
    return f"R{roll_deg:+.0f} P{pitch_deg:+.0f}"


def render_horizon(
    width: int,
    height: int,
    roll_deg: float,
    pitch_deg: float,
    heading_deg: float | None = None,
    pitch_span_deg: float = DEFAULT_PITCH_SPAN_DEG,
    no_data_label: str = NO_ATTITUDE,
) -> Text:
    """Render the attitude indicator as ``height`` lines of exactly ``width`` cells.

    Sky/ground are background colours, the boundary uses ``▀``/``▄`` half blocks,
    pitch-ladder marks are drawn at ±10°/±20° when they fit, the aircraft symbol
    is fixed in the centre and the bottom line reads ``R +12.3°  P  -4.0°``
    (plus ``HDG 123°`` on the top line when ``heading_deg`` is given).
    Non-finite roll/pitch render a "NO ATTITUDE" panel (``no_data_label``: why, e.g. waiting
    for the simulator); this never raises.
    """
    width, height = max(0, int(width)), max(0, int(height))
    if width == 0 or height == 0:
        return Text("\n".join([""] * height), end="")
    if not (finite(roll_deg) and finite(pitch_deg)):
        return _no_attitude(width, height, no_data_label)
    roll_deg = (float(roll_deg) + 180.0) % 360.0 - 180.0
    pitch_deg = float(pitch_deg)
    inverted = is_inverted(roll_deg)

    boundary = horizon_rows(width, height, roll_deg, pitch_deg, pitch_span_deg)
    canvas = Canvas(width, height)

    def ground(y: float, edge: float) -> bool:
        return (y < edge) if inverted else (y > edge)

    sky, gnd, edge_style = _SKY_STYLE, _GROUND_STYLE, _EDGE_STYLE
    for col, edge in enumerate(boundary):
        for row in range(height):
            top, bottom = ground(row + 0.25, edge), ground(row + 0.75, edge)
            if top == bottom:
                canvas.chars[row][col] = " "
                canvas.styles[row][col] = gnd if top else sky
            else:
                canvas.chars[row][col] = "▄" if bottom else "▀"
                canvas.styles[row][col] = edge_style

    centre = int(_center_row(height))
    used_rows = {centre, height - 1}
    if heading_deg is not None:
        used_rows.add(0)
    _draw_ladder(canvas, roll_deg, pitch_deg, pitch_span_deg, used_rows)

    wing = max(1, width // 8)
    symbol = "─" * wing + "═╋═" + "─" * wing
    if len(symbol) > width:
        symbol = "╋"
    canvas.put_centered(centre, symbol, _AIRCRAFT)

    canvas.put_centered(height - 1, _readout(roll_deg, pitch_deg, width), _READOUT)
    if heading_deg is not None and height >= 3:
        hdg = f" HDG {heading_deg % 360:03.0f}° " if finite(heading_deg) else " HDG --- "
        canvas.put_centered(0, hdg, _READOUT)
    return canvas.to_text()


class Horizon(Widget):
    """Attitude indicator widget; set ``roll_deg``, ``pitch_deg``, ``heading_deg``."""

    DEFAULT_CSS = """
    Horizon {
        height: 1fr;
        min-height: 5;
        min-width: 15;
    }
    """

    roll_deg: reactive[float] = reactive(math.nan)
    pitch_deg: reactive[float] = reactive(math.nan)
    heading_deg: reactive[float | None] = reactive(None)
    no_data_label: reactive[str] = reactive(NO_ATTITUDE)  # shown without an attitude

    def render(self) -> Text:
        size = self.size
        return render_horizon(
            size.width,
            size.height,
            self.roll_deg,
            self.pitch_deg,
            self.heading_deg,
            no_data_label=self.no_data_label,
        )
