"""The GCS ':' command line: MAVProxy-like verbs parsed into plain action dataclasses.

No I/O here: :func:`parse` turns a line into an ``Action`` (or a :class:`ParseError` saying
what was expected) and the app executes it. Mode names are only carried; the app resolves
them against the vehicle's mode table.
"""

from __future__ import annotations

import re
import shlex
from collections.abc import Callable
from dataclasses import dataclass
from difflib import get_close_matches
from typing import Any, Literal, get_args

from gcs.cmdline_args import _args, _Bad, _number
from gcs.cmdline_nav import NAV_HELP, NAV_PARSERS, NAV_SUBWORDS, NavAction
from gcs.cmdline_replay import REPLAY_HELP, REPLAY_PARSERS, REPLAY_SUBWORDS, ReplayAction
from gcs.cmdline_signing import SIGNING_HELP, SIGNING_PARSERS, SIGNING_SUBWORDS, SigningAction
from gcs.cmdline_sim import SIM_HELP, SIM_PARSERS, SIM_SUBWORDS, SimFault

# --- actions ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class Arm:
    force: bool = False


@dataclass(frozen=True)
class Disarm:
    force: bool = False


@dataclass(frozen=True)
class SetMode:
    name: str  # upper-cased, unresolved


@dataclass(frozen=True)
class ListModes:
    pass


@dataclass(frozen=True)
class ParamSet:
    name: str
    value: float


@dataclass(frozen=True)
class ParamShow:
    pattern: str = "*"  # glob, upper-cased


@dataclass(frozen=True)
class ParamFetch:
    name: str | None = None  # None: all


@dataclass(frozen=True)
class ParamLoad:
    path: str


@dataclass(frozen=True)
class ParamSave:
    path: str


@dataclass(frozen=True)
class ParamDiff:
    pass


@dataclass(frozen=True)
class ParamUndo:
    pass


@dataclass(frozen=True)
class Push:
    roll_nm: float = 1.0
    force_n: float = 0.0
    duration_s: float = 0.1


@dataclass(frozen=True)
class Wind:
    speed_mps: float
    dir_deg: float = 0.0
    gust_mps: float = 0.0


@dataclass(frozen=True)
class Takeoff:
    alt_m: float | None = None  # None: the app's default


@dataclass(frozen=True)
class Land:
    pass


@dataclass(frozen=True)
class Rtl:
    pass


SticksState = Literal["on", "off", "release"]


@dataclass(frozen=True)
class Sticks:
    state: SticksState


@dataclass(frozen=True)
class Throttle:
    pct: float  # 0..100


@dataclass(frozen=True)
class Rate:
    message: str  # MAVLink message name, upper-cased
    hz: float  # 0 = stop


@dataclass(frozen=True)
class Vehicle:
    sysid: int


@dataclass(frozen=True)
class Link:
    url: str | None = None  # None: show the current link


TuneAxis = Literal["roll", "pitch", "yaw"]


@dataclass(frozen=True)
class Tune:
    axis: TuneAxis


@dataclass(frozen=True)
class Step:
    size_deg: float | None = None  # None: the app's default


@dataclass(frozen=True)
class ShowLog:
    pass


@dataclass(frozen=True)
class Help:
    verb: str | None = None


@dataclass(frozen=True)
class Quit:
    pass


Action = (
    Arm | Disarm | SetMode | ListModes | ParamSet | ParamShow | ParamFetch | ParamLoad | ParamSave
    | ParamDiff | ParamUndo | Push | Wind | Takeoff | Land | Rtl | Sticks | Throttle | Rate
    | Vehicle | Link | Tune | Step | ShowLog | Help | Quit | NavAction | ReplayAction
    | SigningAction
    | SimFault
)  # fmt: skip


@dataclass(frozen=True)
class ParseError:
    message: str


# --- help ------------------------------------------------------------------------------------

HELP: dict[str, str] = {
    "arm": "arm [throttle] [force] — arm the motors (force: skip pre-arm checks)",
    "disarm": "disarm [force] — disarm the motors (force: even in flight)",
    "mode": "mode [NAME] — switch flight mode; alone, list the vehicle's modes",
    "param": "param set NAME VALUE | show [PATTERN] | fetch [NAME] | load FILE | save FILE | diff | undo",
    "push": "push [ROLL_NM [FORCE_N [DURATION_S]]] — sim disturbance (default 1 N·m, 0 N, 0.1 s)",
    "wind": "wind SPEED_MPS [DIR_DEG [GUST_MPS]] — set the simulated wind",
    **SIM_HELP,
    "takeoff": "takeoff [ALT_M] — take off to ALT_M metres",
    "land": "land — land in place",
    "rtl": "rtl — return to launch",
    **NAV_HELP,
    "sticks": "sticks on|off|release — virtual sticks (RC_CHANNELS_OVERRIDE; PX4: MANUAL_CONTROL)",
    "throttle": "throttle PCT — virtual stick throttle, 0..100 %",
    "rate": "rate NAME HZ — set a message's stream rate (e.g. rate ATTITUDE 50; 0 stops it)",
    "vehicle": "vehicle N — talk to system id N",
    "link": "link [URL] — show or change the connection (e.g. udpin:0.0.0.0:14550)",
    **SIGNING_HELP,
    "tune": "tune AXIS — tuning view for roll|pitch|yaw",
    "step": "step [SIZE_DEG] — command an attitude step on the tuned axis",
    "log": "log — show the telemetry log path",
    **REPLAY_HELP,
    "help": "help [VERB] — list commands or explain one",
    "quit": "quit — leave the ground station",
}

