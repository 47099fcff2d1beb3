"""What the map knows of one vehicle (pure; part of :class:`protocol.ground.state.VehicleView` as ``nav``):
its position (GLOBAL_POSITION_INT), a short track, home (HOME_POSITION), the mission item it
flies to (MISSION_CURRENT) and the last one it reached (MISSION_ITEM_REACHED), and the mission,
fence and rally lists as last downloaded from it (:mod:`protocol.ground.mission_sync` fills those in).

A vehicle without a fix reports latitude and longitude 0 (ours does before its position
estimate has an origin, docs/architecture.md §3): that is "no position", not the Gulf of
Guinea. Unknown numbers are NaN, unknown sequence numbers −1.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

from protocol.mission import TYPES, MissionItem

NAN = math.nan
TRACK_POINTS = 900  # at 5 Hz and 1 m apart: minutes of flight
TRACK_STEP_M = 1.0  # a point is kept when it is this far from the last one kept
M_PER_DEG = 111_319.5
NAV_MESSAGES = frozenset(
    {"GLOBAL_POSITION_INT", "HOME_POSITION", "MISSION_CURRENT", "MISSION_ITEM_REACHED"}
)


def _apart_m(a: tuple[float, float], b: tuple[float, float]) -> float:
    north = (a[0] - b[0]) * M_PER_DEG
    east = (a[1] - b[1]) * M_PER_DEG * math.cos(math.radians(a[0]))
    return math.hypot(north, east)


@dataclass
class NavState:
    lat_deg: float = NAN
    lon_deg: float = NAN
    home_lat_deg: float = NAN
    home_lon_deg: float = NAN
    home_alt_m: float = NAN  # AMSL
    mission_seq: int = -1  # MISSION_CURRENT.seq: the item flown to
    mission_total: int = -1  # MISSION_CURRENT.total (−1: not reported)
    reached_seq: int = -1  # MISSION_ITEM_REACHED.seq
    reached_s: float = NAN
    track: deque[tuple[float, float]] = field(default_factory=lambda: deque(maxlen=TRACK_POINTS))
    lists: dict[int, list[MissionItem]] = field(default_factory=lambda: {t: [] for t in TYPES})
    lists_s: dict[int, float] = field(default_factory=dict)  # when each was downloaded
    guided_target: tuple[float, float] | None = None  # the last go-to sent (:guided)

    @property
    def position(self) -> tuple[float, float] | None:
        p = (self.lat_deg, self.lon_deg)
        return p if math.isfinite(p[0]) and math.isfinite(p[1]) else None

    @property
    def home(self) -> tuple[float, float] | None:
        p = (self.home_lat_deg, self.home_lon_deg)
        return p if math.isfinite(p[0]) and math.isfinite(p[1]) else None

    def on_message(self, m: object, kind: str, now_s: float) -> None:
        g = m  # the message's fields by name
        if kind == "GLOBAL_POSITION_INT":
            lat_e7, lon_e7 = g.lat, g.lon  # type: ignore[attr-defined]
            if lat_e7 == 0 and lon_e7 == 0:
                self.lat_deg = self.lon_deg = NAN
                return
            self.lat_deg, self.lon_deg = lat_e7 * 1e-7, lon_e7 * 1e-7
            p = (self.lat_deg, self.lon_deg)
            if not self.track or _apart_m(p, self.track[-1]) >= TRACK_STEP_M:
                self.track.append(p)
        elif kind == "HOME_POSITION":
            if g.latitude == 0 and g.longitude == 0:  # type: ignore[attr-defined]
                return
            self.home_lat_deg = g.latitude * 1e-7  # type: ignore[attr-defined]
            self.home_lon_deg = g.longitude * 1e-7  # type: ignore[attr-defined]
            self.home_alt_m = g.altitude / 1000.0  # type: ignore[attr-defined]
        elif kind == "MISSION_CURRENT":
            self.mission_seq = int(g.seq)  # type: ignore[attr-defined]
            total = int(getattr(g, "total", 65535))
            self.mission_total = total if total != 65535 else self.mission_total  # UINT16_MAX: none
        elif kind == "MISSION_ITEM_REACHED":
            self.reached_seq = int(g.seq)  # type: ignore[attr-defined]
            self.reached_s = now_s

    def set_list(self, mission_type: int, items: list[MissionItem], now_s: float) -> None:
        self.lists[mission_type] = list(items)
        self.lists_s[mission_type] = now_s

    def clear_track(self) -> None:
        self.track.clear()
