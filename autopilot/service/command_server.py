"""COMMAND_LONG / COMMAND_INT, vehicle side: exactly one COMMAND_ACK per command.

Pure: :meth:`CommandServer.handle` acts on the vehicle/scheduler and returns the messages to
send back to the requester (extra replies first, the ACK last). Results:

* ``COMPONENT_ARM_DISARM`` (400): p1 1 arm / 0 disarm, p2 21196 or 2989 force → ACCEPTED, or
  FAILED when the core refuses (its ``PreArm: …`` events become STATUSTEXT), DENIED for a bad p1.
* ``DO_SET_MODE`` (176): p2 custom mode → ACCEPTED, DENIED when the mode is not available.
* ``SET_MESSAGE_INTERVAL`` (511) / ``GET_MESSAGE_INTERVAL`` (510): DENIED for a message this
  vehicle does not stream.
* ``REQUEST_MESSAGE`` (512), ``REQUEST_AUTOPILOT_CAPABILITIES`` (520): the message, then
  ACCEPTED; DENIED when it cannot be produced. ``AVAILABLE_MODES`` (435) takes p2 = mode index
  (1-based; 0 or NaN = every mode, one message each); an index out of range is DENIED.
* ``RUN_PREARM_CHECKS`` (401): every failing pre-arm check as a ``PreArm: …`` STATUSTEXT, then
  ACCEPTED (none: all pass); TEMPORARILY_REJECTED while armed (as ArduPilot).
* ``CONDITION_YAW`` (115): p1 heading (deg), p2 rate (ignored), p3 direction (−1 ccw, 1 cw,
  0 by the angle's sign; relative only), p4 0 absolute / 1 relative to the heading target →
  ACCEPTED when armed in a heading-holding mode (STABILIZE, ALT_HOLD, GUIDED), else DENIED.
* ``NAV_TAKEOFF`` (22): p7 height above home (m) → ACCEPTED in GUIDED, armed and landed.
  ``NAV_LAND`` (21) → LAND, ``NAV_RETURN_TO_LAUNCH`` (20) → RTL (as a mode change).
* ``MISSION_START`` (300): p1 first item (0: resume) → AUTO, ACCEPTED when armed and AUTO can
  fly the mission, else FAILED (the reason as STATUSTEXT). ``DO_SET_MISSION_CURRENT`` (224):
  p1 seq → ACCEPTED, DENIED when there is no such item.
* ``DO_CHANGE_SPEED`` (178): p2 ground speed m/s of GUIDED/RTL legs (−1 unchanged, −2 back to
  ``WPNAV_SPEED``).
* ``DO_REPOSITION`` (192): p1 speed m/s (−1 unchanged), p2 bit 0 = switch to GUIDED, p4 yaw
  (NaN: keep), p5/p6 lat/lon (COMMAND_INT: degE7 with its frame; COMMAND_LONG: degrees), p7
  altitude (global frames AMSL, relative frames above home; NaN: keep) → a GUIDED leg there.
  DENIED outside GUIDED without the mode bit, for an unsupported frame or a bad target.
* sim push/wind/transmitter (31010/31011/31012): relayed to the sim, ACCEPTED when a sim is attached, else DENIED.
* anything else: UNSUPPORTED.

Every DENIED or FAILED command (but the protocol queries a client polls: intervals,
REQUEST_MESSAGE, capabilities) is followed by a STATUSTEXT that says why — the core's own
reason where it gives one, else ``<COMMAND>: refused, <why>``.

A retry (``confirmation`` > 0) of the command last acted on for that sender is ACKed with the
same result without acting again.

Mode changes, however made (command, SET_MODE, RC ch5, the core itself), are announced with
CURRENT_MODE to every ground link: the server ties that message to ``vehicle.mode`` with
:meth:`~autopilot.service.scheduler.Scheduler.watch`, so it goes out on the first step after.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Hashable

from pymavlink.dialects.v20 import ardupilotmega as mavlink

import protocol.link  # noqa: F401
from autopilot.service import position_targets
from autopilot.service import scheduler as sch
from autopilot.service import telemetry as tm
from autopilot.vehicle import Vehicle
from protocol.hil import CMD_SIM_PUSH, CMD_SIM_WIND, SIM_COMMANDS
from protocol.modes import FlightMode, mode_name
from protocol.names import command_name

ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
DENIED = mavlink.MAV_RESULT_DENIED
FAILED = mavlink.MAV_RESULT_FAILED
UNSUPPORTED = mavlink.MAV_RESULT_UNSUPPORTED

CMD_ARM = mavlink.MAV_CMD_COMPONENT_ARM_DISARM
CMD_SET_MODE = mavlink.MAV_CMD_DO_SET_MODE
CMD_GET_INTERVAL = mavlink.MAV_CMD_GET_MESSAGE_INTERVAL
CMD_SET_INTERVAL = mavlink.MAV_CMD_SET_MESSAGE_INTERVAL
CMD_REQUEST_MESSAGE = mavlink.MAV_CMD_REQUEST_MESSAGE
CMD_CAPABILITIES = mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES
CMD_TAKEOFF = mavlink.MAV_CMD_NAV_TAKEOFF
CMD_LAND = mavlink.MAV_CMD_NAV_LAND
CMD_RTL = mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH
CMD_CHANGE_SPEED = mavlink.MAV_CMD_DO_CHANGE_SPEED
CMD_REPOSITION = mavlink.MAV_CMD_DO_REPOSITION
CMD_CONDITION_YAW = mavlink.MAV_CMD_CONDITION_YAW
CMD_MISSION_START = mavlink.MAV_CMD_MISSION_START
CMD_SET_MISSION_CURRENT = mavlink.MAV_CMD_DO_SET_MISSION_CURRENT
CMD_RUN_PREARM = mavlink.MAV_CMD_RUN_PREARM_CHECKS
TEMPORARILY_REJECTED = mavlink.MAV_RESULT_TEMPORARILY_REJECTED
HEADING_HOLD_MODES = frozenset(
    {int(FlightMode.STABILIZE), int(FlightMode.ALT_HOLD), int(FlightMode.GUIDED)}
)
GLOBAL_AMSL_FRAMES = (mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_INT)
GLOBAL_RELATIVE_FRAMES = (
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
)
FORCE_CODES = (21196.0, 2989.0)
FINITE_SIM_COMMANDS = (CMD_SIM_PUSH, CMD_SIM_WIND)  # every parameter a number (the sim's rule)
SET_MODE_MSG = 11  # ArduPilot ACKs the SET_MODE message with command = its message id


# Protocol queries (a client polls them): refused without a STATUSTEXT, as ArduPilot does.
QUERIES = frozenset({CMD_GET_INTERVAL, CMD_SET_INTERVAL, CMD_REQUEST_MESSAGE, CMD_CAPABILITIES})


def _num(x: float, default: float = 0.0) -> float:
    return x if isinstance(x, int | float) and math.isfinite(x) else default


class CommandServer:
    """Answers commands for one vehicle.

    ``sim_attached()`` tells whether a sim is listening; ``relay(command, params)`` sends a
    COMMAND_LONG to it; ``build(msgid)`` produces a telemetry message (None if unknown).
    """

    def __init__(
        self,
        vehicle: Vehicle,
        scheduler: sch.Scheduler,
        build: Callable[[int], object | None],
        sim_attached: Callable[[], bool],
        relay: Callable[[int, list[float]], None],
    ) -> None:
        self.vehicle = vehicle
        self.scheduler = scheduler
        self.build = build
        self.sim_attached = sim_attached
        self.relay = relay
        self.last: dict[Hashable, tuple[int, int]] = {}  # sender → (command, result)
        self._why = ""  # a refusal's reason, set where it is found (see handle)
        self._frame: int | None = None
        self.handled = 0
        scheduler.watch(sch.CURRENT_MODE, lambda: vehicle.mode)

    def handle(
        self, sender: Hashable, command: int, params: list[float], confirmation: int = 0,
        frame: int | None = None,
    ) -> tuple[int, list[object]]:  # fmt: skip
        """(result, replies before the ACK) for one command from ``sender`` (sysid, compid);
        ``frame`` is COMMAND_INT's (its p5/p6 are then degE7), None for COMMAND_LONG."""
        prev = self.last.get(sender)
        if confirmation > 0 and prev is not None and prev[0] == command:
            return prev[1], []
        self._frame = frame
        self._why = ""
        events = len(self.vehicle.events)
        result, replies = self._dispatch(command, params)
        if (
            result in (DENIED, FAILED)
            and command not in QUERIES
            and len(self.vehicle.events) == events
        ):
            # Every refused command says why (the core's own reasons are events already).
            self.vehicle.statustext_refusal(
                f"{command_name(command)}: refused{', ' + self._why if self._why else ''}"
            )
        self.last[sender] = (command, result)
        self.handled += 1
        return result, replies

    def ack(self, command: int, result: int, sender: tuple[int, int]) -> object:
        return mavlink.MAVLink_command_ack_message(command, result, 0, 0, sender[0], sender[1])

    def set_mode_message(self, base_mode: int, custom_mode: int) -> int:
        if not base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return DENIED
        ok, _ = self.vehicle.set_mode(custom_mode)
        return ACCEPTED if ok else DENIED

    # ------------------------------------------------------------------ dispatch
    def _dispatch(self, command: int, p: list[float]) -> tuple[int, list[object]]:
        v = self.vehicle
        if command == CMD_ARM:
            force = _num(p[1]) in FORCE_CODES
            if _num(p[0], -1) == 1.0:
                return (ACCEPTED if v.arm(force=force, by_command=True).ok else FAILED), []
            if _num(p[0], -1) == 0.0:
                return (ACCEPTED if v.disarm(force=force).ok else FAILED), []
            self._why = f"param1 {p[0]:g} (1 arm, 0 disarm)"
            return DENIED, []
        if command == CMD_SET_MODE:
            mode = p[1]
            if not (math.isfinite(mode) and mode == int(mode) and 0 <= mode < 256):
                self._why = f"mode {mode:g} is not a mode number"
                return DENIED, []
            ok, _ = v.set_mode(int(mode))
            return (ACCEPTED if ok else DENIED), []
        if command == CMD_SET_INTERVAL:
            msgid, iv = _num(p[0], -2), _num(p[1], math.nan)
            ok = msgid == int(msgid) and self.scheduler.set_interval(int(msgid), iv)
            return (ACCEPTED if ok else DENIED), []
        if command == CMD_GET_INTERVAL:
            msgid = int(_num(p[0], -1))
            if not self.scheduler.streamable(msgid):
                return DENIED, []
            reply = mavlink.MAVLink_message_interval_message(
                msgid, self.scheduler.get_interval(msgid)
            )
            return ACCEPTED, [reply]
        if command == CMD_REQUEST_MESSAGE:
            msgid = _num(p[0], -1)
            if msgid != int(msgid) or msgid < 0:
                return DENIED, []
            if msgid == sch.AVAILABLE_MODES:
                index = _num(p[1])
                modes = tm.available_modes(int(index)) if index == int(index) else None
                return (ACCEPTED, modes) if modes else (DENIED, [])
            msg = self._message(int(msgid))
            return (ACCEPTED, [msg]) if msg is not None else (DENIED, [])
        if command == CMD_CONDITION_YAW:
            return self._condition_yaw(p), []
        if command == CMD_CAPABILITIES:
            return ACCEPTED, [self._message(sch.AUTOPILOT_VERSION)]
        if command == CMD_RUN_PREARM:
            if v.armed:  # pre-arm, as ArduPilot: not while armed
                return TEMPORARILY_REJECTED, []
            for f in v.prearm_failures():  # each failing check, as an arming attempt says it
                v.statustext_refusal(f.message)
            return ACCEPTED, []
        if command == CMD_TAKEOFF:
            return (ACCEPTED if v.guided_takeoff(p[6])[0] else DENIED), []
        if command in (CMD_LAND, CMD_RTL):
            mode = FlightMode.LAND if command == CMD_LAND else FlightMode.RTL
            return (ACCEPTED if v.set_mode(int(mode))[0] else DENIED), []
        if command == CMD_MISSION_START:
            return (ACCEPTED if v.mission_start(int(_num(p[0])))[0] else FAILED), []
        if command == CMD_SET_MISSION_CURRENT:
            seq = _num(p[0], -1.0)
            ok = seq == int(seq) and v.mission_set_current(int(seq))[0]
            return (ACCEPTED if ok else DENIED), []
        if command == CMD_CHANGE_SPEED:
            return self._change_speed(p[1]), []
        if command == CMD_REPOSITION:
            return self._reposition(p), []
        if command in SIM_COMMANDS:
            if not self.sim_attached():
                self._why = "no sim attached"
                return DENIED, []
            if command in FINITE_SIM_COMMANDS and not all(math.isfinite(x) for x in p):
                self._why = "parameters not finite"  # never relayed as zeros
                return DENIED, []
            self.relay(command, [_num(x) for x in p])
            return ACCEPTED, []
        return UNSUPPORTED, []

    def _condition_yaw(self, p: list[float]) -> int:
        v = self.vehicle
        angle_deg = p[0]
        if not v.armed:
            self._why = "not armed"
            return DENIED
        if v.mode not in HEADING_HOLD_MODES:
            self._why = f"mode {mode_name(v.mode)} does not hold a heading"
            return DENIED
        if not math.isfinite(angle_deg):
            self._why = f"angle {angle_deg}"
            return DENIED
        frame = _num(p[3])
        if frame == 0.0:
            v.set_heading_target(angle_deg)
        elif frame == 1.0:
            sign = -1.0 if _num(p[2]) < 0 else 1.0
            v.set_heading_target(v.yaw_target_deg + sign * angle_deg)
        else:
            self._why = f"param4 {p[3]:g} (0 absolute, 1 relative)"
            return DENIED
        return ACCEPTED

    def position_target(self, msg: object, is_global: bool) -> bool:
        """SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT (no ACK: refusals are STATUSTEXT)."""
        return position_targets.apply(self.vehicle, msg, is_global, self.global_target)

    def _change_speed(self, speed: float) -> int:
        v = self.vehicle
        if speed == -1.0:
            return ACCEPTED
        if speed == -2.0:
            v.nav.speed_override_mps = 0.0
            return ACCEPTED
        return ACCEPTED if v.set_speed(speed)[0] else DENIED

    def _reposition(self, p: list[float]) -> int:
        v = self.vehicle
        if v.mode != int(FlightMode.GUIDED):
            if not int(_num(p[1])) & mavlink.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE:
                self._why = f"mode {mode_name(v.mode)} is not GUIDED (param2 bit 0 switches)"
                return DENIED
            if not v.set_mode(int(FlightMode.GUIDED))[0]:
                return DENIED
        frame = self._frame
        scale = 1e-7 if frame is not None else 1.0
        if frame is None:
            frame = mavlink.MAV_FRAME_GLOBAL
        if frame not in GLOBAL_AMSL_FRAMES + GLOBAL_RELATIVE_FRAMES:
            v.statustext_refusal(f"Reposition: refused, frame {frame} not supported")
            return DENIED
        target = self.global_target(p[4] * scale, p[5] * scale, p[6], frame)
        if target is None:
            return DENIED
        if _num(p[0], -1.0) > 0.0 and not v.set_speed(p[0])[0]:
            return DENIED
        ok, _ = v.guided_goto(*target)
        if ok and math.isfinite(p[3]):
            v.set_heading_target(p[3])
        return ACCEPTED if ok else DENIED

    def global_target(
        self, lat_deg: float, lon_deg: float, alt_m: float, frame: int
    ) -> tuple[float, float, float] | None:
        """A global target → (north, east, altitude) in the vehicle's frames; lat/lon 0 or
        NaN keep the current position, NaN altitude keeps the current altitude."""
        v = self.vehicle
        pos, nav = v.pos, v.nav
        if not pos.has_origin:
            v.statustext_refusal("Reposition: refused, no position estimate (GPS)")
            return None
        if (lat_deg == 0.0 and lon_deg == 0.0) or not (math.isfinite(lat_deg + lon_deg)):
            n, e = pos.pn_m, pos.pe_m
        elif -90.0 <= lat_deg <= 90.0 and -180.0 <= lon_deg <= 180.0:
            n, e = pos.local_ne(lat_deg, lon_deg)
        else:
            v.statustext_refusal(f"Reposition: refused, lat/lon {lat_deg:g}, {lon_deg:g}")
            return None
        if not math.isfinite(alt_m):
            alt = v.est.alt_m
        elif frame in GLOBAL_RELATIVE_FRAMES:
            alt = nav.home_alt_m + alt_m
        else:
            alt = alt_m - pos.origin_alt_m
        return n, e, alt

    def _message(self, msgid: int) -> object | None:
        return self.build(msgid)
