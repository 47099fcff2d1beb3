"""The ':sim' verb: our SITL's faults, which the autopilot relays to its simulator, to cause a
failsafe on purpose (README "Failsafes"; run by :mod:`gcs.commands`):

* ``sim radio off|on`` — the pilot's transmitter (31012 param6): off is RC loss
* ``sim gps off|on`` — the GPS (31013): off is no fix, position loss
* ``sim battery VOLTS`` — the pack reads VOLTS low (31014, 0..100; 0 ends the fault)
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from gcs.cmdline_args import _args, _Bad, _number
from protocol.hil import CMD_SIM_BATTERY, CMD_SIM_GPS, CMD_SIM_RC

USAGE = "sim radio off|on | sim gps off|on | sim battery VOLTS"
SIM_HELP: dict[str, str] = {
    "sim": USAGE + " — our SITL's faults: cut the radio, drop the GPS, the pack reading low",
}
SIM_SUBWORDS: dict[str, tuple[str, ...]] = {"sim": ("radio", "gps", "battery")}


@dataclass(frozen=True)
class SimFault:
    what: str  # radio | gps | battery
    value: float  # radio, gps: 1 the fault (off), 0 cleared (on); battery: volts low

    def command(self) -> tuple[int, tuple[float, ...]]:
        """The sim command and its parameters."""
        if self.what == "radio":
            return CMD_SIM_RC, (0.0, 0.0, 0.0, 0.0, 0.0, self.value)
        if self.what == "gps":
            return CMD_SIM_GPS, (self.value,)
        return CMD_SIM_BATTERY, (self.value,)

    def detail(self) -> str:
        """What was asked (its result line echoes it)."""
        if self.what == "battery":
            return f"the pack reads {self.value:g} V low" if self.value else "no battery fault"
        return f"{'radio' if self.what == 'radio' else 'GPS'} {'off' if self.value else 'on'}"


def _sim(args: list[str]) -> SimFault:
    _args(USAGE, args, 2, 2)
    what, arg = args[0].lower(), args[1].lower()
    if what in ("radio", "gps"):
        if arg not in ("off", "on"):
            raise _Bad(f"{USAGE}: {what} takes off or on, got {args[1]!r}")
        return SimFault(what, 1.0 if arg == "off" else 0.0)
    if what == "battery":
        volts = _number(USAGE, "VOLTS", args[1])
        if not 0.0 <= volts <= 100.0:
            raise _Bad(f"{USAGE}: VOLTS must be 0..100, got {volts:g}")
        return SimFault(what, volts)
    raise _Bad(f"{USAGE}: unknown fault {args[0]!r}")


SIM_PARSERS: dict[str, Callable[[list[str]], Any]] = {"sim": _sim}
