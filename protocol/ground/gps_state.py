"""What the GPS says (GPS_RAW_INT), as the ground station shows it (pure; part of
:class:`protocol.ground.state.VehicleView` as ``gps``): fix type, satellites, HDOP, position.

Unknown numbers are NaN (the message's own "unknown": ``eph`` UINT16_MAX, ``satellites_visible``
255); a receiver without a fix reports latitude and longitude 0, which is "no position".
"""

from __future__ import annotations

import math
from dataclasses import dataclass

NAN = math.nan
# GPS_FIX_TYPE → name
FIX_NAMES = {0: "no GPS", 1: "no fix", 2: "2D fix", 3: "3D fix", 4: "DGPS", 5: "RTK float",
             6: "RTK fixed", 7: "static", 8: "PPP"}  # fmt: skip
FIX_2D = 2
FIX_3D = 3


@dataclass
class GpsState:
    fix_type: int = -1  # GPS_FIX_TYPE; −1: no GPS_RAW_INT heard
    satellites: float = NAN
    hdop: float = NAN
    lat_deg: float = NAN
    lon_deg: float = NAN
    alt_m: float = NAN  # AMSL
    last_s: float = -math.inf  # when the last GPS_RAW_INT arrived

    @property
    def heard(self) -> bool:
        return self.fix_type >= 0

    @property
    def fix_name(self) -> str:
        return FIX_NAMES.get(self.fix_type, f"fix {self.fix_type}")

    @property
    def position(self) -> tuple[float, float] | None:
        p = (self.lat_deg, self.lon_deg)
        return p if math.isfinite(p[0]) and math.isfinite(p[1]) else None

    def age_s(self, now_s: float) -> float:
        return now_s - self.last_s

    def on_message(self, m: object, now_s: float) -> None:
        """Update from a GPS_RAW_INT."""
        self.fix_type = int(m.fix_type)  # type: ignore[attr-defined]
        sats = m.satellites_visible  # type: ignore[attr-defined]
        self.satellites = float(sats) if sats != 255 else NAN
        eph = m.eph  # type: ignore[attr-defined]
        self.hdop = eph / 100.0 if eph != 65535 else NAN
        lat, lon = m.lat, m.lon  # type: ignore[attr-defined]
        if self.fix_type >= FIX_2D and (lat, lon) != (0, 0):
            self.lat_deg, self.lon_deg = lat / 1e7, lon / 1e7
            self.alt_m = m.alt / 1000.0 if self.fix_type >= FIX_3D else NAN  # type: ignore[attr-defined]
        else:
            self.lat_deg = self.lon_deg = self.alt_m = NAN
        self.last_s = now_s