VERBS: tuple[str, ...] = tuple(HELP)
PARAM_SUBVERBS: tuple[str, ...] = ("set", "show", "fetch", "load", "save", "diff", "undo")
STICKS_STATES: tuple[str, ...] = ("on", "off", "release")
TUNE_AXES: tuple[str, ...] = ("roll", "pitch", "yaw")
_SUBWORDS: dict[str, tuple[str, ...]] = {
    "param": PARAM_SUBVERBS,
    "sticks": STICKS_STATES,
    "tune": TUNE_AXES,
    "arm": ("throttle", "force"),
    "disarm": ("force",),
    "help": VERBS,
    **NAV_SUBWORDS,
    **REPLAY_SUBWORDS,
    **SIGNING_SUBWORDS,
    **SIM_SUBWORDS,
}
_IDENT = re.compile(r"[A-Z][A-Z0-9_]*\Z")
_PARAM_NAME = re.compile(r"[A-Z0-9_]{1,16}\Z")


# --- helpers ---------------------------------------------------------------------------------


def _param_name(usage: str, text: str) -> str:
    name = text.upper()
    if not _PARAM_NAME.match(name):
        raise _Bad(f"{usage}: NAME must be up to 16 letters, digits or '_', got {text!r}")
    return name


# --- verbs -----------------------------------------------------------------------------------


def _arm(args: list[str]) -> Action:
    words = [a.lower() for a in args]
    rest = [w for w in words if w not in ("throttle", "force")]
    if rest or len(set(words)) != len(words):
        raise _Bad(f"arm [throttle] [force]: unexpected {' '.join(args)!r}")
    return Arm(force="force" in words)


def _disarm(args: list[str]) -> Action:
    if [a.lower() for a in args] not in ([], ["force"]):
        raise _Bad(f"disarm [force]: unexpected {' '.join(args)!r}")
    return Disarm(force=bool(args))


def _mode(args: list[str]) -> Action:
    _args("mode [NAME]", args, 0, 1)
    return SetMode(args[0].upper()) if args else ListModes()


def _param(args: list[str]) -> Action:
    if not args:
        raise _Bad("expected: " + HELP["param"])
    sub, rest = args[0].lower(), args[1:]
    if sub == "set":
        usage = "param set NAME VALUE"
        name, value = _args(usage, rest, 2, 2)
        return ParamSet(_param_name(usage, name), _number(usage, "VALUE", value))
    if sub == "show":
        (pattern,) = _args("param show [PATTERN]", rest, 0, 1) or ["*"]
        return ParamShow(pattern.upper())
    if sub == "fetch":
        usage = "param fetch [NAME]"
        _args(usage, rest, 0, 1)
        return ParamFetch(_param_name(usage, rest[0]) if rest else None)
    if sub in ("load", "save"):
        (path,) = _args(f"param {sub} FILE", rest, 1, 1)
        return ParamLoad(path) if sub == "load" else ParamSave(path)
    if sub in ("diff", "undo"):
        _args(f"param {sub}", rest, 0, 0)
        return ParamDiff() if sub == "diff" else ParamUndo()
    raise _Bad(f"param: unknown sub-command {args[0]!r}; expected {'|'.join(PARAM_SUBVERBS)}")


def _push(args: list[str]) -> Action:
    usage = "push [ROLL_NM [FORCE_N [DURATION_S]]]"
    _args(usage, args, 0, 3)
    names = ("ROLL_NM", "FORCE_N", "DURATION_S")
    values = [_number(usage, n, a) for n, a in zip(names, args, strict=False)]
    push = Push(*values)
    if push.duration_s <= 0.0:
        raise _Bad(f"{usage}: DURATION_S must be > 0, got {push.duration_s:g}")
    return push


def _wind(args: list[str]) -> Action:
    usage = "wind SPEED_MPS [DIR_DEG [GUST_MPS]]"
    _args(usage, args, 1, 3)
    names = ("SPEED_MPS", "DIR_DEG", "GUST_MPS")
    wind = Wind(*[_number(usage, n, a) for n, a in zip(names, args, strict=False)])
    if wind.speed_mps < 0.0 or wind.gust_mps < 0.0:
        raise _Bad(f"{usage}: speeds must be >= 0")
    return Wind(wind.speed_mps, wind.dir_deg % 360.0, wind.gust_mps)


def _takeoff(args: list[str]) -> Action:
    usage = "takeoff [ALT_M]"
    _args(usage, args, 0, 1)
    if not args:
        return Takeoff()
    alt_m = _number(usage, "ALT_M", args[0])
    if alt_m <= 0.0:
        raise _Bad(f"{usage}: ALT_M must be > 0, got {args[0]!r}")
    return Takeoff(alt_m)


