"""Parameters: one declaration each, a registry that validates every set, presets, `.parm` files.

Each module declares its own parameters next to the code that reads them (a module-level
``PARAMS`` tuple of :class:`ParamDecl`). :func:`all_declarations` gathers them; the
:class:`ParamRegistry` holds the values and refuses any set that is unknown, NaN, infinite or out
of range, keeping the old value and giving the reason. Listeners (the vehicle) are told of every
accepted change and copy the value into their controllers, so a set takes effect on the next
control step without any lookups in the hot path.
"""

from __future__ import annotations

import math
import os
import re
import tempfile
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path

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


@dataclass(frozen=True, slots=True)
class SetResult:
    """Outcome of a set: ``ok``, the value now in force, and the reason when refused."""

    ok: bool
    value: float
    reason: str = ""


Listener = Callable[[str, float], None]


class ParamRegistry(Mapping[str, float]):
    """The vehicle's parameter values, a read-only mapping name → value; :meth:`set` is the
    only way to change one. The set of names is fixed at construction."""

    def __init__(self, decls: Iterable[ParamDecl]) -> None:
        self._decls: dict[str, ParamDecl] = {}
        for d in decls:
            if d.name in self._decls:
                raise ValueError(f"parameter {d.name} declared twice")
            self._decls[d.name] = d
        self._names: tuple[str, ...] = tuple(sorted(self._decls))
        self._index = {n: i for i, n in enumerate(self._names)}
        self._values: dict[str, float] = {n: float(d.default) for n, d in self._decls.items()}
        self._listeners: list[Listener] = []

    # --- lookup -------------------------------------------------------------------------------
    def __contains__(self, name: object) -> bool:
        return name in self._decls

    def __len__(self) -> int:
        return len(self._names)

    def __getitem__(self, name: str) -> float:
        return self._values[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._names)

    def names(self) -> tuple[str, ...]:
        """All names, in the stable order used for ``param_index``."""
        return self._names

    def index(self, name: str) -> int:
        return self._index[name]

    def decl(self, name: str) -> ParamDecl:
        return self._decls[name]

    def as_dict(self) -> dict[str, float]:
        """A copy of every value, name → value."""
        return dict(self._values)

    def changed_from_default(self) -> dict[str, float]:
        return {n: v for n, v in self._values.items() if v != self._decls[n].default}

    # --- change ---------------------------------------------------------------------------------
    def subscribe(self, listener: Listener) -> None:
        """Call ``listener(name, value)`` after every accepted change."""
        self._listeners.append(listener)

    def check(self, name: str, value: float) -> str | None:
        d = self._decls.get(name)
        if d is None:
            return f"unknown parameter {name!r}"
        return d.check(value)

    def set(self, name: str, value: float) -> SetResult:
        """Set ``name`` to ``value``; refused (old value kept) with a reason when invalid."""
        reason = self.check(name, value)
        if reason is not None:
            return SetResult(False, self._values.get(name, math.nan), reason)
        value = float(value)
        if self._values[name] != value:
            self._values[name] = value
            for listener in self._listeners:
                listener(name, value)
        return SetResult(True, value)

    def set_many(self, values: dict[str, float]) -> list[str]:
        """Set several; returns the reasons of those refused (the others are applied)."""
        errors = []
        for n, v in values.items():
            r = self.set(n, v)
            if not r.ok:
                errors.append(r.reason)
        return errors

    def reset_defaults(self) -> None:
        for n, d in self._decls.items():
            self.set(n, d.default)

    def apply_preset(self, preset: str) -> None:
        """Reset to defaults, then apply a named preset (see :data:`PRESETS`)."""
        try:
            values = PRESETS[preset]
        except KeyError:
            raise KeyError(f"unknown preset {preset!r}; known: {', '.join(PRESETS)}") from None
        self.reset_defaults()
        errors = self.set_many(values)
        if errors:
            raise ValueError(f"preset {preset}: {'; '.join(errors)}")

    # --- files --------------------------------------------------------------------------------
    def save_parm(self, path: str | os.PathLike[str]) -> None:
        """Write every value to a MAVProxy-style ``.parm`` file atomically."""
        write_parm(path, self._values)

    def load_parm(self, path: str | os.PathLike[str]) -> list[str]:
        """Apply a ``.parm`` file; returns the problems (bad lines, refused values)."""
        values, errors = read_parm(path)
        errors += self.set_many(values)
        return errors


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


# The paper's Table 6 verbatim, with this unit mapping (the paper states none):
#  angle P: deg of error -> deg/s of rate setpoint;  rate P: µs of PWM per deg/s of rate error;
#  rate I: µs per (deg/s · s);  rate D: µs per deg/s²;  height P: m of error -> m/s of climb rate.
# Controllers the paper does not have (the climb-rate PI under the height P, feed-forwards) keep
# their `tuned` values; the paper's D and I filters are not stated, ours are kept.
PAPER_TABLE6: dict[str, float] = {
    "ANG_RLL_P": 0.40,
    "RAT_RLL_P": 0.50,
    "RAT_RLL_I": 0.60,
    "RAT_RLL_D": 0.07,
    "ANG_PIT_P": 0.40,
    "RAT_PIT_P": 0.50,
    "RAT_PIT_I": 0.60,
    "RAT_PIT_D": 0.07,
    "ANG_YAW_P": 0.65,
    "RAT_YAW_P": 0.50,
    "RAT_YAW_I": 0.0,
    "RAT_YAW_D": 0.0,
    "ALT_POS_P": 0.65,
}

PRESETS: dict[str, dict[str, float]] = {
    "tuned": {},
    "paper-table6": PAPER_TABLE6,
}


def all_declarations() -> tuple[ParamDecl, ...]:
    """Every parameter of the flight core, gathered from the modules that read them."""
    from autopilot import (
        altitude,
        arming,
        attitude,
        auto_mode,
        drag_observer,
        estimator,
        failsafe,
        geofence,
        mixer,
        modes,
        nav,
        position_control,
        position_estimator,
    )

    decls: list[ParamDecl] = []
    for module in (
        attitude, altitude, mixer, estimator, drag_observer, position_estimator, arming, modes,
        position_control, nav, auto_mode, geofence, failsafe,
    ):  # fmt: skip
        decls.extend(module.PARAMS)
    return tuple(decls)


def make_registry(preset: str = "tuned") -> ParamRegistry:
    reg = ParamRegistry(all_declarations())
    if preset != "tuned":
        reg.apply_preset(preset)
    return reg
