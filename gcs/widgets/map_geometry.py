"""What the map draws, as plain geometry (pure): the projection, zoom levels and the scale bar,
and the shapes a mission and a fence list hold.

**Projection.** Local flat earth around the view centre (north up): east/north metres from
the centre are ``Δlon · cos(lat₀) · R·π/180`` and ``Δlat · R·π/180``. At the few kilometres a
multirotor flies the error is far below a cell. A terminal cell is about twice as tall as it is
wide (the horizon widget's ``CELL_ASPECT``), so a cell column spans ``scale_m_per_cell`` metres
and a row twice that; the 2 × 4 braille dots of a cell are then square, half a column apart.

**Lists.** Item 0 of a mission is home (docs/architecture.md §3 "Missions"); the waypoints are
the later items with a position (navigation commands in a global frame, lat/lon not 0). An
RTL item sends the path back home. Fence polygons are runs of vertex items (param1: the vertex
count), circles carry their radius in param1.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from protocol.mission import GLOBAL_FRAMES, MissionItem
from protocol.mission import mavlink as C

__all__ = [
    "ZOOM_M_PER_CELL",
    "FenceShapes",
    "LatLon",
    "Projection",
    "arrow_for",
    "distance_label",
    "fence_shapes",
    "fit_zoom",
    "mission_path",
    "scale_bar",
    "waypoints",
]

LatLon = tuple[float, float]
M_PER_DEG = 6_378_137.0 * math.pi / 180.0  # WGS-84 equatorial radius, metres per degree
ZOOM_M_PER_CELL: tuple[float, ...] = tuple(
    m * 10.0**e for e in range(-1, 5) for m in (1.0, 2.0, 5.0)
)[2:-4]  # 0.5 m … 2 km per cell column, 1-2-5 steps
SCALE_BAR_MIN_CELLS = 4  # with 1-2-5 zoom levels every bar of ≥ 4 cells is a whole number
ARROWS = "↑↗→↘↓↙←↖"  # heading 0°, 45°, … (north up)
NO_HEADING = "●"

NAV_WITH_POSITION = frozenset(
    {C.MAV_CMD_NAV_WAYPOINT, C.MAV_CMD_NAV_LOITER_UNLIM, C.MAV_CMD_NAV_LOITER_TURNS,
     C.MAV_CMD_NAV_LOITER_TIME, C.MAV_CMD_NAV_LAND, C.MAV_CMD_NAV_TAKEOFF,
     C.MAV_CMD_NAV_SPLINE_WAYPOINT, C.MAV_CMD_NAV_LOITER_TO_ALT}
)  # fmt: skip
POLY_INCLUSION = C.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
POLY_EXCLUSION = C.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
CIRCLE_INCLUSION = C.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION
CIRCLE_EXCLUSION = C.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION
FENCE_RETURN = C.MAV_CMD_NAV_FENCE_RETURN_POINT


def known(p: LatLon | None) -> bool:
    """A position: finite, and not the (0, 0) a vehicle without a fix reports."""
    return p is not None and all(math.isfinite(v) for v in p) and p != (0.0, 0.0)


@dataclass(frozen=True)
class Projection:
    """Lat/lon ↔ cells of a ``width`` × ``height`` grid centred on ``centre`` (see module)."""

    centre: LatLon
    scale_m_per_cell: float
    width: int
    height: int

    def metres(self, p: LatLon) -> tuple[float, float]:
        """(east_m, north_m) of ``p`` from the centre."""
        lat0, lon0 = self.centre
        east = (p[1] - lon0) * M_PER_DEG * math.cos(math.radians(lat0))
        return east, (p[0] - lat0) * M_PER_DEG

    def cell_xy(self, p: LatLon) -> tuple[float, float]:
        """Fractional (column, row) of ``p``. The centre is the middle of cell (width // 2,
        height // 2): what sits there (the vehicle followed) does not flicker between cells."""
        east, north = self.metres(p)
        return (self.width // 2 + 0.5 + east / self.scale_m_per_cell,
                self.height // 2 + 0.5 - north / (2.0 * self.scale_m_per_cell))  # fmt: skip

    def latlon(self, col: float, row: float) -> LatLon:
        """The point at fractional (column, row): :meth:`cell_xy` inverted."""
        lat0, lon0 = self.centre
        east = (col - (self.width // 2 + 0.5)) * self.scale_m_per_cell
        north = -(row - (self.height // 2 + 0.5)) * 2.0 * self.scale_m_per_cell
        return (lat0 + north / M_PER_DEG,
                lon0 + east / (M_PER_DEG * math.cos(math.radians(lat0))))  # fmt: skip

    def cell(self, p: LatLon) -> tuple[int, int]:
        col, row = self.cell_xy(p)
        return math.floor(col), math.floor(row)

    def dot_xy(self, p: LatLon) -> tuple[float, float]:
        col, row = self.cell_xy(p)
        return 2.0 * col, 4.0 * row

    def dots_per_m(self) -> float:
        return 2.0 / self.scale_m_per_cell

    def inside(self, p: LatLon, margin_cells: int = 0) -> bool:
        col, row = self.cell_xy(p)
        m = margin_cells
        return m <= col < self.width - m and m <= row < self.height - m


def arrow_for(heading_deg: float) -> str:
    """The arrow nearest ``heading_deg`` (north up; ``●`` when it is unknown)."""
    if not math.isfinite(heading_deg):
        return NO_HEADING
    return ARROWS[round((heading_deg % 360.0) / 45.0) % 8]


def distance_label(metres: float) -> str:
    """``500 m``, ``1 km``, ``2.5 km``, ``0.5 m``."""
    if metres >= 1000.0:
        return f"{metres / 1000.0:g} km"
    return f"{metres:g} m"


def scale_bar(scale_m_per_cell: float, max_cells: int) -> tuple[float, int] | None:
    """The longest 1-2-5 distance whose bar fits ``max_cells``: (metres, cells); None when not
    even ``SCALE_BAR_MIN_CELLS`` fit."""
    if not (math.isfinite(scale_m_per_cell) and scale_m_per_cell > 0.0):
        return None
    best = None
    for e in range(-1, 8):
        for m in (1.0, 2.0, 5.0):
            metres = m * 10.0**e
            cells = metres / scale_m_per_cell
            if SCALE_BAR_MIN_CELLS - 1e-9 <= cells <= max_cells + 1e-9:
                best = (metres, round(cells))
    return best


def waypoints(mission: Sequence[MissionItem]) -> list[tuple[int, LatLon]]:
    """(seq, position) of the items after home that have a position (see module)."""
    out = []
    for it in mission:
        if it.seq == 0 or it.command not in NAV_WITH_POSITION or it.frame not in GLOBAL_FRAMES:
            continue
        p = (it.lat_deg, it.lon_deg)
        if known(p):
            out.append((it.seq, p))
    return out


def mission_path(mission: Sequence[MissionItem], home: LatLon | None) -> list[LatLon]:
    """The legs flown: from home through every waypoint; an RTL item goes back home."""
    start = [home] if known(home) else []
    path: list[LatLon] = list(start)  # type: ignore[arg-type]
    wps = dict(waypoints(mission))
    for it in mission:
        if it.seq in wps:
            path.append(wps[it.seq])
        elif it.command == C.MAV_CMD_NAV_RETURN_TO_LAUNCH and it.seq > 0 and start:
            path.append(start[0])  # type: ignore[arg-type]
    return path


@dataclass(frozen=True)
class FenceShapes:
    polygons: tuple[tuple[bool, tuple[LatLon, ...]], ...] = ()  # (inclusion, vertices)
    circles: tuple[tuple[bool, LatLon, float], ...] = ()  # (inclusion, centre, radius_m)
    returns: tuple[LatLon, ...] = ()


def fence_shapes(fence: Sequence[MissionItem]) -> FenceShapes:
    """The fence list as shapes: a polygon is the next ``param1`` vertex items of one kind (a
    run of them when param1 is not a usable count)."""
    polygons, circles, returns = [], [], []
    items = [it for it in fence if known((it.lat_deg, it.lon_deg))]
    i = 0
    while i < len(items):
        it = items[i]
        if it.command in (POLY_INCLUSION, POLY_EXCLUSION):
            n = int(it.param1) if math.isfinite(it.param1) and it.param1 >= 3 else 0
            run = [it]
            while i + len(run) < len(items) and items[i + len(run)].command == it.command:
                if n and len(run) >= n:
                    break
                run.append(items[i + len(run)])
            polygons.append((it.command == POLY_INCLUSION,
                             tuple((v.lat_deg, v.lon_deg) for v in run)))  # fmt: skip
            i += len(run)
            continue
        if it.command in (CIRCLE_INCLUSION, CIRCLE_EXCLUSION) and it.param1 > 0.0:
            circles.append((it.command == CIRCLE_INCLUSION, (it.lat_deg, it.lon_deg), it.param1))
        elif it.command == FENCE_RETURN:
            returns.append((it.lat_deg, it.lon_deg))
        i += 1
    return FenceShapes(tuple(polygons), tuple(circles), tuple(returns))


def _extent_points(points: Iterable[LatLon], circles: Iterable[tuple[LatLon, float]],
                   proj: Projection) -> list[tuple[float, float]]:  # fmt: skip
    """(east_m, north_m) of every point and the four extremes of every circle."""
    out = [proj.metres(p) for p in points if known(p)]
    for c, r in circles:
        e, n = proj.metres(c)
        out += [(e - r, n), (e + r, n), (e, n - r), (e, n + r)]
    return out


def fit_zoom(points: Iterable[LatLon], circles: Iterable[tuple[LatLon, float]],
             centre: LatLon, width: int, height: int) -> float:  # fmt: skip
    """The closest zoom level (m per cell) that shows every point and circle around ``centre``
    with a cell to spare; the closest level of all when there is nothing to fit."""
    probe = Projection(centre, 1.0, width, height)
    pts = _extent_points(points, circles, probe)
    # the room on the narrower side of the centre (the middle of cell width // 2), less a cell
    half_w = max(0.5, width - width // 2 - 1.5)
    half_h = max(0.5, height - height // 2 - 1.5)
    for level in ZOOM_M_PER_CELL:
        if all(abs(e) / level <= half_w and abs(n) / (2.0 * level) <= half_h for e, n in pts):
            return level
    return ZOOM_M_PER_CELL[-1]


def step_zoom(m_per_cell: float, steps: int) -> float:
    """The zoom level ``steps`` closer in (positive) or farther out (negative)."""
    levels = ZOOM_M_PER_CELL
    i = min(range(len(levels)), key=lambda k: abs(math.log(levels[k] / m_per_cell)))
    return levels[max(0, min(len(levels) - 1, i - steps))]
