"""Motor output display for an ArduCopter quad-X.

Motor numbering (ArduCopter ``FRAME_CLASS=1, FRAME_TYPE=1``): M1 front-right
CCW, M2 rear-left CCW, M3 front-left CW, M4 rear-right CW. The screen is
drawn as seen from above with the nose up: M3 | M1 on the top line, M2 | M4 on
the bottom line and the X frame with a "FRONT" arrow between them.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

from rich.style import Style
from rich.text import Text
from textual.reactive import reactive
from textual.widget import Widget

from ._canvas import DASH, Canvas, finite
from .gauges import bar, fraction_style

__all__ = [
    "MOTOR_LAYOUT",
    "MotorPosition",
    "Motors",
    "bar_width_for",
    "motor_fraction",
    "render_motors",
    "state_label",
]


class MotorPosition(NamedTuple):
    """Where a motor sits in the X layout."""

    number: int  # ArduCopter motor number (1-based)
    front: bool
    left: bool
    spin: str  # "CW" or "CCW" seen from above


#: Quad-X layout, indexed by motor number - 1.
MOTOR_LAYOUT: tuple[MotorPosition, ...] = (
    MotorPosition(1, front=True, left=False, spin="CCW"),
    MotorPosition(2, front=False, left=True, spin="CCW"),
    MotorPosition(3, front=True, left=True, spin="CW"),
    MotorPosition(4, front=False, left=False, spin="CW"),
)

_DIM = Style(color="grey42")
_FRAME = Style(color="grey62")
_FRONT = Style(color="cyan", bold=True)


def motor_fraction(
    pwm_us: float | None, pwm_min_us: float = 1100.0, pwm_max_us: float = 1900.0
) -> float | None:
    """(pwm − min)/(max − min) clamped to 0..1; None for a missing/NaN output."""
    if not finite(pwm_us) or pwm_us is None or pwm_max_us <= pwm_min_us:
        return None
    return min(1.0, max(0.0, (float(pwm_us) - pwm_min_us) / (pwm_max_us - pwm_min_us)))


def _frame_width(width: int) -> int:
    """Columns reserved in the middle for the frame drawing."""
    return max(3, min(width // 3, 20))


def _block_width(width: int) -> int:
    """Columns available to each motor block (left and right of the frame)."""
    return max(1, (width - _frame_width(width)) // 2)


def bar_width_for(width: int) -> int:
    """Width in cells of each motor bar when rendering ``width`` columns."""
    return max(1, _block_width(width) - 1)


def _draw_motor(
    canvas: Canvas,
    pos: MotorPosition,
    pwm_us: float | None,
    pwm_min_us: float,
    pwm_max_us: float,
    armed: bool,
    top_row: int,
    bar_rows: int,
    value_row: bool,
) -> None:
    width = canvas.width
    block_w = _block_width(width)
    bar_w = bar_width_for(width)
    col0 = 1 if pos.left else width - block_w
    frac = motor_fraction(pwm_us, pwm_min_us, pwm_max_us)
    colour = fraction_style(frac) if armed else "grey50"
    style = Style.parse(colour)
    label_style = Style(bold=armed, color="white" if armed else "grey58")

    label = f"M{pos.number} {pos.spin}"
    value = DASH if frac is None or pwm_us is None else f"{float(pwm_us):.0f}µs"
    if frac is not None and len(value) + 5 <= bar_w:
        value += f" {frac * 100:3.0f}%"
    canvas.put(col0, top_row, label[:bar_w], label_style)
    if frac is None:
        fill, bar_style = "·" * bar_w, _DIM
    else:
        fill, bar_style = bar(frac, bar_w), style + Style(bgcolor="grey15")
    for i in range(bar_rows):
        canvas.put(col0, top_row + 1 + i, fill, bar_style, keep_bg=False)
    if value_row:
        canvas.put(col0, top_row + 1 + bar_rows, value[:bar_w], style)
    elif len(label) + 1 + len(value) <= bar_w:  # no value row: put it after the label
        canvas.put(col0 + bar_w - len(value), top_row, value, style)


def _draw_frame(canvas: Canvas, row0: int, row1: int, col0: int, span: int, armed: bool) -> None:
    """X frame centred in rows row0..row1 and columns col0..col0+span-1 (inclusive)."""
    style = _FRAME if armed else _DIM
    rows = row1 - row0 + 1
    if rows <= 0 or span <= 0:
        return
    cx = col0 + (span - 1) // 2
    cy = row0 + (rows - 1) // 2
    arm = max(0, min((rows - 1) // 2, (span - 1) // 2))
    for i in range(1, arm + 1):
        canvas.set(cx - i, cy - i, "╲", style)
        canvas.set(cx + i, cy - i, "╱", style)
        canvas.set(cx - i, cy + i, "╱", style)
        canvas.set(cx + i, cy + i, "╲", style)
    canvas.set(cx, cy, "╳", style)


def render_motors(
    width: int,
    height: int,
    pwm_us: Sequence[float | None],
    pwm_min_us: float = 1100.0,
    pwm_max_us: float = 1900.0,
    armed: bool = False,
) -> Text:
    """Render four motor outputs in the quad-X layout, ``height`` lines × ``width`` cells.

    ``pwm_us[i]`` is motor ``i + 1`` (ArduCopter numbering); missing entries,
    None or NaN show "—". Bars fill with (pwm − min)/(max − min) clamped to 0..1;
    when armed they are green, yellow from 80 % and red from 95 % (saturation),
    and everything is dimmed when disarmed.
    """
    width, height = max(0, int(width)), max(0, int(height))
    canvas = Canvas(width, height)
    if width == 0 or height == 0:
        return Text("\n".join([""] * height), end="")
    values: list[float | None] = [*list(pwm_us)[:4], *([None] * max(0, 4 - len(pwm_us)))]
    # Each motor block is: label row, bar rows, value row (if there is room).
    bar_rows = max(1, min(3, 1 + (height - 9) // 4)) if height >= 9 else 1
    value_row = height >= 6
    block_h = 1 + bar_rows + int(value_row)
    if height < 2 * block_h:
        block_h = max(1, height // 2)
        bar_rows = max(0, block_h - 1)
    bottom_row = height - block_h
    for pos in MOTOR_LAYOUT:
        top = 0 if pos.front else bottom_row
        _draw_motor(
            canvas,
            pos,
            values[pos.number - 1],
            pwm_min_us,
            pwm_max_us,
            armed,
            top,
            bar_rows,
            value_row,
        )
    # Centre column between the motor blocks: FRONT arrow on top, the X frame (the arm state
    # is on the widget's border: Motors, state_label).
    mid0 = 1 + _block_width(width)
    mid_w = width - _block_width(width) - mid0
    _draw_frame(canvas, 1, height - 2, mid0, mid_w, armed)
    front = "▲FRONT" if mid_w >= 6 else "▲"
    canvas.put_centered(0, front, _FRONT if armed else _DIM, col0=mid0, span=mid_w)
    return canvas.to_text()


def state_label(armed: bool) -> str:
    """The arm state in one word at every width (a narrow panel said SAFE, a wide one
    DISARMED): the bottom border's label, where it always fits."""
    return "[b red]ARMED[/]" if armed else "DISARMED"


class Motors(Widget):
    """Quad-X motor outputs; set ``pwm_us`` (tuple of 4 µs values) and ``armed``; the arm
    state is on the bottom border (:func:`state_label`)."""

    DEFAULT_CSS = """
    Motors {
        height: 1fr;
        min-height: 6;
        min-width: 24;
        border-subtitle-align: center;
    }
    """

    pwm_us: reactive[tuple[float | None, ...]] = reactive((None, None, None, None))
    armed: reactive[bool] = reactive(False)
    pwm_min_us: reactive[float] = reactive(1100.0)
    pwm_max_us: reactive[float] = reactive(1900.0)

    def on_mount(self) -> None:
        self.border_subtitle = state_label(self.armed)

    def watch_armed(self, armed: bool) -> None:
        self.border_subtitle = state_label(armed)

    def render(self) -> Text:
        size = self.size
        return render_motors(
            size.width, size.height, self.pwm_us, self.pwm_min_us, self.pwm_max_us, self.armed
        )
