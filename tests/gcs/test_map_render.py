"""The map renderer as pure functions (gcs.widgets.map, map_geometry, braille): a known mission at
a known zoom puts known glyphs at known cells, north up, the scale bar, the vehicle's arrow per
heading, the fence, and the degenerate cases (no home, no GPS, nothing, one waypoint, a fence
far bigger than the screen, small terminals)."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest
from rich.cells import cell_len
from rich.style import Style
from rich.text import Text

from gcs.widgets.braille import DASHED, SOLID, Braille
from gcs.widgets.map import MapScene, Viewport, choose_viewport, render_map
from gcs.widgets.map_geometry import (
    M_PER_DEG,
    ZOOM_M_PER_CELL,
    arrow_for,
    distance_label,
    fence_shapes,
    fit_zoom,
    mission_path,
    scale_bar,
    step_zoom,
    waypoints,
)
from protocol.mission import FENCE, MISSION, MissionItem
from protocol.mission import mavlink as mav

HOME = (47.397742, 8.545594)
W, H = 40, 20  # the centre is the middle of cell (20, 10)
CX, CY = 20, 10
REL = mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT


def at(north_m: float, east_m: float) -> tuple[float, float]:
    """The point ``north_m`` / ``east_m`` from HOME on the map's own flat earth."""
    return (HOME[0] + north_m / M_PER_DEG,
            HOME[1] + east_m / (M_PER_DEG * math.cos(math.radians(HOME[0]))))  # fmt: skip


def item(seq: int, p: tuple[float, float] | None, cmd: int = mav.MAV_CMD_NAV_WAYPOINT,
         mtype: int = MISSION, param1: float = 0.0) -> MissionItem:  # fmt: skip
    lat, lon = p if p is not None else (0.0, 0.0)
    return MissionItem(seq, REL, cmd, 0, 1, param1, 0.0, 0.0, 0.0, round(lat * 1e7),
                       round(lon * 1e7), 10.0, mtype)  # fmt: skip


# home, take-off (no position), 1: 100 m N, 2: 100 m N 100 m E, 3: 100 m E, RTL
MISSION_ITEMS = (
    item(0, HOME), item(1, None, mav.MAV_CMD_NAV_TAKEOFF), item(2, at(100, 0)),
    item(3, at(100, 100)), item(4, at(0, 100)), item(5, None, mav.MAV_CMD_NAV_RETURN_TO_LAUNCH),
)  # fmt: skip


def lines(text: Text) -> list[str]:
    return text.plain.split("\n")


def glyph(text: Text, col: int, row: int) -> str:
    return lines(text)[row][col]


def style_at(text: Text, col: int, row: int) -> Style:
    width = len(lines(text)[0])
    offset = row * (width + 1) + col
    style = Style.null()
    for span in text.spans:
        if span.start <= offset < span.end:
            style += span.style if isinstance(span.style, Style) else Style.parse(span.style)
    return style


def is_dots(ch: str) -> bool:
    return 0x2801 <= ord(ch) <= 0x28FF


def assert_exact_size(text: Text, width: int, height: int) -> None:
    rows = lines(text)
    assert len(rows) == height
    assert all(cell_len(r) == width for r in rows), rows


def render(scene: MapScene, scale: float = 10.0, centre=HOME, w: int = W, h: int = H) -> Text:
    text = render_map(w, h, scene, Viewport(centre, scale))
    assert_exact_size(text, w, h)
    return text


# --------------------------------------------------------------------- a known mission
def test_a_known_mission_puts_known_glyphs_at_known_cells() -> None:
    """10 m a column, 20 m a row: 100 m north is 5 rows up, 100 m east 10 columns right."""
    text = render(MapScene(home=HOME, mission=MISSION_ITEMS))
    assert glyph(text, CX, CY) == "H"
    assert glyph(text, CX, CY - 5) == "2"  # north is up
    assert glyph(text, CX + 10, CY - 5) == "3"
    assert glyph(text, CX + 10, CY) == "4"  # east is right
    # the legs between them are dots: home → 2 (up), 2 → 3 (right), 3 → 4 (down), RTL 4 → home
    assert all(is_dots(glyph(text, CX, r)) for r in range(CY - 4, CY))
    assert all(is_dots(glyph(text, c, CY - 5)) for c in range(CX + 1, CX + 10))
    assert all(is_dots(glyph(text, CX + 10, r)) for r in range(CY - 4, CY))
    assert all(is_dots(glyph(text, c, CY)) for c in range(CX + 1, CX + 10))
    # nothing beyond them: west of home and south of it stay empty
    assert lines(text)[CY][: CX - 1].strip() == ""
    assert all(lines(text)[r].strip() in ("", ) for r in range(CY + 1, H - 1))


