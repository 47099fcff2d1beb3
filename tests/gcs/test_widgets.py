"""Tests for the GCS text widgets (pure renderers + a Textual mount test)."""

from __future__ import annotations

import asyncio
import itertools
import math

import pytest
from rich.cells import cell_len
from rich.text import Text
from textual.app import App, ComposeResult

from gcs.widgets import (
    Horizon,
    Motors,
    Sticks,
    age_text,
    bar,
    battery_text,
    horizon_rows,
    motor_fraction,
    render_horizon,
    render_motors,
    render_sticks,
    stick_cell,
)
from gcs.widgets.horizon import GROUND, SKY
from gcs.widgets.motors import bar_width_for

SIZES = [(15, 5), (30, 9), (60, 18), (80, 24), (120, 40)]
NAN, INF = math.nan, math.inf


def assert_exact_size(text: Text, width: int, height: int) -> None:
    lines = text.plain.split("\n")
    assert len(lines) == height
    for line in lines:
        assert cell_len(line) == width, repr(line)


def styles_per_line(text: Text) -> list[list[str]]:
    """Per line, per cell: the string form of the style's colours (fg, bg)."""
    plain = text.plain
    cells: list[tuple[str, str]] = [("", "")] * len(plain)
    for span in text.spans:
        style = span.style
        fg = str(style.color.name) if getattr(style, "color", None) else ""
        bg = str(style.bgcolor.name) if getattr(style, "bgcolor", None) else ""
        for i in range(span.start, span.end):
            cells[i] = (fg, bg)
    out, start = [], 0
    for line in plain.split("\n"):
        out.append([f"{fg}|{bg}" for fg, bg in cells[start : start + len(line)]])
        start += len(line) + 1
    return out


# --------------------------------------------------------------------- horizon


@pytest.mark.parametrize(("width", "height"), SIZES)
@pytest.mark.parametrize(
    ("roll", "pitch", "heading"),
    [(0, 0, None), (20, 5, 123.0), (-45, -15, 359.6), (170, 80, NAN), (90, 0, 0), (NAN, 0, 0)],
)
def test_horizon_exact_size(
    width: int, height: int, roll: float, pitch: float, heading: float | None
) -> None:
    assert_exact_size(render_horizon(width, height, roll, pitch, heading), width, height)


def test_horizon_roll_right_raises_the_right_side() -> None:
    """Roll +20° (right wing down): the horizon's RIGHT end is HIGHER (smaller row) — the
    ground rises on the side the vehicle banks to, as a real attitude indicator and
    QGroundControl's (horizon turned by −roll) draw it."""
    rows = horizon_rows(60, 18, roll_deg=20.0, pitch_deg=0.0)
    assert rows[-1] < rows[0]
    assert all(a >= b for a, b in itertools.pairwise(rows))
    mirrored = horizon_rows(60, 18, roll_deg=-20.0, pitch_deg=0.0)
    assert mirrored[-1] > mirrored[0]


@pytest.mark.parametrize(
    ("roll", "pitch"),
    [(10.0, 0.0), (20.0, 5.0), (-30.0, -10.0), (45.0, 0.0), (-5.0, 15.0), (160.0, 0.0),
     (-150.0, 5.0), (180.0, 10.0)],
)  # fmt: skip
def test_horizon_matches_an_indicator_turned_by_minus_roll(roll: float, pitch: float) -> None:
    """Each column's boundary where the horizon of an instrument rotated by −roll (screen
    y down, so the picture turns counter-clockwise in a right bank) and moved down by the
    pitch along its normal crosses it: the right end rises in a right bank, falls when
    (nearly) inverted, and nose-up moves the line towards the ground side."""
    width, height = 40, 12
    rows = horizon_rows(width, height, roll, pitch)
    r = math.radians(roll)
    offset = pitch * height / (2.0 * 30.0)  # the default ±30° over the full height
    left, right = rows[0], rows[-1]
    slope = (right - left) / ((width - 1) * 0.5)  # rows per row-height of x (a column: 0.5)
    assert slope == pytest.approx(-math.tan(r), abs=0.02)
    level = horizon_rows(width, height, roll, 0.0)
    shift = [a - b for a, b in zip(rows, level, strict=True)]
    assert all(x == pytest.approx(offset / math.cos(r), abs=1e-6) for x in shift)
    if abs(roll) > 90.0:
        assert (right < left) == (math.tan(r) > 0.0)  # e.g. roll 160°: right end lower


