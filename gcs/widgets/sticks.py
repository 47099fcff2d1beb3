"""Transmitter stick display (mode 2).

Left box: throttle (vertical, 0 = bottom … 1 = top) and yaw (horizontal).
Right box: pitch (vertical) and roll (horizontal). Pitch stick forward (+1,
nose down) is drawn at the TOP of the box, as on a real transmitter; roll and
yaw +1 are to the right.
"""

from __future__ import annotations

from rich.style import Style
from rich.text import Text
from textual.reactive import reactive
from textual.widget import Widget

from ._canvas import Canvas, finite

__all__ = ["Sticks", "render_sticks", "stick_cell"]

_BORDER = Style(color="grey58")
_GUIDE = Style(color="grey30")
_DOT_ACTIVE = Style(color="bright_green", bold=True)
_DOT_IDLE = Style(color="grey62", bold=True)
_ACTIVE = Style(color="black", bgcolor="bright_green", bold=True)
_RELEASED = Style(color="grey50")
DOT = "●"


def _clamp(value: float, lo: float, hi: float) -> float:
    return min(hi, max(lo, value))


def stick_cell(
    x: float | None, y: float | None, inner_w: int, inner_h: int
) -> tuple[int, int] | None:
    """Cell (col, row) inside a box interior for stick deflections x, y in −1..1.

    x = −1 is the left column, +1 the right; y = +1 is the TOP row (stick
    pushed forward), −1 the bottom. Values are clamped; None/NaN → None.
    """
    if not (finite(x) and finite(y)) or x is None or y is None or inner_w < 1 or inner_h < 1:
        return None
    fx = (_clamp(float(x), -1.0, 1.0) + 1.0) / 2.0
    fy = (1.0 - _clamp(float(y), -1.0, 1.0)) / 2.0
    return round(fx * (inner_w - 1)), round(fy * (inner_h - 1))


