"""The mission map: a north-up terminal map of home, the mission, the fence, the rally points,
the vehicle and its track.

:func:`render_map` is pure: a :class:`MapScene` (what there is) and a :class:`Viewport` (where
the view is centred and how far it reaches) → ``height`` lines of exactly ``width`` cells.
Lines and circles are braille dots (:mod:`gcs.widgets.braille`); marks and words are ordinary
characters on top: ``H`` home, the waypoint numbers (the current target in reverse video),
``R`` rally points, ``F`` the fence's return point, ``X`` a GUIDED go-to (a dashed line to
it), the vehicle an arrow by heading (``●``
when the heading is unknown), ``N↑`` top left, the FENCE_RADIUS / ceiling words top right and
a 1-2-5 scale bar bottom left. Everything reads without colour: mission legs are solid, the
fence solid (inclusion) or dashed (exclusion, the FENCE_RADIUS circle), the track dotted.
:func:`choose_viewport` follows the vehicle or centres on home, and fits the zoom to what
there is unless one is given. Projection and shapes: :mod:`gcs.widgets.map_geometry`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from rich.style import Style
from rich.text import Text
from textual import events
from textual.message import Message
from textual.widget import Widget

from protocol.mission import MissionItem

from ._canvas import Canvas
from .braille import DASHED, DOTTED, SOLID, Braille
from .map_geometry import (
    LatLon,
    Projection,
    arrow_for,
    distance_label,
    fence_shapes,
    fit_zoom,
    known,
    mission_path,
    scale_bar,
    step_zoom,
    waypoints,
)

__all__ = ["MapScene", "MissionMap", "Viewport", "choose_viewport", "render_map"]

NAN = math.nan
LEG = Style(color="yellow")
FENCE = Style(color="red")
TRACK = Style(color="cyan")
HOME = Style(color="green", bold=True)
WAYPOINT = Style(color="yellow", bold=True)
CURRENT = Style(color="yellow", bold=True, reverse=True)
VEHICLE = Style(color="bright_white", bold=True)
MARK = Style(color="magenta", bold=True)
WORDS = Style(color="bright_white")
NOTE = Style(color="yellow", bold=True)
SCALE_BAR_MAX_CELLS = 20


@dataclass(frozen=True)
class MapScene:
    """What the map shows (unknown positions: None; unknown numbers: NaN)."""

    vehicle: LatLon | None = None
    heading_deg: float = NAN
    home: LatLon | None = None
    track: tuple[LatLon, ...] = ()
    mission: tuple[MissionItem, ...] = ()
    current_seq: int = -1  # MISSION_CURRENT: the waypoint flown to
    fence: tuple[MissionItem, ...] = ()
    rally: tuple[MissionItem, ...] = ()
    fence_radius_m: float = NAN  # FENCE_RADIUS: a circle around home
    fence_ceiling_m: float = NAN  # FENCE_ALT_MAX
    fence_enabled: bool | None = None  # FENCE_ENABLE (None: not reported)
    guided_target: LatLon | None = None  # a GUIDED go-to being flown


@dataclass(frozen=True)
class Viewport:
    centre: LatLon
    scale_m_per_cell: float


def _fit_things(scene: MapScene) -> tuple[list[LatLon], list[tuple[LatLon, float]]]:
    """Every position worth seeing, and the circles (centre, radius_m). The FENCE_RADIUS
    circle (300 m by default) only when there is no mission or fence list: fitting it would
    make a small mission a speck."""
    shapes = fence_shapes(scene.fence)
    points: list[LatLon] = [p for p in (scene.vehicle, scene.home, scene.guided_target)
                            if p is not None]  # fmt: skip
    points += [p for _, p in waypoints(scene.mission)]
    points += [v for _, poly in shapes.polygons for v in poly] + list(shapes.returns)
    points += [(r.lat_deg, r.lon_deg) for r in scene.rally]
    circles = [(c, r) for _, c, r in shapes.circles]
    lists = waypoints(scene.mission) or shapes.polygons or shapes.circles
    radius = scene.fence_radius_m
    if not lists and known(scene.home) and math.isfinite(radius) and radius > 0:
        circles.append((scene.home, radius))  # type: ignore[arg-type]
    return [p for p in points if known(p)], circles


def choose_viewport(scene: MapScene, follow: bool, zoom_m_per_cell: float | None,
                    width: int, height: int) -> Viewport | None:  # fmt: skip
    """Centred on the vehicle (``follow``) or on home, else on whatever there is; the zoom
    given, or the closest that shows everything. None: nothing has a position yet."""
    points, circles = _fit_things(scene)
    order = [scene.vehicle, scene.home] if follow else [scene.home, scene.vehicle]
    centre = next((p for p in order if known(p)), None)
    if centre is None:
        centre = points[0] if points else (circles[0][0] if circles else None)
    if centre is None:
        return None
    scale = zoom_m_per_cell or fit_zoom(points, circles, centre, width, height)
    return Viewport(centre, scale)


# --------------------------------------------------------------------- drawing
def _shapes(dots: Braille, proj: Projection, scene: MapScene) -> None:
    shapes = fence_shapes(scene.fence)
    per_m = proj.dots_per_m()
    for inclusion, poly in shapes.polygons:
        dots.polyline([proj.dot_xy(v) for v in poly], FENCE, SOLID if inclusion else DASHED,
                      closed=True)  # fmt: skip
    for inclusion, c, r in shapes.circles:
        dots.circle(*proj.dot_xy(c), r * per_m, FENCE, SOLID if inclusion else DASHED)
    if known(scene.home) and math.isfinite(scene.fence_radius_m) and scene.fence_radius_m > 0:
        dots.circle(*proj.dot_xy(scene.home), scene.fence_radius_m * per_m, FENCE, DASHED)  # type: ignore[arg-type]
    dots.polyline([proj.dot_xy(p) for p in mission_path(scene.mission, scene.home)], LEG)
    dots.polyline([proj.dot_xy(p) for p in scene.track if known(p)], TRACK, DOTTED)
    if known(scene.vehicle) and known(scene.guided_target):
        dots.line(*proj.dot_xy(scene.vehicle), *proj.dot_xy(scene.guided_target), MARK, DASHED)  # type: ignore[arg-type]


def _mark(canvas: Canvas, proj: Projection, p: LatLon | None, text: str, style: Style) -> None:
    if known(p):
        col, row = proj.cell(p)  # type: ignore[arg-type]
        canvas.put(col, row, text, style)


def _marks(canvas: Canvas, proj: Projection, scene: MapScene) -> None:
    for p in fence_shapes(scene.fence).returns:
        _mark(canvas, proj, p, "F", MARK)
    for r in scene.rally:
        _mark(canvas, proj, (r.lat_deg, r.lon_deg), "R", MARK)
    _mark(canvas, proj, scene.guided_target, "X", MARK)
    for seq, p in waypoints(scene.mission):
        _mark(canvas, proj, p, str(seq), CURRENT if seq == scene.current_seq else WAYPOINT)
    home, vehicle = scene.home, scene.vehicle
    if known(home):
        col, row = proj.cell(home)  # type: ignore[arg-type]
        if known(vehicle) and proj.cell(vehicle) == (col, row):  # type: ignore[arg-type]
            col -= 1  # the vehicle sits on home (on the ground): H beside it
        canvas.put(col, row, "H", HOME)
    _mark(canvas, proj, vehicle, arrow_for(scene.heading_deg), VEHICLE)


def _fence_words(scene: MapScene) -> list[str]:
    """What the top right says of FENCE_RADIUS / FENCE_ALT_MAX: all of it first, then shorter
    forms for a narrow map (a fence switched off always says so)."""
    words = []
    if math.isfinite(scene.fence_radius_m) and scene.fence_radius_m > 0:
        words.append(f"fence {distance_label(scene.fence_radius_m)}")
    if math.isfinite(scene.fence_ceiling_m):
        words.append(f"ceiling {scene.fence_ceiling_m:g} m")
    if not words:
        return []
    off = " · off" if scene.fence_enabled is False else ""
    return [" · ".join(words) + off, *(w + off for w in words), *(["fence off"] if off else [])]


def _overlays(canvas: Canvas, scene: MapScene, scale_m_per_cell: float) -> None:
    w, h = canvas.width, canvas.height
    top = "N↑" + ("" if known(scene.vehicle) else " no GPS")
    if h >= 3 or w >= 30:
        canvas.put(0, 0, top if len(top) <= w else "N↑", WORDS)
    for text in _fence_words(scene):  # all of it, else the first form that fits
        if len(text) <= w - len(top) - 1 and h >= 2:
            canvas.put(w - len(text), 0, text, NOTE)
            break
    if h < 2:
        return
    for max_cells in (SCALE_BAR_MAX_CELLS, w // 3, w // 4):
        bar = scale_bar(scale_m_per_cell, max(0, min(max_cells, w - 8)))
        if bar is None:
            continue
        metres, cells = bar
        label = " " + distance_label(metres)
        if cells + len(label) <= w:
            pad = " " if cells + len(label) < w else ""  # the label apart from what is behind
            canvas.put(0, h - 1, "├" + "─" * (cells - 2) + "┤" + label + pad, WORDS)
            return


def render_map(width: int, height: int, scene: MapScene, view: Viewport | None) -> Text:
    """The map (see module); never raises, whatever the scene."""
    width, height = max(0, int(width)), max(0, int(height))
    canvas = Canvas(width, height)
    if width == 0 or height == 0:
        return canvas.to_text()
    if view is None or not known(view.centre) or not view.scale_m_per_cell > 0:
        note = "no position yet" if width < 32 else "no position yet: waiting for GPS"
        canvas.put_centered(height // 2, note, NOTE)
        canvas.put(0, 0, "N↑", WORDS)
        return canvas.to_text()
    proj = Projection(view.centre, view.scale_m_per_cell, width, height)
    dots = Braille(width, height)
    _shapes(dots, proj, scene)
    dots.paint(canvas)
    _marks(canvas, proj, scene)
    _overlays(canvas, scene, view.scale_m_per_cell)
    return canvas.to_text()


class MissionMap(Widget):
    """The map widget: :meth:`show` a scene; :meth:`zoom`, :meth:`fit` and :attr:`follow`
    move the view (the screen binds the keys)."""

    DEFAULT_CSS = "MissionMap { height: 1fr; min-height: 1; }"

    def __init__(self, *, id: str | None = None) -> None:
        super().__init__(id=id)
        self.scene = MapScene()
        self.follow = True  # centred on the vehicle; False: on home
        self.zoom_m_per_cell: float | None = None  # None: fitted to what there is

    def show(self, scene: MapScene) -> None:
        if scene != self.scene:
            self.scene = scene
            self.refresh()

    def viewport(self) -> Viewport | None:
        size = self.size
        return choose_viewport(self.scene, self.follow, self.zoom_m_per_cell, size.width,
                               size.height)  # fmt: skip

    def zoom(self, steps: int) -> None:
        """``steps`` levels closer in (positive) or out (negative); the view stops fitting."""
        view = self.viewport()
        current = view.scale_m_per_cell if view is not None else 10.0
        self.zoom_m_per_cell = step_zoom(current, steps)
        self.refresh()

    def fit(self) -> None:
        self.zoom_m_per_cell = None
        self.refresh()

    def toggle_follow(self) -> bool:
        self.follow = not self.follow
        self.refresh()
        return self.follow

    def render(self) -> Text:
        size = self.size
        return render_map(size.width, size.height, self.scene, self.viewport())

    class Picked(Message):
        """A point picked on the map with the mouse (lat, lon degrees)."""

        def __init__(self, lat_deg: float, lon_deg: float) -> None:
            super().__init__()
            self.lat_deg = lat_deg
            self.lon_deg = lon_deg

    def point_at(self, x: int, y: int) -> LatLon | None:
        """The lat/lon at the middle of cell (x, y), or None while there is no view."""
        view = self.viewport()
        if view is None or not known(view.centre):
            return None
        size = self.size
        proj = Projection(view.centre, view.scale_m_per_cell, size.width, size.height)
        return proj.latlon(x + 0.5, y + 0.5)

    def on_click(self, event: events.Click) -> None:
        p = self.point_at(event.x, event.y)
        if p is not None:
            self.post_message(self.Picked(p[0], p[1]))