def _ground_top_row(text: Text, col: int) -> int:
    """First row whose cell in column ``col`` has ground background."""
    for row, line in enumerate(styles_per_line(text)):
        fg, bg = line[col].split("|")
        if bg == GROUND or fg == GROUND:
            return row
    return len(text.plain.split("\n"))


def test_horizon_roll_sign_in_rendered_colours() -> None:
    text = render_horizon(60, 18, roll_deg=20.0, pitch_deg=0.0)
    assert _ground_top_row(text, 57) < _ground_top_row(text, 2)  # right bank: ground up right


def test_horizon_pitch_up_moves_boundary_down() -> None:
    level = horizon_rows(40, 12, 0.0, 0.0)
    nose_up = horizon_rows(40, 12, 0.0, 10.0)
    assert all(u > lv for u, lv in zip(nose_up, level, strict=True))
    # default scale: the full height spans ±30°, so 10° is height/6 rows
    assert nose_up[0] - level[0] == pytest.approx(12 / 6)
    t_level, t_up = render_horizon(40, 12, 0, 0), render_horizon(40, 12, 0, 10)
    assert _ground_top_row(t_up, 1) > _ground_top_row(t_level, 1)


def test_horizon_level_has_sky_above_ground_below() -> None:
    lines = styles_per_line(render_horizon(30, 9, 0.0, 0.0))
    assert lines[0][0].endswith(SKY)
    assert lines[-2][0].endswith(GROUND)


def test_horizon_inverted_puts_ground_on_top() -> None:
    lines = styles_per_line(render_horizon(30, 9, 180.0, 0.0))
    assert lines[0][0].endswith(GROUND)
    assert lines[-2][0].endswith(SKY)


def test_horizon_readout_and_symbol() -> None:
    plain = render_horizon(60, 18, 12.34, -4.0, 90.0).plain
    assert "R +12.3°" in plain
    assert "P  -4.0°" in plain
    assert "HDG 090°" in plain
    assert "╋" in plain
    assert "10" in plain and "20" in plain  # ladder marks fit at this size


@pytest.mark.parametrize(("roll", "pitch"), [(NAN, 0.0), (0.0, INF), (-INF, NAN)])
def test_horizon_non_finite_is_no_attitude(roll: float, pitch: float) -> None:
    text = render_horizon(30, 9, roll, pitch)
    assert "NO ATTITUDE" in text.plain
    assert_exact_size(text, 30, 9)
    assert "NO ATT" in render_horizon(10, 5, roll, pitch).plain


def test_horizon_degenerate_sizes_do_not_raise() -> None:
    for width, height in [(0, 0), (1, 1), (3, 2), (15, 1)]:
        text = render_horizon(width, height, 10, 5)
        if height:
            assert len(text.plain.split("\n")) == height


# ---------------------------------------------------------------------- motors


@pytest.mark.parametrize(("width", "height"), [(24, 6), (30, 9), (60, 18), (80, 24), (20, 3)])
def test_motors_exact_size(width: int, height: int) -> None:
    text = render_motors(width, height, [1500, None, NAN, 1900], armed=True)
    assert_exact_size(text, width, height)
    assert_exact_size(render_motors(width, height, []), width, height)


def test_motor_fraction_clamped() -> None:
    assert motor_fraction(1100) == 0.0
    assert motor_fraction(1500) == pytest.approx(0.5)
    assert motor_fraction(2100) == 1.0
    assert motor_fraction(900) == 0.0
    assert motor_fraction(None) is None
    assert motor_fraction(NAN) is None


