"""Mission, fence and rally items as the MAVLink mission protocol carries them, their checks,
and the QGC WPL 110 text format (what MAVProxy's ``wp save``/``wp load`` and QGroundControl's
``.waypoints`` use) the vehicle keeps them in.

An item is kept in the INT form (``x``/``y`` degE7 for global frames); the float MISSION_ITEM
of older clients is converted on the way in and out. :func:`check_item` says why an item cannot
be flown here (a MAV_MISSION_RESULT and a reason) or None.
"""

from __future__ import annotations

import math
from dataclasses import replace

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from protocol.hil import EARTH_RADIUS_M
from protocol.mission_item import MissionItem

__all__ = ["MissionItem"]  # defined in mission_item (no pymavlink there: the flight core uses it)

MISSION = mavlink.MAV_MISSION_TYPE_MISSION
FENCE = mavlink.MAV_MISSION_TYPE_FENCE
RALLY = mavlink.MAV_MISSION_TYPE_RALLY
TYPES = (MISSION, FENCE, RALLY)
TYPE_NAMES = {MISSION: "mission", FENCE: "fence", RALLY: "rally"}
MAX_ITEMS = 700  # per type (ArduCopter on a 2 MB board keeps ~700 waypoints)

GLOBAL_FRAMES = (
    mavlink.MAV_FRAME_GLOBAL,
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
    mavlink.MAV_FRAME_GLOBAL_INT,
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
)
MISSION_FRAME = mavlink.MAV_FRAME_MISSION

C = mavlink
POSITIONAL = frozenset(
    {C.MAV_CMD_NAV_WAYPOINT, C.MAV_CMD_NAV_LOITER_UNLIM, C.MAV_CMD_NAV_LOITER_TIME,
     C.MAV_CMD_NAV_LAND, C.MAV_CMD_NAV_TAKEOFF, C.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
     C.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION, C.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
     C.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, C.MAV_CMD_NAV_FENCE_RETURN_POINT,
     C.MAV_CMD_NAV_RALLY_POINT}
)  # fmt: skip
SUPPORTED: dict[int, frozenset[int]] = {
    MISSION: frozenset(
        {C.MAV_CMD_NAV_WAYPOINT, C.MAV_CMD_NAV_LOITER_UNLIM, C.MAV_CMD_NAV_LOITER_TIME,
         C.MAV_CMD_NAV_RETURN_TO_LAUNCH, C.MAV_CMD_NAV_LAND, C.MAV_CMD_NAV_TAKEOFF,
         C.MAV_CMD_NAV_DELAY, C.MAV_CMD_CONDITION_DELAY, C.MAV_CMD_CONDITION_YAW,
         C.MAV_CMD_DO_JUMP, C.MAV_CMD_DO_CHANGE_SPEED}
    ),
    FENCE: frozenset(
        {C.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, C.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
         C.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, C.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
         C.MAV_CMD_NAV_FENCE_RETURN_POINT}
    ),
    RALLY: frozenset({C.MAV_CMD_NAV_RALLY_POINT}),
}  # fmt: skip


def offset_deg(
    lat_deg: float, lon_deg: float, north_m: float, east_m: float
) -> tuple[float, float]:
    """The point ``north_m``/``east_m`` from (lat, lon), flat earth as the vehicle reckons."""
    lat = lat_deg + math.degrees(north_m / EARTH_RADIUS_M)
    lon = lon_deg + math.degrees(east_m / (EARTH_RADIUS_M * math.cos(math.radians(lat_deg))))
    return lat, lon


def nav_item(
    seq: int, command: int, lat_deg: float = 0.0, lon_deg: float = 0.0, alt_m: float = 0.0,
    p1: float = 0.0, p2: float = 0.0, p3: float = 0.0, p4: float = 0.0,
    frame: int = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mission_type: int = MISSION,
) -> MissionItem:  # fmt: skip
    """One item from degrees and metres (altitude above home in the default frame)."""
    return MissionItem(
        seq, frame, command, 0, 1, p1, p2, p3, p4, round(lat_deg * 1e7), round(lon_deg * 1e7),
        alt_m, mission_type,
    )  # fmt: skip


