"""What the vehicle and every ground client share about parameters, without the flight core:
the declaration (:class:`ParamDecl`: name, default, range, unit, text), the ``.parm`` file format
(MAVProxy / Mission Planner ``NAME VALUE``, written atomically), the float32 wire encoding of
PARAM_VALUE, and the vehicle's declarations as data (``param_meta.json``, generated from them by
``quadpilot params --meta-json``; a test keeps it in step), so that the GCS knows ranges and units
without importing ``autopilot``."""

from __future__ import annotations

import json
import math
import os
import re
import struct
import tempfile
from dataclasses import asdict, dataclass
from functools import cache
from pathlib import Path

META_PATH = Path(__file__).with_name("param_meta.json")
NAME_RE = re.compile(r"^[A-Z][A-Z0-9_]{0,15}$")


@dataclass(frozen=True, slots=True)
class ParamDecl:
    """A parameter: ``name`` (≤ 16 chars, ``GROUP_NAME``), default, inclusive range, unit, text.

    ``integer`` parameters only take whole numbers (flags, enumerations, counts).
    """

    name: str
    default: float
    min: float
    max: float
    unit: str
    description: str
    integer: bool = False

    def __post_init__(self) -> None:
        if not NAME_RE.match(self.name):
            raise ValueError(f"bad parameter name {self.name!r}: GROUP_NAME, at most 16 chars")
        if not (self.min <= self.default <= self.max):
            raise ValueError(
                f"{self.name}: default {self.default} outside [{self.min}, {self.max}]"
            )

    def check(self, value: float) -> str | None:
        """Why ``value`` is not acceptable, or None when it is."""
        if isinstance(value, bool) or not isinstance(value, int | float):
            return f"{self.name}: value must be a number"
        if math.isnan(value):
            return f"{self.name}: NaN refused"
        if math.isinf(value):
            return f"{self.name}: infinite value refused"
        if value < self.min or value > self.max:
            return f"{self.name}: {value:g} out of range [{self.min:g}, {self.max:g}] {self.unit}"
        if self.integer and value != int(value):
            return f"{self.name}: must be a whole number"
        return None


def format_value(value: float) -> str:
    """Shortest text that reads back as the same float32-representable value."""
    if value == int(value) and abs(value) < 1e15:
        return str(int(value))
    return repr(float(value))


def write_parm(path: str | os.PathLike[str], values: dict[str, float]) -> None:
    """``NAME VALUE`` per line, sorted, written atomically (:func:`write_atomic`)."""
    write_atomic(path, "".join(f"{n:<16} {format_value(v)}\n" for n, v in sorted(values.items())))


def write_atomic(path: str | os.PathLike[str], text: str) -> None:
    """Temp file + fsync + rename (+ fsync of the directory), so a crash loses nothing: the
    file is the old one or the new one, never part of either."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=target.name + ".", suffix=".tmp", dir=target.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    try:
        dir_fd = os.open(target.parent, os.O_RDONLY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)
    except OSError:
        pass


def read_parm(path: str | os.PathLike[str]) -> tuple[dict[str, float], list[str]]:
    """Parse a MAVProxy/Mission Planner parameter file (``NAME VALUE`` or ``NAME,VALUE``).

    Comments start with ``#``. Returns the values and a list of problems with line numbers.
    Raises ``FileNotFoundError`` with the path when the file is missing.
    """
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"parameter file not found: {p}")
    values: dict[str, float] = {}
    errors: list[str] = []
    for lineno, raw in enumerate(p.read_text(encoding="utf-8", errors="replace").splitlines(), 1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.replace(",", " ").split()
        if len(parts) < 2:
            errors.append(f"{p.name}:{lineno}: expected 'NAME VALUE', got {raw.strip()!r}")
            continue
        try:
            values[parts[0]] = float(parts[1])
        except ValueError:
            errors.append(f"{p.name}:{lineno}: {parts[0]}: not a number: {parts[1]!r}")
    return values, errors


# --- PARAM_VALUE on the wire: float32 --------------------------------------------------------
_F32 = struct.Struct("<f")


def f32(x: float) -> float:
    try:
        return _F32.unpack(_F32.pack(x))[0]
    except (OverflowError, struct.error):
        return math.copysign(math.inf, x)


def from_wire(x: float) -> float:
    """The shortest decimal whose float32 equals ``x``'s float32 (NaN/inf unchanged)."""
    if not math.isfinite(x):
        return x
    target = f32(x)
    for digits in range(6, 10):
        y = float(f"{x:.{digits}g}")
        if f32(y) == target:
            return y
    return x


def param_name(raw: object) -> str:
    if isinstance(raw, bytes | bytearray):
        raw = raw.decode("ascii", "replace")
    return str(raw).split("\x00", 1)[0].strip()


# --- the vehicle's declarations as data --------------------------------------------------------
def meta_json(decls: tuple[ParamDecl, ...]) -> str:
    """The declarations as the JSON text of ``param_meta.json``."""
    return json.dumps([asdict(d) for d in decls], indent=1) + "\n"


@cache
def declarations() -> tuple[ParamDecl, ...]:
    """The vehicle's parameter declarations, read from ``param_meta.json``."""
    return tuple(ParamDecl(**d) for d in json.loads(META_PATH.read_text(encoding="utf-8")))