def test_motors_layout_and_fill_proportional() -> None:
    width = 60
    text = render_motors(width, 18, [1500, 1300, 1700, 1900], armed=True)
    lines = text.plain.split("\n")
    bar_w = bar_width_for(width)
    # top line: M3 (front-left) before M1 (front-right); bottom: M2 then M4
    assert lines[0].index("M3 CW") < lines[0].index("M1 CCW")
    bottom_label = next(line for line in lines[1:] if "M2" in line)
    assert bottom_label.index("M2 CCW") < bottom_label.index("M4 CW")
    assert "FRONT" in lines[0]
    assert "╳" in text.plain
    # front bars: M3 at 75 %, M1 at 50 %
    left, right = lines[1][1 : 1 + bar_w], lines[1][width - bar_w - 1 : width - 1]
    assert left == bar(0.75, bar_w)
    assert right == bar(0.5, bar_w)
    assert "1500µs" in text.plain and "1900µs" in text.plain


def test_motors_frame_drawn_at_flight_screen_size() -> None:
    plain = render_motors(24, 6, [1500] * 4, armed=True).plain
    assert "╳" in plain and "╲" in plain and "╱" in plain and "FRONT" in plain


def test_motors_missing_values_show_dash() -> None:
    plain = render_motors(30, 9, [None, NAN]).plain
    assert plain.count("—") == 4


def _styles_of(text: Text, needle: str) -> list[str]:
    start = text.plain.index(needle)
    return [str(s.style) for s in text.spans if s.start <= start < s.end]


def test_motors_saturation_colour_and_dim_when_disarmed() -> None:
    armed = render_motors(30, 9, [1900, 1150, 1800, 1500], armed=True)
    assert any("red" in s for s in _styles_of(armed, "1900µs"))
    assert any("green" in s for s in _styles_of(armed, "1150µs"))
    assert any("yellow" in s for s in _styles_of(armed, "1800µs"))
    disarmed = render_motors(30, 9, [1900, 1150, 1800, 1500], armed=False)
    assert not any("red" in s for s in _styles_of(disarmed, "1900µs"))
    assert "ARMED" not in disarmed.plain + armed.plain  # the state: the border (state_label)


# ---------------------------------------------------------------------- sticks


def _dots(text: Text) -> list[tuple[int, int]]:
    return [
        (col, row)
        for row, line in enumerate(text.plain.split("\n"))
        for col, char in enumerate(line)
        if char == "●"
    ]


@pytest.mark.parametrize(("width", "height"), [(20, 5), (30, 9), (60, 18), (80, 24), (10, 2)])
def test_sticks_exact_size(width: int, height: int) -> None:
    assert_exact_size(render_sticks(width, height, 0.2, -0.3, 0.9, 0.4, True), width, height)
    assert_exact_size(render_sticks(width, height, NAN, None, 2, -1, False), width, height)


def test_sticks_extremes() -> None:
    # roll +1 / pitch +1 (forward) → right box, top-right corner inside the border;
    # yaw -1 / throttle 0 → left box, bottom-left corner.
    width, height = 30, 9
    box_w = (width - 2) // 2
    dots = sorted(_dots(render_sticks(width, height, 1.0, 1.0, -1.0, 0.0, True)))
    assert dots == [(1, height - 3), (width - 2, 1)]
    # pitch back, roll left, yaw right, full throttle → mirrored corners
    dots = sorted(_dots(render_sticks(width, height, -1.0, -1.0, 1.0, 1.0, True)))
    assert dots == [(box_w - 2, 1), (width - box_w + 1, height - 3)]


def test_sticks_short_boxes_use_half_block_dots() -> None:
    # 26×5 (the flight screen's size): boxes have 2 interior rows → ▀/▄ dots
    text = render_sticks(26, 5, 0.0, 1.0, 0.0, 0.0, True)
    lines = text.plain.split("\n")
    assert "▀" in lines[1][14:]  # pitch fully forward: top half of the top row
    assert "▄" in lines[2][:12]  # throttle zero: bottom half of the bottom row
    assert "●" not in text.plain


