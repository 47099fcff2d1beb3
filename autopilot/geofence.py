"""The geofence and the rally points (docs/architecture.md §3, Geofence), ArduCopter's names.

* ``FENCE_ENABLE`` 1 turns it on; ``FENCE_TYPE`` bits say what it checks: 1 the ceiling
  ``FENCE_ALT_MAX`` (m above home; 120 m, the usual legal limit for small drones), 2 the circle
  ``FENCE_RADIUS`` round home, 4 the zones uploaded as fence items — inclusion and exclusion
  polygons (MAV_CMD_NAV_FENCE_POLYGON_VERTEX_*, param1 the vertex count) and circles
  (MAV_CMD_NAV_FENCE_CIRCLE_*, param1 the radius m). The vehicle must be inside every
  inclusion zone and outside every exclusion zone.
* It acts *before* the vehicle is out (as PX4's geofence prediction does): at each control step
  the point where the vehicle would stop — its velocity braked at what it can lean for, after
  the reaction time — is checked, so that stopping lands it at the fence, not past it.
* ``FENCE_ACTION``: 0 report only, 1 RTL (LAND when RTL is impossible), 2 LAND, 4 BRAKE (LAND
  without a position). The RTL it starts flies at most ``FENCE_MARGIN`` under the ceiling.
* Rally points (MAV_CMD_NAV_RALLY_POINT) are where RTL goes when one is nearer than home.

It ships off, as ArduCopter's: the stopping point of a vehicle climbing hard in a manual mode
is far above it (the height hold brakes a climb at ``PILOT_ACCEL_Z``), so an always-on ceiling
would take the sticks from a pilot punching out at 30 m. ``FENCE_ENABLE 1`` when flying to the
legal ceiling is wanted.

Pure: items come in as :class:`protocol.mission_item.MissionItem`; they are turned into local
north/east metres once the position estimate has an origin.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from autopilot.params import ParamDecl
from autopilot.position_estimator import PositionEstimator
from protocol.mission_item import MissionItem

PARAMS = (
    ParamDecl("FENCE_ENABLE", 0.0, 0.0, 1.0, "", "geofence: 0 off, 1 on (checked while armed)"),
    ParamDecl("FENCE_TYPE", 7.0, 0.0, 7.0, "", "fence bits: 1 ceiling, 2 circle round home, "
              "4 uploaded polygons and circles"),
    ParamDecl("FENCE_ACTION", 1.0, 0.0, 4.0, "", "on a breach: 0 report, 1 RTL or LAND, "
              "2 LAND, 4 BRAKE or LAND"),
    ParamDecl("FENCE_ALT_MAX", 120.0, 10.0, 1000.0, "m", "ceiling above home"),
    ParamDecl("FENCE_RADIUS", 300.0, 30.0, 10000.0, "m", "circle round home"),
    ParamDecl("FENCE_MARGIN", 2.0, 1.0, 10.0, "m", "RTL after a breach flies this far under "
              "the ceiling"),
)  # fmt: skip

ALT = 1
CIRCLE = 2
ZONES = 4
BREACH_NAMES = {ALT: "altitude", CIRCLE: "radius", ZONES: "zone"}
ACTION_REPORT = 0
ACTION_RTL = 1
ACTION_LAND = 2
ACTION_BRAKE = 4

POLY_IN = 5001
POLY_OUT = 5002
CIRCLE_IN = 5003
CIRCLE_OUT = 5004
RALLY_POINT = 5100
REACTION_S = 0.25  # from the decision to the vehicle braking (position loop lag)
G_MPS2 = 9.80665


class Zone:
    """One uploaded fence zone in local metres: a polygon or a circle."""

    def __init__(self, inclusion: bool, pts: list[tuple[float, float]], radius_m: float) -> None:
        self.inclusion = inclusion
        self.pts = pts  # polygon vertices (n, e), or the circle's centre alone
        self.radius_m = radius_m  # > 0: a circle

    def contains(self, n: float, e: float) -> bool:
        if self.radius_m > 0.0:
            cn, ce = self.pts[0]
            return (n - cn) ** 2 + (e - ce) ** 2 <= self.radius_m * self.radius_m
        inside = False
        pts = self.pts
        j = len(pts) - 1
        for i in range(len(pts)):
            ni, ei = pts[i]
            nj, ej = pts[j]
            if (ei > e) != (ej > e) and n < (nj - ni) * (e - ei) / (ej - ei) + ni:
                inside = not inside
            j = i
        return inside


class Geofence:
    """The fence checks and the rally points, on the vehicle's local frame."""

    def __init__(self, pos: PositionEstimator) -> None:
        self.pos = pos
        self.enabled = False
        self.types = 7
        self.action = ACTION_RTL
        self.alt_max_m = 120.0
        self.radius_m = 300.0
        self.margin_m = 2.0
        self.fence_items: list[MissionItem] = []
        self.rally_items: list[MissionItem] = []
        self.zones: list[Zone] = []
        self.rally_ne: list[tuple[float, float]] = []
        self._local = False  # zones/rally converted for the estimator's origin
        self._angle_deg = -1.0
        self._lean_accel = 0.0
        self.breached = 0  # the bits breached now
        self.breaches = 0  # breaches acted on

    def configure(self, v: Mapping[str, float]) -> None:
        self.enabled = v["FENCE_ENABLE"] >= 0.5
        self.types = int(v["FENCE_TYPE"])
        self.action = int(v["FENCE_ACTION"])
        self.alt_max_m = v["FENCE_ALT_MAX"]
        self.radius_m = v["FENCE_RADIUS"]
        self.margin_m = v["FENCE_MARGIN"]

    def load(self, fence: list[MissionItem], rally: list[MissionItem]) -> None:
        self.fence_items = list(fence)
        self.rally_items = list(rally)
        self._local = False
        self.zones = []
        self.rally_ne = []

    def _localise(self) -> bool:
        """Convert the items to local metres (once the estimate has an origin)."""
        if self._local:
            return True
        pos = self.pos
        if not pos.has_origin:
            return False
        zones: list[Zone] = []
        items = self.fence_items
        i = 0
        while i < len(items):
            it = items[i]
            c = it.command
            if c in (POLY_IN, POLY_OUT):
                count = max(int(it.param1), 1)
                pts = [pos.local_ne(p.x * 1e-7, p.y * 1e-7) for p in items[i : i + count]]
                zones.append(Zone(c == POLY_IN, pts, 0.0))
                i += count
                continue
            if c in (CIRCLE_IN, CIRCLE_OUT):
                zones.append(Zone(c == CIRCLE_IN, [pos.local_ne(it.x * 1e-7, it.y * 1e-7)],
                                  it.param1))  # fmt: skip
            i += 1
        self.zones = zones
        self.rally_ne = [pos.local_ne(r.x * 1e-7, r.y * 1e-7) for r in self.rally_items]
        self._local = True
        return True

    # ------------------------------------------------------------------ checks
    def outside(self, n: float, e: float, alt_above_home_m: float, home_n: float,
                home_e: float, has_position: bool) -> int:  # fmt: skip
        """The fence bits a point (local m; m above home) is outside of (0: inside)."""
        bits = 0
        t = self.types
        if t & ALT and alt_above_home_m > self.alt_max_m:
            bits |= ALT
        if not has_position:
            return bits
        if t & CIRCLE and (n - home_n) ** 2 + (e - home_e) ** 2 > self.radius_m * self.radius_m:
            bits |= CIRCLE
        if t & ZONES and self.fence_items and self._localise():
            for z in self.zones:
                if z.contains(n, e) != z.inclusion:
                    bits |= ZONES
                    break
        return bits

    def describe(self, bits: int, n: float, e: float, alt_above_home_m: float, home_n: float,
                 home_e: float) -> str:  # fmt: skip
        parts: list[str] = []
        if bits & ALT:
            parts.append(f"altitude {alt_above_home_m:.1f} m > {self.alt_max_m:g} m")
        if bits & CIRCLE:
            d = math.sqrt((n - home_n) ** 2 + (e - home_e) ** 2)
            parts.append(f"radius {d:.0f} m > {self.radius_m:g} m")
        if bits & ZONES:
            parts.append("outside an uploaded zone")
        return ", ".join(parts)

    def stopping_point(
        self, n: float, e: float, vn: float, ve: float, alt_m: float, climb_mps: float,
        brake_mps2: float, angle_max_deg: float, climb_brake_mps2: float,
    ) -> tuple[float, float, float]:  # fmt: skip
        """Where the vehicle stops if it brakes now (after ``REACTION_S``)."""
        if angle_max_deg != self._angle_deg:  # tan() once per ANGLE_MAX, not every step
            self._angle_deg = angle_max_deg
            self._lean_accel = math.tan(math.radians(angle_max_deg)) * G_MPS2 * 0.9
        a = brake_mps2 if brake_mps2 < self._lean_accel else self._lean_accel
        v = math.sqrt(vn * vn + ve * ve)
        k = (REACTION_S + 0.5 * v / a) if a > 0.0 else REACTION_S
        up = climb_mps if climb_mps > 0.0 else 0.0
        dz = up * REACTION_S + (up * up / (2.0 * climb_brake_mps2) if climb_brake_mps2 > 0 else 0)
        return n + vn * k, e + ve * k, alt_m + dz

    def nearest_rally(
        self, n: float, e: float, home_n: float, home_e: float
    ) -> tuple[float, float]:
        """Home or the nearest rally point, whichever is nearer to (n, e)."""
        best = (home_n, home_e)
        if not self.rally_items or not self._localise():
            return best
        bd = (n - home_n) ** 2 + (e - home_e) ** 2
        for rn, re in self.rally_ne:
            d = (n - rn) ** 2 + (e - re) ** 2
            if d < bd:
                bd = d
                best = (rn, re)
        return best