def test_the_current_waypoint_is_in_reverse_video() -> None:
    text = render(MapScene(home=HOME, mission=MISSION_ITEMS, current_seq=3))
    assert style_at(text, CX + 10, CY - 5).reverse
    assert not style_at(text, CX, CY - 5).reverse  # the others not


def test_north_up_and_east_right_from_the_vehicle() -> None:
    scene = MapScene(vehicle=HOME, heading_deg=0.0, home=at(-40, -40))  # home SW of it
    text = render(scene, scale=5.0)
    assert glyph(text, CX, CY) == "↑"
    assert glyph(text, CX - 8, CY + 4) == "H"  # 40 m W = 8 columns left, 40 m S = 4 rows down


@pytest.mark.parametrize(("heading_deg", "arrow"), [
    (0.0, "↑"), (44.0, "↗"), (90.0, "→"), (135.0, "↘"), (180.0, "↓"), (225.0, "↙"),
    (270.0, "←"), (315.0, "↖"), (359.0, "↑"), (-90.0, "←"), (720.0 + 91.0, "→"), (math.nan, "●"),
])  # fmt: skip
def test_the_vehicle_arrow_per_heading(heading_deg: float, arrow: str) -> None:
    assert arrow_for(heading_deg) == arrow
    text = render(MapScene(vehicle=at(60, 50), heading_deg=heading_deg, home=HOME))
    assert glyph(text, CX + 5, CY - 3) == arrow  # 60 m N: 3 rows up; 50 m E: 5 columns right


def test_the_vehicle_on_home_keeps_both_visible() -> None:
    text = render(MapScene(vehicle=HOME, heading_deg=90.0, home=HOME))
    assert glyph(text, CX, CY) == "→" and glyph(text, CX - 1, CY) == "H"


# --------------------------------------------------------------------- scale bar
@pytest.mark.parametrize(("scale", "max_cells", "expected"), [
    (10.0, 20, (200.0, 20)), (10.0, 19, (100.0, 10)), (1.0, 20, (20.0, 20)),
    (0.5, 20, (10.0, 20)), (50.0, 20, (1000.0, 20)), (2000.0, 20, (20000.0, 10)),
    (5.0, 20, (100.0, 20)), (5.0, 8, (20.0, 4)), (5.0, 3, None), (math.nan, 20, None),
])  # fmt: skip
def test_scale_bar_values_are_1_2_5(scale: float, max_cells: int, expected) -> None:
    assert scale_bar(scale, max_cells) == expected


def test_scale_bar_is_drawn_with_its_length_and_label() -> None:
    text = render(MapScene(home=HOME), scale=10.0)
    assert lines(text)[H - 1].startswith("├" + "─" * 18 + "┤ 200 m")
    text = render(MapScene(home=HOME), scale=200.0)
    assert lines(text)[H - 1].startswith("├" + "─" * 8 + "┤ 2 km ")  # 5 km would be 25 cells
    assert distance_label(500.0) == "500 m" and distance_label(1000.0) == "1 km"
    assert distance_label(2500.0) == "2.5 km" and distance_label(0.5) == "0.5 m"


def test_every_zoom_level_has_a_whole_scale_bar() -> None:
    for level in ZOOM_M_PER_CELL:
        metres, cells = scale_bar(level, 20)  # type: ignore[misc]
        assert cells * level == pytest.approx(metres)
    assert step_zoom(10.0, 1) == 5.0 and step_zoom(10.0, -1) == 20.0
    assert step_zoom(ZOOM_M_PER_CELL[0], 3) == ZOOM_M_PER_CELL[0]  # no closer than the last
    assert step_zoom(7.0, 0) == 5.0  # the nearest level


