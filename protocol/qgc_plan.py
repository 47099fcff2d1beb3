"""QGroundControl ``.plan`` files (JSON, ``fileType`` "Plan", version 1) ↔ the three lists of a
:class:`~protocol.mission_files.MissionFile`; use :func:`protocol.mission_files.read_mission_file`
and ``write_mission_file``, which come here by content / suffix.

Reading: ``mission.items`` are SimpleItems (``params`` [p1..p4, lat, lon, alt], ``null`` = NaN);
``mission.plannedHomePosition`` [lat, lon, alt AMSL] becomes item 0; a DO_JUMP's param1 names a
``doJumpId`` and becomes that item's sequence number. ``geoFence.polygons`` →
NAV_FENCE_POLYGON_VERTEX_INCLUSION/EXCLUSION (param1 = vertex count), ``geoFence.circles`` →
NAV_FENCE_CIRCLE_INCLUSION/EXCLUSION (param1 = radius m), ``geoFence.breachReturn`` →
NAV_FENCE_RETURN_POINT; ``rallyPoints.points`` (version 2 ``[lat, lon, alt]`` above home, or
version 3 ``{coordinate, frame}``) → NAV_RALLY_POINT. A ComplexItem (survey, corridor or
structure scan) is refused: it is QGroundControl's own and has no MAVLink form until
QGroundControl expands it. An empty ``items`` list is no mission (no home item either).

Writing: ``doJumpId`` = the item's sequence number (so a DO_JUMP's param1 stays as it is), the
``_INT`` frames as their float twins (a .plan carries degrees, QGroundControl writes 0/3/10),
NaN as ``null``; fence polygons are grouped by their vertex count; rally points as version 2
when every one is above home, else version 3.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from protocol import mission as pm
from protocol.mission import FENCE, MISSION, RALLY, MissionItem
from protocol.mission_files import MissionFile, MissionFileError, check

C = mavlink
POLYGON_CMDS = {True: C.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                False: C.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION}  # fmt: skip
CIRCLE_CMDS = {True: C.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
               False: C.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION}  # fmt: skip
RELATIVE_FRAMES = (C.MAV_FRAME_GLOBAL_RELATIVE_ALT, C.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
FIRMWARE_ARDUPILOT = C.MAV_AUTOPILOT_ARDUPILOTMEGA  # the dialect we speak (docs/architecture §3)
VEHICLE_QUADROTOR = C.MAV_TYPE_QUADROTOR
# A .plan carries degrees whatever the frame: QGroundControl writes the float frames
PLAN_FRAMES = {C.MAV_FRAME_GLOBAL_INT: C.MAV_FRAME_GLOBAL,
               C.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: C.MAV_FRAME_GLOBAL_RELATIVE_ALT,
               C.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: C.MAV_FRAME_GLOBAL_TERRAIN_ALT}  # fmt: skip
HOVER_SPEED_MPS = 5.0  # WPNAV_SPEED's default, 500 cm/s (README "Position flight")


class _Json:
    """Typed access into a parsed .plan, each failure a MissionFileError with its JSON path."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.vehicle_checks = True  # also refuse what this vehicle cannot fly

    def fail(self, where: str, why: str) -> MissionFileError:
        return MissionFileError(self.path, where, why)

    def obj(self, v: Any, where: str) -> dict[str, Any]:
        if not isinstance(v, dict):
            raise self.fail(where, f"expected an object, got {_kind(v)}")
        return v

    def arr(self, v: Any, where: str, n: int | tuple[int, ...] | None = None) -> list[Any]:
        if not isinstance(v, list):
            raise self.fail(where, f"expected an array, got {_kind(v)}")
        sizes = (n,) if isinstance(n, int) else n
        if sizes is not None and len(v) not in sizes:
            want = " or ".join(str(s) for s in sizes)
            raise self.fail(where, f"expected {want} values, got {len(v)}")
        return v

    def num(self, v: Any, where: str, null_ok: bool = True) -> float:
        if v is None and null_ok:
            return math.nan
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise self.fail(where, f"expected a number, got {_kind(v)}")
        return float(v)

    def int_(self, v: Any, where: str) -> int:
        x = self.num(v, where, null_ok=False)
        if not x.is_integer():
            raise self.fail(where, f"expected an integer, got {v!r}")
        return int(x)

    def whole(self, v: Any, where: str) -> int:
        """A number rounded as the WPL reader rounds it (null is 0)."""
        x = 0.0 if v is None else self.num(v, where)
        if not math.isfinite(x):
            raise self.fail(where, f"expected a finite number, got {v!r}")
        return round(x)

    def bool_(self, v: Any, where: str) -> bool:
        if not isinstance(v, bool):
            raise self.fail(where, f"expected true or false, got {_kind(v)}")
        return v

    def deg(self, v: Any, where: str, limit: float) -> int:
        """Degrees → degE7, within ±``limit``."""
        x = self.num(v, where, null_ok=False)
        if not (math.isfinite(x) and -limit <= x <= limit):
            raise self.fail(where, f"{'latitude' if limit == 90 else 'longitude'} {v!r}")
        return round(x * 1e7)

    def latlon(self, v: Any, where: str, n: int | tuple[int, ...] = 2) -> tuple[int, int]:
        a = self.arr(v, where, n)
        return self.deg(a[0], f"{where}[0]", 90), self.deg(a[1], f"{where}[1]", 180)


