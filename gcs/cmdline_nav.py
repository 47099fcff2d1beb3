"""The ':' verbs of the mission, the fence and GUIDED go-to (parsed here, run by
:mod:`gcs.mission_commands`):

* ``wp load FILE`` | ``wp list`` | ``wp clear`` | ``wp set N`` — the vehicle's mission
* ``fence load FILE`` | ``fence list`` | ``fence clear`` — its fence list
* ``guided LAT LON ALT_M`` — fly there in GUIDED (DO_REPOSITION; ALT_M above home)
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from gcs.cmdline_args import _args, _Bad, _number


@dataclass(frozen=True)
class WpLoad:
    path: str


@dataclass(frozen=True)
class WpList:
    pass


@dataclass(frozen=True)
class WpClear:
    pass


@dataclass(frozen=True)
class WpSet:
    seq: int


@dataclass(frozen=True)
class FenceLoad:
    path: str


@dataclass(frozen=True)
class FenceList:
    pass


@dataclass(frozen=True)
class FenceClear:
    pass


@dataclass(frozen=True)
class Guided:
    lat_deg: float
    lon_deg: float
    alt_m: float  # above home


NavAction = WpLoad | WpList | WpClear | WpSet | FenceLoad | FenceList | FenceClear | Guided

NAV_HELP: dict[str, str] = {
    "wp": "wp load FILE | list | clear | set N — the vehicle's mission (.waypoints)",
    "fence": "fence load FILE | list | clear — the vehicle's geofence list",
    "guided": "guided LAT LON ALT_M — fly there in GUIDED (ALT_M above home)",
}
WP_SUBVERBS: tuple[str, ...] = ("load", "list", "clear", "set")
FENCE_SUBVERBS: tuple[str, ...] = ("load", "list", "clear")
NAV_SUBWORDS: dict[str, tuple[str, ...]] = {"wp": WP_SUBVERBS, "fence": FENCE_SUBVERBS}


def _list_verb(verb: str, subverbs: tuple[str, ...], args: list[str],
               load: Callable[[str], Any], show: Any, clear: Any) -> Any:  # fmt: skip
    if not args:
        raise _Bad("expected: " + NAV_HELP[verb])
    sub, rest = args[0].lower(), args[1:]
    if sub == "load":
        (path,) = _args(f"{verb} load FILE", rest, 1, 1)
        return load(path)
    if sub in ("list", "clear"):
        _args(f"{verb} {sub}", rest, 0, 0)
        return show() if sub == "list" else clear()
    raise _Bad(f"{verb}: unknown sub-command {args[0]!r}; expected {'|'.join(subverbs)}")


def _wp(args: list[str]) -> Any:
    if args and args[0].lower() == "set":
        usage = "wp set N"
        (text,) = _args(usage, args[1:], 1, 1)
        if not text.isdigit():
            raise _Bad(f"{usage}: N must be a mission item number (0, 1, …), got {text!r}")
        return WpSet(int(text))
    return _list_verb("wp", WP_SUBVERBS, args, WpLoad, WpList, WpClear)


def _fence(args: list[str]) -> Any:
    return _list_verb("fence", FENCE_SUBVERBS, args, FenceLoad, FenceList, FenceClear)


def _guided(args: list[str]) -> Any:
    usage = "guided LAT LON ALT_M"
    lat_t, lon_t, alt_t = _args(usage, args, 3, 3)
    lat, lon, alt = (_number(usage, n, t) for n, t in (("LAT", lat_t), ("LON", lon_t),
                                                          ("ALT_M", alt_t)))  # fmt: skip
    if not -90.0 <= lat <= 90.0:
        raise _Bad(f"{usage}: LAT must be −90..90 degrees, got {lat_t!r}")
    if not -180.0 <= lon <= 180.0:
        raise _Bad(f"{usage}: LON must be −180..180 degrees, got {lon_t!r}")
    if alt <= 0.0:
        raise _Bad(f"{usage}: ALT_M (above home) must be > 0, got {alt_t!r}")
    return Guided(lat, lon, alt)


NAV_PARSERS: dict[str, Callable[[list[str]], Any]] = {
    "wp": _wp,
    "fence": _fence,
    "guided": _guided,
}