def _no_args(verb: str, make: Callable[[], Action]) -> Callable[[list[str]], Action]:
    def parse_verb(args: list[str]) -> Action:
        _args(verb, args, 0, 0)
        return make()

    return parse_verb


def _one_of(verb: str, args: list[str], choices: object) -> Any:
    """The one argument, lower-cased, when it is one of the ``Literal`` type ``choices``."""
    allowed = get_args(choices)
    usage = f"{verb} {'|'.join(allowed)}"
    (word,) = _args(usage, args, 1, 1)
    if word.lower() not in allowed:
        raise _Bad(f"{usage}: got {args[0]!r}")
    return word.lower()


def _sticks(args: list[str]) -> Action:
    return Sticks(_one_of("sticks", args, SticksState))


def _throttle(args: list[str]) -> Action:
    usage = "throttle PCT"
    (text,) = _args(usage, args, 1, 1)
    pct = _number(usage, "PCT", text.removesuffix("%"))
    if not 0.0 <= pct <= 100.0:
        raise _Bad(f"{usage}: PCT must be 0..100, got {text!r}")
    return Throttle(pct)


def _rate(args: list[str]) -> Action:
    usage = "rate NAME HZ"
    name, hz_text = _args(usage, args, 2, 2)
    message = name.upper()
    if not _IDENT.match(message):
        raise _Bad(f"{usage}: NAME must be a MAVLink message name like ATTITUDE, got {name!r}")
    hz = _number(usage, "HZ", hz_text)
    if hz < 0.0:
        raise _Bad(f"{usage}: HZ must be >= 0, got {hz_text!r}")
    return Rate(message, hz)


def _vehicle(args: list[str]) -> Action:
    usage = "vehicle N"
    (text,) = _args(usage, args, 1, 1)
    if not text.isdigit() or not 1 <= int(text) <= 255:
        raise _Bad(f"{usage}: N must be a system id 1..255, got {text!r}")
    return Vehicle(int(text))


def _link(args: list[str]) -> Action:
    _args("link [URL]", args, 0, 1)
    return Link(args[0] if args else None)


def _tune(args: list[str]) -> Action:
    return Tune(_one_of("tune", args, TuneAxis))


def _step(args: list[str]) -> Action:
    usage = "step [SIZE_DEG]"
    _args(usage, args, 0, 1)
    return Step(_number(usage, "SIZE_DEG", args[0]) if args else None)


def _help(args: list[str]) -> Action:
    _args("help [VERB]", args, 0, 1)
    if not args:
        return Help()
    verb = args[0].lower()
    if verb not in HELP:
        raise _Bad(f"help: unknown command {args[0]!r}")
    return Help(verb)


_PARSERS: dict[str, Callable[[list[str]], Action]] = {
    "arm": _arm,
    "disarm": _disarm,
    "mode": _mode,
    "param": _param,
    "push": _push,
    "wind": _wind,
    "takeoff": _takeoff,
    "land": _no_args("land", Land),
    "rtl": _no_args("rtl", Rtl),
    "sticks": _sticks,
    "throttle": _throttle,
    "rate": _rate,
    "vehicle": _vehicle,
    "link": _link,
    "tune": _tune,
    "step": _step,
    "log": _no_args("log", ShowLog),
    "help": _help,
    "quit": _no_args("quit", Quit),
    **NAV_PARSERS,
    **REPLAY_PARSERS,
    **SIGNING_PARSERS,
    **SIM_PARSERS,
}


def parse(line: str) -> Action | ParseError:
    """Parse one command line (a leading ':' is allowed). Never raises."""
    text = line.strip().removeprefix(":").strip()
    try:
        words = shlex.split(text)
    except ValueError as exc:
        return ParseError(f"cannot split the line: {exc}")
    if not words:
        return ParseError("empty command; try 'help'")
    verb, args = words[0].lower(), words[1:]
    parser = _PARSERS.get(verb)
    if parser is None:
        close = get_close_matches(verb, VERBS, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else "; try 'help'"
        return ParseError(f"unknown command {words[0]!r}{hint}")
    try:
        return parser(args)
    except _Bad as exc:
        return ParseError(str(exc))


def complete(prefix: str) -> list[str]:
    """Completions of a partial line: verbs, then the words some verbs take next
    (``"pa"`` → ``["param"]``, ``"param s"`` → ``["param save", "param set", "param show"]``)."""
    text = prefix.lstrip().removeprefix(":").lstrip()
    words = text.split()
    if not words or (len(words) == 1 and not text.endswith(" ")):
        start = words[0].lower() if words else ""
        return sorted(v for v in VERBS if v.startswith(start))
    verb = words[0].lower()
    if len(words) > 2 or (len(words) == 2 and text.endswith(" ")):
        return []
    start = words[1].lower() if len(words) == 2 else ""
    return sorted(f"{verb} {w}" for w in _SUBWORDS.get(verb, ()) if w.startswith(start))
