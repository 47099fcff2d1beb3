"""What the message line says when the vehicle answers: a command's result with the vehicle's
reason (``takeoff: DENIED — Takeoff: refused, not armed``) or what was applied
(``wind: ACCEPTED — 5 m/s from 0°, gusts 0 m/s``), and a parameter change's echo, on whichever
screen the operator is.

A reason is the vehicle's warning (or worse) STATUSTEXT sent between the command's first send
and ``REASON_GRACE_S`` after its ACK — never an older text; for arming, its ``PreArm:`` /
``Arm:`` texts first. A refused result waits up to ``REASON_GRACE_S`` for a reason that follows
its ACK. Without one, a hint where the refusal is known: ArduPilot takes off only armed in
GUIDED (its FAILED comes with no text).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from protocol.ground.link import CommandResult, mavlink
from protocol.ground.param_client import CONFIRMED, PENDING, REFUSED, TIMED_OUT
from protocol.ground.state import ARMING_PREFIXES, VehicleView

REASON_GRACE_S = 1.0  # a reason may follow the ACK by this much (its own queue, a relay)
REASON_BEFORE_S = 2.0  # a result without a send time: texts this long before its ACK
SEVERITY_WARNING = 4
ARDUPILOT = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
ARM = mavlink.MAV_CMD_COMPONENT_ARM_DISARM


def reason_for(v: VehicleView | None, r: CommandResult) -> str:
    """The vehicle's own reason for refusing ``r`` ("" while it has given none)."""
    if v is None:
        return ""
    start = r.sent_s if math.isfinite(r.sent_s) else r.t_s - REASON_BEFORE_S
    lines = [line for line in v.status if start <= line.t_s <= r.t_s + REASON_GRACE_S
             and line.severity <= SEVERITY_WARNING]  # fmt: skip
    if r.command == ARM:
        arming = [line for line in lines if line.text.startswith(ARMING_PREFIXES)]
        lines = arming or lines
    if not lines:
        return ""
    before = [line for line in lines if line.t_s <= r.t_s]
    return (before[-1] if before else lines[0]).text  # the last before the ACK, else the first


def hint_for(v: VehicleView | None, r: CommandResult) -> str:
    """What to do, for a refusal the vehicle does not explain ("" when none is known)."""
    if v is None or r.ok or r.result < 0:
        return ""
    if r.command == mavlink.MAV_CMD_NAV_TAKEOFF and v.autopilot == ARDUPILOT:
        if v.mode_name != "GUIDED":
            return f"in {v.mode_name}: switch to GUIDED first (mode GUIDED), arm, then take off"
        if not v.armed:
            return "arm first (GUIDED takes off only armed)"
    return ""


@dataclass
class ShownResult:
    """A refused result on the message line, still waiting for its reason."""

    result: CommandResult
    until_s: float
    line: str  # what the message line says meanwhile


def result_line(v: VehicleView | None, r: CommandResult) -> tuple[str, bool]:
    """(the line, whether the reason is final) for one result."""
    if r.ok:
        return r.text + (f" — {r.detail}" if r.detail else ""), True
    reason = reason_for(v, r)
    if reason:
        return f"{r.text} — {reason}", True
    hint = hint_for(v, r)
    return r.text + (f" — {hint}" if hint else ""), False


class ParamEchoes:
    """The outcome of each change set one by one (``:param set``, the parameter screen's edit,
    undo) — CONFIRMED by the vehicle's echo, REFUSED, TIMED_OUT — said once when it arrives,
    whichever screen shows then. (A ``.parm`` load's many changes are not said one by one.)"""

    def __init__(self) -> None:
        self._wanted: list[object] = []  # PendingChange, awaiting their outcome

    def want(self, change: object | None) -> None:
        if change is not None:
            self._wanted.append(change)

    def fresh(self) -> list[tuple[str, bool]]:
        out = []
        for ch in list(self._wanted):
            state = ch.state  # type: ignore[attr-defined]
            if state is PENDING:
                continue
            self._wanted.remove(ch)
            if state in (CONFIRMED, REFUSED, TIMED_OUT):  # (not SUPERSEDED by a newer one)
                out.append(echo_line(ch))
        return out


def echo_line(ch: object) -> tuple[str, bool]:
    name, state = ch.name, ch.state  # type: ignore[attr-defined]
    value = f"{ch.requested:.7g}"  # type: ignore[attr-defined]
    if state is CONFIRMED:
        return f"{name} = {value}: CONFIRMED by the vehicle", True
    if state is REFUSED:
        kept = ch.reported  # type: ignore[attr-defined]
        return f"{name} → {value}: REFUSED, the vehicle kept {kept:.7g}", False
    return f"{name} → {value}: no echo from the vehicle ({ch.attempts} tries)", False  # type: ignore[attr-defined]