# --------------------------------------------------------------------- fence
def test_fence_polygon_circle_radius_and_ceiling() -> None:
    v = mav.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
    poly = tuple(item(k, at(n, e), v, FENCE, 4.0)
                 for k, (n, e) in enumerate([(60, -60), (60, 60), (-60, 60), (-60, -60)]))  # fmt: skip
    circle = item(4, at(0, -150), mav.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, FENCE, 30.0)
    ret = item(5, at(-20, 0), mav.MAV_CMD_NAV_FENCE_RETURN_POINT, FENCE)
    shapes = fence_shapes((*poly, circle, ret))
    assert len(shapes.polygons) == 1 and shapes.polygons[0][0] is True
    assert len(shapes.polygons[0][1]) == 4 and len(shapes.circles) == 1 and shapes.returns
    scene = MapScene(home=HOME, fence=(*poly, circle, ret), fence_radius_m=100.0,
                     fence_ceiling_m=120.0)  # fmt: skip
    text = render(scene, scale=10.0)
    # the polygon's north edge is 60 m up: 3 rows; its west and east edges 6 columns out
    assert all(is_dots(glyph(text, c, CY - 3)) for c in range(CX - 5, CX + 6))
    assert all(is_dots(glyph(text, CX + 6, r)) for r in range(CY - 2, CY + 3))
    assert glyph(text, CX, CY + 1) == "F"
    # the FENCE_RADIUS circle (100 m: 10 columns, 5 rows) is dashed: dots at its four points
    near = [(-1, 0), (0, 0), (1, 0), (0, -1), (0, 1)]  # a dash may leave one cell out
    for col, row in ((CX + 10, CY), (CX - 10, CY), (CX, CY - 5), (CX, CY + 5)):
        assert any(is_dots(glyph(text, col + dc, row + dr)) for dc, dr in near), (col, row)
    assert not is_dots(glyph(text, CX + 13, CY)) and not is_dots(glyph(text, CX, CY + 7))
    assert "fence 100 m · ceiling 120 m" in lines(text)[0]
    off = render(replace(scene, fence_enabled=False), scale=10.0, w=60)
    assert lines(off)[0].endswith("fence 100 m · ceiling 120 m · off")
    narrow = render(replace(scene, fence_enabled=False), scale=10.0)
    assert lines(narrow)[0].endswith("fence 100 m · off")  # shorter, still saying "off"


def test_exclusion_lines_are_dashed_inclusion_solid() -> None:
    for pattern, gaps in ((SOLID, False), (DASHED, True)):
        b = Braille(20, 2)
        b.line(0.5, 1.5, 39.5, 1.5, Style(), pattern)
        row = [b.is_set(x, 1) for x in range(40)]
        assert (not all(row)) is gaps and sum(row) >= 20


def test_a_fence_far_bigger_than_the_screen_is_drawn_across_it() -> None:
    """A 50 km circle whose north edge passes through home, a 400 km polygon: only what falls
    on the screen is stepped, and the arc through home crosses the whole width."""
    big = item(0, at(-50_000, 0), mav.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, FENCE, 50_000.0)
    v = mav.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
    huge = tuple(item(k + 1, at(n, e), v, FENCE, 4.0) for k, (n, e) in enumerate(
        [(200_000, -200_000), (200_000, 200_000), (-200_000, 200_000), (-200_000, -200_000)]))  # fmt: skip
    text = render(MapScene(vehicle=HOME, home=HOME, fence=(big, *huge)), scale=1.0)
    row = lines(text)[CY]
    assert sum(is_dots(c) for c in row) >= W - 4  # the arc: flat at this scale, through home
    fitted = choose_viewport(MapScene(home=HOME, fence=(big,)), True, None, 80, 20)
    assert fitted is not None and fitted.scale_m_per_cell == ZOOM_M_PER_CELL[-1]


# --------------------------------------------------------------------- degenerate cases
def test_no_home_centres_on_the_mission() -> None:
    mission = MISSION_ITEMS[2:4]  # two waypoints, no home item
    view = choose_viewport(MapScene(mission=mission), True, None, W, H)
    assert view is not None and view.centre == pytest.approx(at(100, 0), abs=1e-6)
    text = render_map(W, H, MapScene(mission=mission), view)
    assert_exact_size(text, W, H)
    assert "H" not in text.plain and "2" in text.plain and "3" in text.plain
    assert mission_path(mission, None) == [p for _, p in waypoints(mission)]


def test_no_gps_shows_home_and_says_so() -> None:
    text = render(MapScene(vehicle=None, heading_deg=90.0, home=HOME, mission=MISSION_ITEMS))
    assert lines(text)[0].startswith("N↑ no GPS")
    assert glyph(text, CX, CY) == "H" and "→" not in text.plain
    zero = render(MapScene(vehicle=(0.0, 0.0), home=HOME))  # a vehicle without a fix: 0, 0
    assert "no GPS" in lines(zero)[0] and "●" not in zero.plain


