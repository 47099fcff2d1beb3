"""Small text gauges: eighth-block bars, battery and heartbeat-age readouts."""

from __future__ import annotations

import math

from rich.text import Text

from ._canvas import DASH, finite

__all__ = ["age_text", "bar", "battery_text", "fraction_style"]

#: Partial blocks for 1/8 … 7/8 of a cell (index = eighths).
_EIGHTHS = " ▏▎▍▌▋▊▉"
_FULL = "█"


def bar(fraction: float, width: int) -> str:
    """A left-aligned bar ``width`` cells wide filled to ``fraction`` (0..1, clamped).

    Fractional fill uses the eighth-block characters ``▏▎▍▌▋▊▉``; the result is
    always exactly ``width`` characters (padded with spaces). NaN/None → all spaces.
    """
    width = max(0, int(width))
    if not finite(fraction):
        return " " * width
    frac = min(1.0, max(0.0, float(fraction)))
    eighths = round(frac * width * 8)
    full, rem = divmod(eighths, 8)
    out = _FULL * full + (_EIGHTHS[rem] if rem else "")
    return out.ljust(width)[:width]


def fraction_style(fraction: float | None, warn: float = 0.8, saturated: float = 0.95) -> str:
    """Colour for an output level: green, yellow from ``warn``, red from ``saturated``."""
    if not finite(fraction) or fraction is None:
        return "grey50"
    if fraction >= saturated:
        return "bold red"
    if fraction >= warn:
        return "yellow"
    return "green"


def battery_text(
    voltage_v: float | None, current_a: float | None, remaining_pct: float | None
) -> Text:
    """Battery readout such as ``"12.4 V  3.2 A  76 %"``.

    Coloured by remaining capacity: red below 20 %, yellow below 40 %, green
    otherwise. Unknown values (None/NaN, or a negative ``remaining_pct`` — MAVLink
    sends -1 for "unknown") are shown as "—"; with unknown capacity the colour
    is neutral.
    """
    pct = remaining_pct if finite(remaining_pct) and (remaining_pct or 0.0) >= 0 else None
    if pct is None:
        style = "white"
    elif pct < 20:
        style = "bold red"
    elif pct < 40:
        style = "yellow"
    else:
        style = "green"
    volts = f"{float(voltage_v):.1f}" if finite(voltage_v) and voltage_v is not None else DASH
    amps = f"{float(current_a):.1f}" if finite(current_a) and current_a is not None else DASH
    pct_s = f"{pct:.0f}" if pct is not None else DASH
    return Text(f"{volts} V  {amps} A  {pct_s} %", style=style, end="")


def age_text(age_s: float | None) -> Text:
    """Heartbeat age readout: green < 1.5 s, yellow < 3 s, red beyond.

    ``inf``/NaN/None mean no heartbeat was ever received and read "never".
    """
    if age_s is None or not finite(age_s) or math.isinf(age_s):
        return Text("never", style="bold red", end="")
    age = max(0.0, float(age_s))
    if age < 10:
        label = f"{age:.1f} s"
    elif age < 3600:
        label = f"{age:.0f} s"
    else:
        label = f"{age / 60:.0f} min"
    style = "green" if age < 1.5 else "yellow" if age < 3.0 else "bold red"
    return Text(label, style=style, end="")
