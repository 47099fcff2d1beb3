"""The ':' verbs of a replay (``quadpilot gcs --replay FILE``; parsed here, run by
:mod:`gcs.replay`):

* ``seek 12:34`` | ``seek 1:02:03`` | ``seek 754`` — to that much recorded time from the start
* ``seek +10`` | ``seek -10`` — forward or back from where the replay is
* ``seek @14:03:27`` — to that time of day (the clock the message log shows)
* ``seek next mode`` | ``seek next text`` | ``seek start`` | ``seek end``
* ``speed X`` — X × the recorded pace (0 or ``max``: as fast as possible)
* ``pause`` — pause or resume
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

from gcs.cmdline_args import _args, _Bad, _number

SeekKind = Literal["to", "by", "clock", "mode", "text"]


@dataclass(frozen=True)
class Seek:
    kind: SeekKind
    value_s: float = 0.0  # to: from the start; by: ± from here; clock: seconds after midnight


@dataclass(frozen=True)
class Speed:
    speed: float  # 0: as fast as possible


@dataclass(frozen=True)
class Pause:
    pass


ReplayAction = Seek | Speed | Pause

REPLAY_HELP: dict[str, str] = {
    "seek": "seek MM:SS | SECONDS | +S | -S | @HH:MM:SS | next mode | next text | start | end "
    "— move a replay",
    "speed": "speed X — replay at X × the recorded pace (0 or max: as fast as possible)",
    "pause": "pause — pause or resume a replay",
}
REPLAY_SUBWORDS: dict[str, tuple[str, ...]] = {"seek": ("next", "start", "end")}


def clock_s(text: str) -> float:
    """``SS``, ``MM:SS`` or ``H:MM:SS`` (fractions allowed in the seconds) as seconds;
    ValueError if it is none of these."""
    parts = text.split(":")
    if not 1 <= len(parts) <= 3 or any(not p for p in parts):
        raise ValueError(text)
    *whole, last = parts
    if any(not p.isdigit() for p in whole) or (whole and int(whole[-1]) >= 60 and len(whole) > 1):
        raise ValueError(text)
    seconds = float(last)
    if seconds < 0 or (whole and seconds >= 60):
        raise ValueError(text)
    total = 0.0
    for p in whole:
        total = total * 60 + int(p)
    return total * 60 + seconds


def _seek(args: list[str]) -> Any:
    usage = "seek MM:SS | SECONDS | +S | -S | @HH:MM:SS | next mode | next text | start | end"
    if not args:
        raise _Bad(f"expected: {usage}")
    words = [a.lower() for a in args]
    if words[0] == "next":
        (what,) = _args("seek next mode|text", args[1:], 1, 1)
        if what.lower() not in ("mode", "text"):
            raise _Bad(f"seek next mode|text: got {what!r}")
        return Seek(what.lower())  # type: ignore[arg-type]
    (text,) = _args(usage, args, 1, 1)
    if words[0] in ("start", "end"):
        return Seek("to", 0.0 if words[0] == "start" else float("inf"))
    if text[0] in "+-":
        return Seek("by", _number(usage, "the step", text))
    try:
        if text.startswith("@"):
            return Seek("clock", clock_s(text[1:]))
        return Seek("to", clock_s(text))
    except ValueError:
        raise _Bad(f"{usage}: got {text!r}") from None


def _speed(args: list[str]) -> Any:
    usage = "speed X"
    (text,) = _args(usage, args, 1, 1)
    if text.lower() == "max":
        return Speed(0.0)
    x = _number(usage, "X", text.lower().removesuffix("x"))
    if x < 0.0 or x > 100.0:
        raise _Bad(f"{usage}: X must be 0..100, got {text!r}")
    return Speed(x)


def _pause(args: list[str]) -> Any:
    _args("pause", args, 0, 0)
    return Pause()


REPLAY_PARSERS: dict[str, Callable[[list[str]], Any]] = {
    "seek": _seek,
    "speed": _speed,
    "pause": _pause,
}
