"""Command authority: who sent what (README "Command authority").

* **The one in control** is the system ``SYSID_MYGCS`` (ArduPilot's parameter; 255 by default,
  the system id of MAVProxy, QGroundControl and ``quadpilot gcs``), whatever its component.
  Without MAVLink 2 signing anyone who reaches a ground port can command the vehicle (as with
  ArduPilot); these texts say who did.
* Every mode change and every arm or disarm made by a command (COMMAND_LONG/COMMAND_INT, SET_MODE)
  is announced with its sender: ``Mode LOITER by 77/190``, ``Armed by 255/190``,
  ``Disarmed by 255/190`` — INFO from the one in control, WARNING from any other.
* From a system other than the one in control, a disarm in flight is CRITICAL
  (``Disarmed in flight by 77/190 (force)``) and every parameter it sets is a WARNING
  (``Param ATC_RAT_RLL_P set by 77/190``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from autopilot.types import SEVERITY_CRITICAL, SEVERITY_INFO, SEVERITY_WARNING
from autopilot.vehicle import Vehicle
from protocol.modes import mode_name

MY_GCS_PARAM = "SYSID_MYGCS"  # declared with the GCS failsafe (ArduPilot's name)
DEFAULT_GCS_SYSID = 255


@dataclass(frozen=True)
class Before:
    """What a command may change, taken before it is acted on."""

    mode: int
    armed: bool
    flying: bool


class Authority:
    """Announces, with its sender, what a ground command changed (see module); ``say(severity,
    text)`` sends a STATUSTEXT."""

    def __init__(self, vehicle: Vehicle, say: Callable[[int, str], None]) -> None:
        self.vehicle = vehicle
        self.say = say

    def gcs_sysid(self) -> int:
        params = self.vehicle.params
        return int(params[MY_GCS_PARAM]) if MY_GCS_PARAM in params else DEFAULT_GCS_SYSID

    def in_control(self, sender: tuple[int, int]) -> bool:
        return sender[0] == self.gcs_sysid()

    def before(self) -> Before:
        v = self.vehicle
        return Before(v.mode, v.armed, v.armed and not v.land.landed)

    def after_command(self, sender: tuple[int, int], was: Before, force: bool = False) -> None:
        """After a command from ``sender`` (sysid, compid) was acted on: say what it changed."""
        v = self.vehicle
        who = f"{sender[0]}/{sender[1]}"
        mine = self.in_control(sender)
        normal = SEVERITY_INFO if mine else SEVERITY_WARNING
        if v.armed != was.armed:
            if v.armed:
                self.say(normal, f"Armed by {who}" + (" (force)" if force else ""))
            else:
                text = f"Disarmed{' in flight' if was.flying else ''} by {who}"
                text += " (force)" if force else ""
                self.say(SEVERITY_CRITICAL if was.flying and not mine else normal, text)
        if v.mode != was.mode:
            self.say(normal, f"Mode {mode_name(v.mode)} by {who}")

    def after_param_set(self, sender: tuple[int, int], name: str) -> None:
        """A parameter set was accepted: named when its sender is not the one in control."""
        if not self.in_control(sender):
            self.say(SEVERITY_WARNING, f"Param {name} set by {sender[0]}/{sender[1]}")
