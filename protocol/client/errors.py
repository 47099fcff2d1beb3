"""What :mod:`protocol.client` raises. A refusal carries the vehicle's result code and its
reason (the STATUSTEXT it sent around the refusal: README "Position flight and scripts" —
"Every refusal comes with a STATUSTEXT that says why"); a timeout is a :class:`TimeoutError`
that says what was waited for."""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from protocol.mission_client import MissionError, MissionTimeout
from protocol.names import mav_result_name, result_name

__all__ = [
    "ClientTimeout", "CommandError", "CommandTimeout", "ConnectTimeout", "LinkLostError",
    "MissionError", "MissionTimeout", "NotReadyError", "ParamError", "ParamTimeout",
    "command_name", "mav_result_name", "result_name",
]  # fmt: skip


def command_name(command: int) -> str:
    """``MAV_CMD_NAV_TAKEOFF`` for 22 (the number when the dialect does not name it)."""
    entry = mavlink.enums["MAV_CMD"].get(command)
    return entry.name if entry is not None else f"command {command}"


class ClientTimeout(TimeoutError):
    """``what`` did not come within ``timeout_s`` (wall clock)."""

    def __init__(self, what: str, timeout_s: float) -> None:
        super().__init__(f"timed out after {timeout_s:g} s waiting for {what}")
        self.what = what
        self.timeout_s = timeout_s


class ConnectTimeout(ClientTimeout):
    """No vehicle heartbeat on the link."""


class LinkLostError(ClientTimeout):
    """The vehicle stopped answering: no heartbeat for ``timeout_s``."""


class NotReadyError(ClientTimeout):
    """:meth:`~protocol.client.Vehicle.wait_ready` timed out; ``missing`` lists what lacked."""

    def __init__(self, missing: list[str], timeout_s: float) -> None:
        super().__init__("the vehicle to be ready (" + "; ".join(missing) + ")", timeout_s)
        self.missing = missing


class CommandTimeout(ClientTimeout):
    """No COMMAND_ACK for ``command`` after every retry."""

    def __init__(self, command: int, timeout_s: float) -> None:
        super().__init__(f"COMMAND_ACK for {command_name(command)}", timeout_s)
        self.command = command


class CommandError(RuntimeError):
    """The vehicle answered ``command`` with ``result`` (a MAV_RESULT other than ACCEPTED);
    ``reason`` is the STATUSTEXT it sent with the refusal ("" when it sent none)."""

    def __init__(self, command: int, result: int, reason: str = "") -> None:
        text = f"{command_name(command)} refused: {mav_result_name(result)}"
        super().__init__(f"{text} ({reason})" if reason else text)
        self.command = command
        self.result = result
        self.reason = reason


class ParamError(RuntimeError):
    """PARAM_SET of ``name`` to ``requested`` left it at ``actual`` (the vehicle refused and
    echoed the old value; None when nothing was echoed); ``reason`` is its STATUSTEXT."""

    def __init__(self, name: str, requested: float, actual: float | None, reason: str = "",
                 text: str = "") -> None:  # fmt: skip
        if not text:
            now = "no value echoed" if actual is None else f"it is {actual:g}"
            text = f"{name} not set to {requested:g}: {now}"
        super().__init__(f"{text} ({reason})" if reason else text)
        self.name = name
        self.requested = requested
        self.actual = actual
        self.reason = reason


class ParamTimeout(ParamError, TimeoutError):
    """No PARAM_VALUE for ``name`` (no such parameter, or the vehicle is not answering)."""

    def __init__(self, name: str, timeout_s: float, reason: str = "") -> None:
        super().__init__(name, math.nan, None, reason,
                         f"timed out after {timeout_s:g} s waiting for PARAM_VALUE {name}")  # fmt: skip
        self.timeout_s = timeout_s