def test_stick_cell_mapping() -> None:
    assert stick_cell(-1, 1, 9, 5) == (0, 0)  # forward = top
    assert stick_cell(1, -1, 9, 5) == (8, 4)
    assert stick_cell(0, 0, 9, 5) == (4, 2)
    assert stick_cell(5, -5, 9, 5) == (8, 4)  # clamped
    assert stick_cell(NAN, 0, 9, 5) is None


def test_sticks_labels() -> None:
    assert "STICKS ACTIVE" in render_sticks(30, 9, 0, 0, 0, 0, True).plain
    assert "sticks released" in render_sticks(30, 9, 0, 0, 0, 0, False).plain


# ---------------------------------------------------------------------- gauges


def test_bar_eighths() -> None:
    assert bar(0.0, 4) == "    "
    assert bar(1.0, 4) == "████"
    assert bar(0.5, 4) == "██  "
    assert bar(1 / 32, 4) == "▏   "  # one eighth of one cell
    assert bar(3 / 32, 4) == "▍   "
    assert bar(0.5 + 7 / 32, 4) == "██▉ "
    assert bar(2.0, 3) == "███"
    assert bar(-1.0, 3) == "   "
    assert bar(NAN, 5) == "     "
    assert bar(0.3, 0) == ""
    for i in range(33):
        assert len(bar(i / 32, 4)) == 4


def test_battery_text_colours_and_unknowns() -> None:
    assert battery_text(12.43, 3.21, 76).plain == "12.4 V  3.2 A  76 %"
    assert "green" in str(battery_text(12.4, 3.2, 76).style)
    assert "yellow" in str(battery_text(11.1, 3.2, 35).style)
    assert "red" in str(battery_text(10.5, 3.2, 15).style)
    unknown = battery_text(None, NAN, -1)
    assert unknown.plain == "— V  — A  — %"
    assert "red" not in str(unknown.style)


def test_age_text() -> None:
    assert age_text(0.4).plain == "0.4 s"
    assert "green" in str(age_text(0.4).style)
    assert "yellow" in str(age_text(2.0).style)
    assert "red" in str(age_text(5.0).style)
    assert age_text(INF).plain == "never"
    assert age_text(None).plain == "never"
    assert "red" in str(age_text(INF).style)


# --------------------------------------------------------------------- textual


class _WidgetsApp(App[None]):
    def compose(self) -> ComposeResult:
        yield Horizon()
        yield Motors()
        yield Sticks()


def test_widgets_mount_and_render_in_80x24() -> None:
    async def run() -> None:
        app = _WidgetsApp()
        async with app.run_test(size=(80, 24)) as pilot:
            await pilot.pause()
            horizon, motors, sticks = (
                app.query_one(Horizon),
                app.query_one(Motors),
                app.query_one(Sticks),
            )
            assert "NO ATTITUDE" in horizon.render().plain  # defaults: NaN attitude
            horizon.roll_deg, horizon.pitch_deg, horizon.heading_deg = 15.0, -5.0, 270.0
            motors.pwm_us = (1500.0, 1600.0, None, 1900.0)
            motors.armed = True
            sticks.roll, sticks.pitch, sticks.yaw, sticks.throttle = 0.5, -0.5, 0.1, 0.7
            sticks.active = True
            await pilot.pause()
            for widget in (horizon, motors, sticks):
                size = widget.size
                assert size.width > 0 and size.height > 0
                text = widget.render()
                assert_exact_size(text, size.width, size.height)
            assert "R +15.0°" in horizon.render().plain
            assert "HDG 270°" in horizon.render().plain
            assert "1900µs" in motors.render().plain
            assert "STICKS ACTIVE" in sticks.render().plain

    asyncio.run(run())