def test_nothing_with_a_position_says_it_is_waiting() -> None:
    assert choose_viewport(MapScene(), True, None, W, H) is None
    text = render_map(W, H, MapScene(), None)
    assert_exact_size(text, W, H)
    assert "no position yet" in lines(text)[H // 2]


def test_one_waypoint_fits_and_has_its_leg() -> None:
    scene = MapScene(home=HOME, mission=(item(0, HOME), item(1, at(0, 300))))
    view = choose_viewport(scene, True, None, W, H)
    assert view is not None and view.scale_m_per_cell == 20.0  # 300 m in 18.5 columns
    text = render_map(W, H, scene, view)
    assert glyph(text, CX + 15, CY) == "1" and glyph(text, CX, CY) == "H"
    assert all(is_dots(glyph(text, c, CY)) for c in range(CX + 1, CX + 15))


def test_fit_zoom_takes_the_closest_level_that_shows_everything() -> None:
    # the room: 8.5 rows (20 m each at 10 m a column) and 18.5 columns from the centre
    assert fit_zoom([at(200, 0)], [], HOME, W, H) == 20.0  # 10 rows at 10 m: too many
    assert fit_zoom([at(-160, 0)], [], HOME, W, H) == 10.0
    assert fit_zoom([at(0, 180)], [], HOME, W, H) == 10.0
    assert fit_zoom([at(0, -190)], [], HOME, W, H) == 20.0
    assert fit_zoom([], [(HOME, 100.0)], HOME, W, H) == 10.0  # a circle: its extremes
    assert fit_zoom([], [], HOME, W, H) == ZOOM_M_PER_CELL[0]


def test_follow_or_home_decides_the_centre() -> None:
    scene = MapScene(vehicle=at(30, 30), home=HOME)
    assert choose_viewport(scene, True, 5.0, W, H) == Viewport(at(30, 30), 5.0)
    assert choose_viewport(scene, False, 5.0, W, H) == Viewport(HOME, 5.0)
    no_home = replace(scene, home=None)
    assert choose_viewport(no_home, False, 5.0, W, H) == Viewport(at(30, 30), 5.0)


def test_the_track_and_a_guided_target() -> None:
    track = tuple(at(n, 0) for n in range(0, 80, 2))
    scene = MapScene(vehicle=at(80, 0), home=HOME, track=track, guided_target=at(80, 100))
    text = render(scene, scale=10.0)
    assert glyph(text, CX + 10, CY - 4) == "X"
    assert sum(is_dots(glyph(text, CX, r)) for r in range(CY - 3, CY)) >= 2  # dotted track
    assert any(is_dots(glyph(text, c, CY - 4)) for c in range(CX + 1, CX + 10))  # leg to X


@pytest.mark.parametrize("size", [(20, 8), (12, 4), (8, 3), (3, 1), (1, 1), (0, 0), (80, 24)])
def test_small_terminals_degrade_cleanly(size: tuple[int, int]) -> None:
    w, h = size
    scene = MapScene(vehicle=at(20, 20), heading_deg=45.0, home=HOME, mission=MISSION_ITEMS,
                     fence_radius_m=150.0, fence_ceiling_m=100.0, current_seq=2)  # fmt: skip
    view = choose_viewport(scene, True, None, w, h)
    text = render_map(w, h, scene, view)
    if h == 0:
        assert text.plain == ""
        return
    assert_exact_size(text, w, h)
    if w >= 20 and h >= 8:
        assert "↗" in text.plain and "H" in text.plain
        assert lines(text)[h - 1].startswith("├")  # a scale bar still
        assert lines(text)[0].startswith("N↑")


def test_20_by_8_shows_the_mission() -> None:
    scene = MapScene(vehicle=HOME, heading_deg=0.0, home=HOME, mission=MISSION_ITEMS)
    view = choose_viewport(scene, True, None, 20, 8)
    assert view is not None
    text = render_map(20, 8, scene, view)
    assert_exact_size(text, 20, 8)
    for mark in "↑H234":
        assert mark in text.plain, (mark, text.plain)


def test_the_fence_radius_is_fitted_only_when_there_is_nothing_else() -> None:
    """FENCE_RADIUS (300 m by default) around home alone: the view shows it; with a mission
    the view fits the mission (the circle is drawn, clipped)."""
    alone = MapScene(home=HOME, fence_radius_m=300.0)
    view = choose_viewport(alone, True, None, W, H)
    assert view is not None and view.scale_m_per_cell == 20.0  # 300 m: 7.5 rows at 20 m
    with_mission = replace(alone, mission=MISSION_ITEMS)
    view = choose_viewport(with_mission, True, None, 80, H)
    assert view is not None and view.scale_m_per_cell == 10.0
    text = render_map(80, H, with_mission, view)
    assert is_dots(glyph(text, 40 + 30, CY)) and is_dots(glyph(text, 40 - 30, CY))  # 300 m