def item_from_message(m: object) -> MissionItem | None:
    """A MISSION_ITEM_INT or (legacy, float) MISSION_ITEM as an item; None if it is neither or
    its coordinates are not numbers."""
    kind = m.get_type()  # type: ignore[attr-defined]
    g = m  # the message's fields by name
    if kind == "MISSION_ITEM_INT":
        x, y = int(g.x), int(g.y)  # type: ignore[attr-defined]
    elif kind == "MISSION_ITEM":
        fx, fy = float(g.x), float(g.y)  # type: ignore[attr-defined]
        if not (math.isfinite(fx) and math.isfinite(fy)):
            return None
        global_frame = g.frame in GLOBAL_FRAMES  # type: ignore[attr-defined]
        x, y = (round(fx * 1e7), round(fy * 1e7)) if global_frame else (round(fx), round(fy))
    else:
        return None
    return MissionItem(
        int(g.seq), int(g.frame), int(g.command), int(g.current), int(g.autocontinue),  # type: ignore[attr-defined]
        float(g.param1), float(g.param2), float(g.param3), float(g.param4), x, y, float(g.z),  # type: ignore[attr-defined]
        int(getattr(g, "mission_type", MISSION)),
    )  # fmt: skip


def item_int_message(it: MissionItem, target: tuple[int, int]) -> object:
    return mavlink.MAVLink_mission_item_int_message(
        target[0], target[1], it.seq, it.frame, it.command, it.current, it.autocontinue,
        it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z, it.mission_type,
    )  # fmt: skip


def item_float_message(it: MissionItem, target: tuple[int, int]) -> object:
    g = it.frame in GLOBAL_FRAMES
    x, y = (it.x * 1e-7, it.y * 1e-7) if g else (float(it.x), float(it.y))
    return mavlink.MAVLink_mission_item_message(
        target[0], target[1], it.seq, it.frame, it.command, it.current, it.autocontinue,
        it.param1, it.param2, it.param3, it.param4, x, y, it.z, it.mission_type,
    )  # fmt: skip


def check_item(it: MissionItem, mission_type: int) -> tuple[int, str] | None:
    """Why ``it`` cannot be flown as item ``it.seq`` of a ``mission_type`` list, as
    (MAV_MISSION_RESULT, reason); None when it can. Item 0 of a mission is home: any frame."""
    name = TYPE_NAMES.get(mission_type, str(mission_type))
    if it.mission_type != mission_type:
        return mavlink.MAV_MISSION_INVALID, f"item {it.seq} is not a {name} item"
    if mission_type == MISSION and it.seq == 0:
        return None
    if it.command not in SUPPORTED[mission_type]:
        return (
            mavlink.MAV_MISSION_UNSUPPORTED,
            f"item {it.seq}: command {it.command} not supported in a {name}",
        )
    for i, p in enumerate((it.param1, it.param2, it.param3, it.param4), 1):
        if math.isinf(p):  # NaN is MAVLink's "unchanged / default" (e.g. a waypoint's yaw)
            return getattr(mavlink, f"MAV_MISSION_INVALID_PARAM{i}"), f"item {it.seq}: param{i} {p}"
    if it.command in POSITIONAL:
        if it.frame not in GLOBAL_FRAMES:
            return (
                mavlink.MAV_MISSION_UNSUPPORTED_FRAME,
                f"item {it.seq}: frame {it.frame} not supported (global or relative-altitude)",
            )
        if not -900_000_000 <= it.x <= 900_000_000:
            return mavlink.MAV_MISSION_INVALID_PARAM5_X, f"item {it.seq}: latitude {it.x * 1e-7}"
        if not -1_800_000_000 <= it.y <= 1_800_000_000:
            return mavlink.MAV_MISSION_INVALID_PARAM6_Y, f"item {it.seq}: longitude {it.y * 1e-7}"
        if not (math.isfinite(it.z) and -1000.0 <= it.z <= 10_000.0):
            return mavlink.MAV_MISSION_INVALID_PARAM7, f"item {it.seq}: altitude {it.z}"
    elif it.frame not in (*GLOBAL_FRAMES, MISSION_FRAME):
        return mavlink.MAV_MISSION_UNSUPPORTED_FRAME, f"item {it.seq}: frame {it.frame}"
    return None


