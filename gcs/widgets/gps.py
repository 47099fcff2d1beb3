"""The GPS line of the flight screen: fix type, satellites, HDOP and position (GPS_RAW_INT), in
one row that shortens to the width it is given (the position goes first, then the words)."""

from __future__ import annotations

import math

from rich.text import Text

from gcs.widgets.panel import TextPanel
from protocol.ground.gps_state import FIX_2D, FIX_3D, GpsState

STALE_S = 3.0  # GPS_RAW_INT older than this is shown with its age (the GCS asks for 2 Hz)
HDOP_POOR = 2.0  # above this the HDOP is shown in yellow (ArduPilot's GPS_HDOP_GOOD: 1.4–2.5)


def _n(x: float, fmt: str) -> str:
    return f"{x:{fmt}}" if math.isfinite(x) else "—"


def gps_text(gps: GpsState, now_s: float, width: int = 80) -> Text:
    """The line for ``gps`` at ``now_s``, at most ``width`` cells (when it can be)."""
    if not gps.heard:
        for words in (" GPS: no GPS_RAW_INT from the vehicle yet", " GPS: none yet", " GPS —"):
            if len(words) <= width:
                return Text(words, style="dim")
        return Text(" GPS —"[:width], style="dim")
    good, poor = gps.fix_type >= FIX_3D, gps.fix_type == FIX_2D
    fix_style = "green" if good else ("yellow" if poor else "bold red")
    hdop_style = "yellow" if gps.hdop > HDOP_POOR else ""
    pos = gps.position
    age = gps.age_s(now_s)
    stale = f" · {age:.0f} s old" if age > STALE_S else ""
    where = f"{pos[0]:.6f} {pos[1]:.6f}" if pos else "no position"
    alt = f" {gps.alt_m:.0f} m AMSL" if pos and math.isfinite(gps.alt_m) else ""
    variants = (  # (fix, sats, hdop, position), widest first
        (f" GPS {gps.fix_name}", f" · {_n(gps.satellites, '.0f')} sats",
         f" · HDOP {_n(gps.hdop, '.2f')}", f" · {where}{alt}"),
        (f" GPS {gps.fix_name}", f" · {_n(gps.satellites, '.0f')} sats",
         f" · HDOP {_n(gps.hdop, '.1f')}", f" · {where}" if pos else " · no pos"),
        (f" GPS {gps.fix_name}", f" {_n(gps.satellites, '.0f')} sats",
         f" HDOP {_n(gps.hdop, '.1f')}", ""),
        (f" GPS {gps.fix_name.split()[0]}", f" {_n(gps.satellites, '.0f')}sv",
         f" H{_n(gps.hdop, '.1f')}", ""),
    )  # fmt: skip
    for fix, sats, hdop, where_text in variants:
        if len(fix + sats + hdop + where_text + stale) <= width:
            break  # else the last, shortest one (truncated below)
    t = Text()
    t.append(fix, style=fix_style)
    t.append(sats)
    t.append(hdop, style=hdop_style)
    t.append(where_text)
    t.append(stale, style="yellow")
    if len(t) > width:
        t.truncate(width)
    return t


class GpsLine(TextPanel):
    """One row: :func:`gps_text` at this widget's width."""

    DEFAULT_CSS = "GpsLine { height: 1; }"

    def show(self, gps: GpsState, now_s: float) -> None:
        self.update(gps_text(gps, now_s, self.size.width or 80))