def _kind(v: Any) -> str:
    return "null" if v is None else type(v).__name__.replace("dict", "object").replace(
        "list", "array").replace("str", "string")  # fmt: skip


def read_plan(path: Path, text: str, vehicle_checks: bool = True) -> MissionFile:
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise MissionFileError(path, f"line {exc.lineno} column {exc.colno}",
                               f"not valid JSON: {exc.msg}") from None  # fmt: skip
    j = _Json(path)
    j.vehicle_checks = vehicle_checks
    doc = j.obj(doc, "(top level)")
    if doc.get("fileType") != "Plan":
        raise j.fail("fileType", f"expected \"Plan\", got {doc.get('fileType')!r}")
    if doc.get("version") != 1:
        raise j.fail("version", f"version {doc.get('version')!r} not supported (1)")
    f = MissionFile()
    f.mission = _plan_mission(j, j.obj(doc.get("mission"), "mission"))
    if doc.get("geoFence") is not None:
        f.fence = _plan_fence(j, j.obj(doc["geoFence"], "geoFence"))
    if doc.get("rallyPoints") is not None:
        f.rally = _plan_rally(j, j.obj(doc["rallyPoints"], "rallyPoints"))
    return f


def _plan_mission(j: _Json, m: dict[str, Any]) -> list[MissionItem]:
    raw = j.arr(m.get("items"), "mission.items")
    if not raw:
        return []  # no items: no mission (an empty list on the vehicle has no home item either)
    hx, hy = j.latlon(m.get("plannedHomePosition"), "mission.plannedHomePosition", 3)
    h_alt = j.num(m["plannedHomePosition"][2], "mission.plannedHomePosition[2]", null_ok=False)
    items = [MissionItem(0, C.MAV_FRAME_GLOBAL, C.MAV_CMD_NAV_WAYPOINT, 0, 1, x=hx, y=hy,
                         z=h_alt)]  # fmt: skip
    jump_ids: dict[int, int] = {}
    for i, r in enumerate(raw):
        w = f"mission.items[{i}]"
        r = j.obj(r, w)
        if r.get("type") == "ComplexItem":
            what = r.get("complexItemType", "complex item")
            raise j.fail(w, f"ComplexItem {what!r} is not supported (surveys, corridor and "
                            "structure scans are QGroundControl's own; only SimpleItems)")  # fmt: skip
        if r.get("type") != "SimpleItem":
            raise j.fail(f"{w}.type", f"expected \"SimpleItem\", got {r.get('type')!r}")
        cmd = j.int_(r.get("command"), f"{w}.command")
        frame = j.int_(r.get("frame"), f"{w}.frame")
        p = j.arr(r.get("params"), f"{w}.params", 7)
        params = [j.num(p[k], f"{w}.params[{k}]") for k in range(4)]
        if frame in pm.GLOBAL_FRAMES:
            x = j.deg(p[4], f"{w}.params[4]", 90) if p[4] is not None else 0
            y = j.deg(p[5], f"{w}.params[5]", 180) if p[5] is not None else 0
        else:  # not a global position: x, y as MISSION_ITEM_INT carries them (whole numbers)
            x, y = (j.whole(p[k], f"{w}.params[{k}]") for k in (4, 5))
        z = j.num(p[6], f"{w}.params[6]")
        auto = j.bool_(r.get("autoContinue", True), f"{w}.autoContinue")
        seq = len(items)
        if "doJumpId" in r:
            jid = j.int_(r["doJumpId"], f"{w}.doJumpId")
            if jid in jump_ids:
                raise j.fail(f"{w}.doJumpId", f"{jid} is also item {jump_ids[jid] - 1}'s")
            jump_ids[jid] = seq
        items.append(MissionItem(seq, frame, cmd, 0, int(auto), *params, x, y, z, MISSION))
    for i, it in enumerate(items[1:]):
        if it.command == C.MAV_CMD_DO_JUMP:
            where = f"mission.items[{i}].params[0]"
            target = jump_ids.get(int(it.param1)) if math.isfinite(it.param1) else None
            if target is None:
                raise j.fail(where, f"DO_JUMP to doJumpId {it.param1:g}: no item has it")
            items[it.seq] = replace(it, param1=float(target))
    for i, it in enumerate(items[1:]):
        if j.vehicle_checks:
            check(j.path, f"mission.items[{i}]", it, MISSION)
    return items