def list_problem(items: list[MissionItem], mission_type: int) -> tuple[int, str] | None:
    """Why a whole list cannot be flown (MAV_MISSION_RESULT, reason), or None: a DO_JUMP to
    an item that is not there, a time-of-day NAV_DELAY, a fence polygon of the wrong size."""
    if mission_type == FENCE:
        why = fence_problem(items)
        return (mavlink.MAV_MISSION_INVALID_PARAM1, why) if why else None
    if mission_type != MISSION:
        return None
    for it in items[1:]:
        if it.command == C.MAV_CMD_DO_JUMP and not 1 <= int(it.param1) < len(items):
            return mavlink.MAV_MISSION_INVALID_PARAM1, f"item {it.seq}: DO_JUMP to {it.param1:g}"
        if it.command == C.MAV_CMD_NAV_DELAY and not it.param1 >= 0.0:
            return (
                mavlink.MAV_MISSION_INVALID_PARAM1,
                f"item {it.seq}: NAV_DELAY until a time of day is not supported (param1 ≥ 0 s)",
            )
    return None


def fence_problem(items: list[MissionItem]) -> str:
    """Why a fence list cannot be used ("" when it can): polygons need ≥ 3 vertices, their
    counts must match, circles need a radius."""
    i = 0
    n = len(items)
    while i < n:
        it = items[i]
        if it.command in (
            C.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
            C.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
        ):
            count = int(it.param1)
            if count < 3:
                return f"item {i}: a polygon needs at least 3 vertices (param1 {it.param1:g})"
            if i + count > n or any(
                items[k].command != it.command or int(items[k].param1) != count
                for k in range(i, i + count)
            ):
                return f"item {i}: polygon of {count} vertices is not {count} items long"
            i += count
            continue
        if (
            it.command
            in (C.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, C.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION)
            and not it.param1 > 0.0
        ):
            return f"item {i}: circle radius {it.param1:g} m"
        i += 1
    return ""


# --- QGC WPL 110 --------------------------------------------------------------------------------
WPL_HEADER = "QGC WPL 110"


def to_wpl(items: list[MissionItem]) -> str:
    """The items as QGC WPL 110 text (tab-separated; lat/lon in degrees)."""
    lines = [WPL_HEADER]
    for it in items:
        g = it.frame in GLOBAL_FRAMES
        x, y = (f"{it.x * 1e-7:.7f}", f"{it.y * 1e-7:.7f}") if g else (str(it.x), str(it.y))
        lines.append(
            "\t".join(
                [str(it.seq), str(it.current), str(it.frame), str(it.command)]
                + [repr(p) for p in (it.param1, it.param2, it.param3, it.param4)]
                + [x, y, repr(it.z), str(it.autocontinue)]
            )
        )
    return "\n".join(lines) + "\n"


def from_wpl(text: str, mission_type: int = MISSION) -> tuple[list[MissionItem], list[str]]:
    """Items from QGC WPL 110 text, renumbered in file order; (items, problems by line)."""
    lines = text.splitlines()
    if not lines or not lines[0].strip().startswith("QGC WPL"):
        return [], ["line 1: not a QGC WPL file (expected 'QGC WPL 110')"]
    items: list[MissionItem] = []
    errors: list[str] = []
    for n, line in enumerate(lines[1:], 2):
        if not line.strip():
            continue
        f = line.split("\t") if "\t" in line else line.split()
        if len(f) != 12:
            errors.append(f"line {n}: expected 12 fields, got {len(f)}")
            continue
        try:
            frame, cmd = int(f[2]), int(f[3])
            p = [float(v) for v in f[4:8]]
            fx, fy, z = float(f[8]), float(f[9]), float(f[10])
            it = MissionItem(
                len(items), frame, cmd, int(f[1]), int(f[11]), p[0], p[1], p[2], p[3],
                round(fx * 1e7) if frame in GLOBAL_FRAMES else round(fx),
                round(fy * 1e7) if frame in GLOBAL_FRAMES else round(fy), z, mission_type,
            )  # fmt: skip
        except (ValueError, OverflowError) as exc:
            errors.append(f"line {n}: {exc}")
            continue
        items.append(it)
    return items, errors


def renumbered(items: list[MissionItem]) -> list[MissionItem]:
    return [replace(it, seq=k) for k, it in enumerate(items)]
