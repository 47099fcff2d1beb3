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
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass

from protocol.params import (  # the declaration and the file format are shared with the GCS
    NAME_RE,
    ParamDecl,
    format_value,
    read_parm,
    write_atomic,
    write_parm,
)

__all__ = [
    "NAME_RE", "ParamDecl", "ParamRegistry", "SetResult", "all_declarations", "format_value",
    "make_registry", "read_parm", "write_atomic", "write_parm",
]  # fmt: skip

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