def _plan_fence(j: _Json, g: dict[str, Any]) -> list[MissionItem]:
    out: list[MissionItem] = []

    def add(cmd: int, xy: tuple[int, int], p1: float, where: str, frame: int = C.MAV_FRAME_GLOBAL,
            z: float = 0.0) -> None:  # fmt: skip
        it = MissionItem(len(out), frame, cmd, 0, 1, p1, 0.0, 0.0, 0.0, *xy, z, FENCE)
        if j.vehicle_checks:
            check(j.path, where, it, FENCE)
        out.append(it)

    for i, poly in enumerate(j.arr(g.get("polygons", []), "geoFence.polygons")):
        w = f"geoFence.polygons[{i}]"
        poly = j.obj(poly, w)
        inclusion = j.bool_(poly.get("inclusion", True), f"{w}.inclusion")
        verts = j.arr(poly.get("polygon"), f"{w}.polygon")
        if len(verts) < 3:
            raise j.fail(f"{w}.polygon", f"a polygon needs 3 vertices or more, got {len(verts)}")
        for k, v in enumerate(verts):
            add(POLYGON_CMDS[inclusion], j.latlon(v, f"{w}.polygon[{k}]"), float(len(verts)),
                f"{w}.polygon[{k}]")  # fmt: skip
    for i, circ in enumerate(j.arr(g.get("circles", []), "geoFence.circles")):
        w = f"geoFence.circles[{i}]"
        circ = j.obj(circ, w)
        if circ.get("homeCentered"):
            raise j.fail(f"{w}.homeCentered", "a home-centred circle is not supported")
        c = j.obj(circ.get("circle"), f"{w}.circle")
        radius_m = j.num(c.get("radius"), f"{w}.circle.radius", null_ok=False)
        if not (math.isfinite(radius_m) and radius_m > 0):
            raise j.fail(f"{w}.circle.radius", f"radius {radius_m:g} m: must be > 0")
        inclusion = j.bool_(circ.get("inclusion", True), f"{w}.inclusion")
        add(CIRCLE_CMDS[inclusion], j.latlon(c.get("center"), f"{w}.circle.center"), radius_m, w)
    if g.get("breachReturn") is not None:
        w = "geoFence.breachReturn"
        a = j.arr(g["breachReturn"], w, (2, 3))
        z = j.num(a[2], f"{w}[2]", null_ok=False) if len(a) == 3 else 0.0
        add(C.MAV_CMD_NAV_FENCE_RETURN_POINT, j.latlon(a, w, (2, 3)), 0.0, w,
            C.MAV_FRAME_GLOBAL_RELATIVE_ALT, z)  # fmt: skip
    return out


def _plan_rally(j: _Json, r: dict[str, Any]) -> list[MissionItem]:
    out: list[MissionItem] = []
    for i, pt in enumerate(j.arr(r.get("points", []), "rallyPoints.points")):
        w = f"rallyPoints.points[{i}]"
        if isinstance(pt, dict):  # version 3: {coordinate, frame}
            frame = j.int_(pt.get("frame", C.MAV_FRAME_GLOBAL_RELATIVE_ALT), f"{w}.frame")
            w = f"{w}.coordinate"
            pt = pt.get("coordinate")
        else:  # version 2: [lat, lon, alt above home]
            frame = C.MAV_FRAME_GLOBAL_RELATIVE_ALT
        a = j.arr(pt, w, 3)
        x, y = j.latlon(a, w, 3)
        it = MissionItem(len(out), frame, C.MAV_CMD_NAV_RALLY_POINT, 0, 1, x=x, y=y,
                         z=j.num(a[2], f"{w}[2]", null_ok=False), mission_type=RALLY)  # fmt: skip
        if j.vehicle_checks:
            check(j.path, w, it, RALLY)
        out.append(it)
    return out