def _draw_box(
    canvas: Canvas,
    col0: int,
    box_w: int,
    box_h: int,
    title: str,
    x: float | None,
    y: float | None,
    active: bool,
) -> None:
    """One stick box: border with title, centre guides, and the stick dot."""
    if box_w < 3 or box_h < 3:
        cell = stick_cell(x, y, box_w, box_h)
        if cell is not None:
            canvas.set(col0 + cell[0], cell[1], DOT, _DOT_ACTIVE if active else _DOT_IDLE)
        return
    right, bottom = col0 + box_w - 1, box_h - 1
    for col in range(col0 + 1, right):
        canvas.set(col, 0, "─", _BORDER)
        canvas.set(col, bottom, "─", _BORDER)
    for row in range(1, bottom):
        canvas.set(col0, row, "│", _BORDER)
        canvas.set(right, row, "│", _BORDER)
    for col, row, char in (
        (col0, 0, "┌"),
        (right, 0, "┐"),
        (col0, bottom, "└"),
        (right, bottom, "┘"),
    ):
        canvas.set(col, row, char, _BORDER)
    if len(title) + 2 <= box_w - 2:
        canvas.put(col0 + 1 + (box_w - 2 - len(title) - 2) // 2, 0, f" {title} ", _BORDER)
    inner_w, inner_h = box_w - 2, box_h - 2
    centre = stick_cell(0.0, 0.0, inner_w, inner_h)
    mid_c, mid_r = centre if centre is not None else (-1, -1)
    for c in range(inner_w):  # centre guides, only when the box is big enough
        for r in range(inner_h):
            on_h, on_v = r == mid_r, c == mid_c
            if (on_h or on_v) and inner_w >= 9 and inner_h >= 5:
                char = "┼" if on_h and on_v else "·"
                canvas.set(col0 + 1 + c, 1 + r, char, _GUIDE)
    dot_style = _DOT_ACTIVE if active else _DOT_IDLE
    if inner_h < 5:  # short boxes: half-block dot, two vertical positions per row
        sub = stick_cell(x, y, inner_w, 2 * inner_h)
        if sub is not None:
            char = "▀" if sub[1] % 2 == 0 else "▄"
            canvas.set(col0 + 1 + sub[0], 1 + sub[1] // 2, char, dot_style)
            return
    else:
        cell = stick_cell(x, y, inner_w, inner_h)
        if cell is not None:
            canvas.set(col0 + 1 + cell[0], 1 + cell[1], DOT, dot_style)
            return
    canvas.put_centered(1 + inner_h // 2, "?", _RELEASED, col0=col0 + 1, span=inner_w)


def render_sticks(
    width: int,
    height: int,
    roll: float | None,
    pitch: float | None,
    yaw: float | None,
    throttle: float | None,
    active: bool,
    model: str = "",
) -> Text:
    """Render both stick boxes and the status line, ``height`` lines × ``width`` cells.

    ``roll``, ``pitch`` and ``yaw`` are −1..1, ``throttle`` 0..1 (values are
    clamped; None/NaN shows "?"). The last line reads "STICKS ACTIVE"
    (highlighted) or "sticks released", with the throttle model in force (``model``, e.g.
    ``thr: climb-rate``) where it fits.
    """
    width, height = max(0, int(width)), max(0, int(height))
    canvas = Canvas(width, height)
    if width == 0 or height == 0:
        return Text("\n".join([""] * height), end="")
    gap = 2 if width >= 20 else 1
    box_w = max(1, (width - gap) // 2)
    box_h = max(1, height - 1) if height >= 2 else 1
    thr_y = None if not finite(throttle) or throttle is None else 2.0 * float(throttle) - 1.0
    wide = box_w >= 14
    _draw_box(canvas, 0, box_w, box_h, "THR/YAW" if wide else "T/Y", yaw, thr_y, active)
    right0 = width - box_w
    _draw_box(canvas, right0, box_w, box_h, "PIT/ROLL" if wide else "P/R", roll, pitch, active)
    if height >= 2:
        kind = model.removeprefix("thr: ")
        if active:
            pct = 100.0 * float(throttle) if finite(throttle) and throttle is not None else None
            p = _fmt(pct, ".0f")
            labels = [f" STICKS ACTIVE · thr {p} % ", " STICKS ACTIVE "]
            if kind:  # the model first: it says what w/s do
                labels[:0] = [f" STICKS ACTIVE · {model} {p} % ", f" ACTIVE · {model} {p} % ",
                              f" ACTIVE · {model} ", f" ACTIVE · {kind} "]  # fmt: skip
            style = _ACTIVE
        else:
            labels = ["sticks released"]
            if kind:
                labels[:0] = [f"sticks released · {model}", f"released · {model}",
                              f"released · {kind}"]  # fmt: skip
            style = _RELEASED
        label = next((x for x in labels if len(x) <= width), labels[-1])
        canvas.put_centered(height - 1, label[:width], style)
    if height >= 4 and box_w >= 12:  # numeric values inside the bottom borders
        for digits, pad in ((2, " "), (1, "")):
            left = f"{pad}T{_fmt(throttle, f'.{digits}f')} Y{_fmt(yaw, f'+.{digits}f')}{pad}"
            right = f"{pad}P{_fmt(pitch, f'+.{digits}f')} R{_fmt(roll, f'+.{digits}f')}{pad}"
            if max(len(left), len(right)) <= box_w - 2:
                canvas.put_centered(box_h - 1, left, _BORDER, col0=1, span=box_w - 2)
                canvas.put_centered(box_h - 1, right, _BORDER, col0=right0 + 1, span=box_w - 2)
                break
    return canvas.to_text()


def _fmt(value: float | None, fmt: str) -> str:
    return format(float(value), fmt) if finite(value) and value is not None else "?"


class Sticks(Widget):
    """Mode-2 stick display; set ``roll``, ``pitch``, ``yaw`` (−1..1),
    ``throttle`` (0..1), ``active`` and ``model`` (the throttle model's label)."""

    DEFAULT_CSS = """
    Sticks {
        height: 1fr;
        min-height: 5;
        min-width: 20;
    }
    """

    roll: reactive[float] = reactive(0.0)
    pitch: reactive[float] = reactive(0.0)
    yaw: reactive[float] = reactive(0.0)
    throttle: reactive[float] = reactive(0.0)
    active: reactive[bool] = reactive(False)
    model: reactive[str] = reactive("")

    def render(self) -> Text:
        size = self.size
        return render_sticks(size.width, size.height, self.roll, self.pitch, self.yaw,
                             self.throttle, self.active, self.model)  # fmt: skip
