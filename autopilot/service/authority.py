"""Command authority: who sent what (README "Command authority").

* **The one in control** is the system ``SYSID_MYGCS`` (ArduPilot's parameter; 255 by default,
  the system id of MAVProxy, QGroundControl and ``quadpilot gcs``), whatever its component.
  Without MAVLink 2 signing anyone who reaches a ground port can command the vehicle (as with
  ArduPilot); these texts say who did.
* Every mode change and every arm or disarm made by a command (COMMAND_LONG/COMMAND_INT, SET_MODE)
  names its sender in the core's own text: ``Mode LOITER by 77/190``, ``Arming motors by
  255/190``, ``Disarming motors by 255/190`` — as the core says them (INFO) from the one in
  control, WARNING from any other system.
* Pilot input by message (RC_CHANNELS_OVERRIDE, MANUAL_CONTROL) is taken from the one in
  control only, as ArduPilot does; another system's is ignored, counted, and said once per
  sender: ``RC from 77/190 ignored: SYSID_MYGCS is 255``.
* A disarm in flight says so: ``Disarmed in flight by 77/190 (force)``, CRITICAL from a system
  other than the one in control (WARNING from it); a parameter set by another system is a
  WARNING ``Param ATC_RAT_RLL_P set by 77/190``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from autopilot.types import SEVERITY_CRITICAL, SEVERITY_INFO, SEVERITY_WARNING
from autopilot.vehicle import Vehicle
from protocol.modes import mode_name

MY_GCS_PARAM = "SYSID_MYGCS"  # declared with the GCS failsafe (ArduPilot's name)
DEFAULT_GCS_SYSID = 255
MODE_PREFIX = "Mode "
ARM_PREFIXES = ("Arming motors", "Disarming motors")


@dataclass(frozen=True)
class Before:
    """What a command may change, taken before it is acted on."""

    mode: int
    armed: bool
    flying: bool
    events: int  # the core's events already queued


class Authority:
    """Names the sender of what a ground command changed (see module); ``say(severity, text)``
    sends a STATUSTEXT. Call :meth:`after_command` before the core's events are flushed."""

    def __init__(self, vehicle: Vehicle, say: Callable[[int, str], None]) -> None:
        self.vehicle = vehicle
        self.say = say
        self.sticks_ignored = 0  # RC override / MANUAL_CONTROL from a system not in control
        self._sticks_refused: set[tuple[int, int]] = set()  # senders already told about

    def gcs_sysid(self) -> int:
        params = self.vehicle.params
        return int(params[MY_GCS_PARAM]) if MY_GCS_PARAM in params else DEFAULT_GCS_SYSID

    def in_control(self, sender: tuple[int, int]) -> bool:
        return sender[0] == self.gcs_sysid()

    def may_fly(self, sender: tuple[int, int]) -> bool:
        """Pilot input from ``sender`` is used (the one in control) or ignored (anyone else)."""
        if self.in_control(sender):
            return True
        self.sticks_ignored += 1
        if sender not in self._sticks_refused:
            self._sticks_refused.add(sender)
            self.say(SEVERITY_WARNING, f"RC from {sender[0]}/{sender[1]} ignored: "
                     f"SYSID_MYGCS is {self.gcs_sysid()}")  # fmt: skip
        return False

    def before(self) -> Before:
        v = self.vehicle
        return Before(v.mode, v.armed, v.armed and not v.land.landed, len(v.events))

    def after_command(self, sender: tuple[int, int], was: Before, force: bool = False) -> None:
        """After a command from ``sender`` (sysid, compid) was acted on: its mode and arming
        texts name it (a change the core did not announce is announced here)."""
        v = self.vehicle
        who = f"{sender[0]}/{sender[1]}"
        mine = self.in_control(sender)
        severity = SEVERITY_INFO if mine else SEVERITY_WARNING
        mode_said = arm_said = False
        for ev in v.events[was.events :]:
            is_mode = ev.text.startswith(MODE_PREFIX) and " " not in ev.text[len(MODE_PREFIX) :]
            if is_mode and v.mode != was.mode and not mode_said:  # "Mode LOITER", not "… refused"
                ev.text, ev.severity, mode_said = f"{ev.text} by {who}", severity, True
            elif ev.text.startswith(ARM_PREFIXES) and v.armed != was.armed and not arm_said:
                arm_said = True
                if not v.armed and was.flying:
                    ev.text = f"Disarmed in flight by {who}" + (" (force)" if force else "")
                    ev.severity = SEVERITY_WARNING if mine else SEVERITY_CRITICAL
                else:
                    ev.text, ev.severity = f"{ev.text} by {who}", severity
        if v.armed != was.armed and not arm_said:
            self.say(severity, f"{'Armed' if v.armed else 'Disarmed'} by {who}")
        if v.mode != was.mode and not mode_said:
            self.say(severity, f"Mode {mode_name(v.mode)} by {who}")

    def after_param_set(self, sender: tuple[int, int], name: str) -> None:
        """A parameter set was accepted: named when its sender is not the one in control."""
        if not self.in_control(sender):
            self.say(SEVERITY_WARNING, f"Param {name} set by {sender[0]}/{sender[1]}")