# --- writing ------------------------------------------------------------------------------
def _nan_null(x: float) -> float | None:
    return None if math.isnan(x) else float(x)


def _deg(v: int) -> float:
    return round(v * 1e-7, 7)


def plan_document(path: Path | str, f: MissionFile) -> dict[str, Any]:
    """``f`` as a QGroundControl .plan document (a dict for ``json.dump``)."""
    mission = pm.renumbered(f.mission)
    items = []
    for it in mission[1:]:
        g = it.frame in pm.GLOBAL_FRAMES
        x, y = (_deg(it.x), _deg(it.y)) if g else (it.x, it.y)
        items.append({
            "autoContinue": bool(it.autocontinue), "command": it.command,
            "doJumpId": it.seq,  # = its sequence number, so a DO_JUMP's param1 stays as it is
            "frame": PLAN_FRAMES.get(it.frame, it.frame),
            "params": [_nan_null(p) for p in (it.param1, it.param2, it.param3, it.param4)]
            + [x, y, _nan_null(it.z)],
            "type": "SimpleItem",
        })  # fmt: skip
    anchor = mission[0] if mission else next(iter(f.fence + f.rally), None)
    home = [_deg(anchor.x), _deg(anchor.y), float(anchor.z) if mission else 0.0] if anchor else [0.0] * 3
    return {
        "fileType": "Plan",
        "geoFence": _fence_document(path, f.fence),
        "groundStation": "quadpilot",
        "mission": {
            "cruiseSpeed": 15,
            "firmwareType": FIRMWARE_ARDUPILOT,
            "globalPlanAltitudeMode": 1,
            "hoverSpeed": HOVER_SPEED_MPS,
            "items": items,
            "plannedHomePosition": home,
            "vehicleType": VEHICLE_QUADROTOR,
            "version": 2,
        },
        "rallyPoints": _rally_document(f.rally),
        "version": 1,
    }


def _fence_document(path: Path | str, fence: list[MissionItem]) -> dict[str, Any]:
    polygons: list[dict[str, Any]] = []
    circles: list[dict[str, Any]] = []
    doc: dict[str, Any] = {"circles": circles, "polygons": polygons, "version": 2}
    k = 0
    while k < len(fence):
        it = fence[k]
        where = f"fence item {k}"
        if it.command in POLYGON_CMDS.values():
            n = int(it.param1) if math.isfinite(it.param1) else 0
            group = fence[k : k + n]
            if n < 3 or len(group) < n or any(g.command != it.command for g in group):
                raise MissionFileError(path, where, f"polygon of {it.param1:g} vertices does not "
                                                    "match the items that follow")  # fmt: skip
            polygons.append({
                "inclusion": it.command == POLYGON_CMDS[True],
                "polygon": [[_deg(g.x), _deg(g.y)] for g in group], "version": 1,
            })  # fmt: skip
            k += n
            continue
        if it.command in CIRCLE_CMDS.values():
            circles.append({"circle": {"center": [_deg(it.x), _deg(it.y)], "radius": float(it.param1)},
                            "inclusion": it.command == CIRCLE_CMDS[True], "version": 1})  # fmt: skip
        elif it.command == C.MAV_CMD_NAV_FENCE_RETURN_POINT:
            doc["breachReturn"] = [_deg(it.x), _deg(it.y), float(it.z)]
        else:
            raise MissionFileError(path, where, f"command {it.command} is not a fence item")
        k += 1
    return doc


def _rally_document(rally: list[MissionItem]) -> dict[str, Any]:
    if all(it.frame in RELATIVE_FRAMES for it in rally):  # version 2: what QGroundControl 4 reads
        return {"points": [[_deg(it.x), _deg(it.y), float(it.z)] for it in rally], "version": 2}
    return {"points": [{"coordinate": [_deg(it.x), _deg(it.y), float(it.z)], "frame": PLAN_FRAMES.get(it.frame, it.frame)}
                       for it in rally], "version": 3}  # fmt: skip
