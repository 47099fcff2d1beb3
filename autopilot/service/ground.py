"""Ground messages → the servers. Messages addressed to another system or component are
counted (``LinkStats.wrong_target``) and ignored; replies go back on the link and to the
address the request came from. What a command changed (mode, armed) and a parameter set by a
system other than the one in control are announced with the sender
(:mod:`autopilot.service.authority`)."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

from autopilot.service.command_server import CMD_ARM, FORCE_CODES, SET_MODE_MSG
from autopilot.types import SEVERITY_WARNING
from protocol.params import param_name

if TYPE_CHECKING:
    from autopilot.service.links import Endpoint
    from autopilot.service.service import Service

GCS_HEARTBEAT_TYPES = ("HEARTBEAT", "RADIO_STATUS", "TIMESYNC", "SYSTEM_TIME")
MISSION_TYPES = frozenset(
    {"MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_REQUEST_LIST",
     "MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_CLEAR_ALL", "MISSION_SET_CURRENT",
     "MISSION_ACK"}
)  # fmt: skip


class GroundHandler:
    def __init__(self, svc: Service) -> None:
        self.svc = svc
        self.unhandled = 0

    def _for_us(self, link: Endpoint, msg: object) -> bool:
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        if ts not in (0, self.svc.sysid) or tc not in (0, 1):
            link.stats.wrong_target += 1
            return False
        return True

    def handle(self, link: Endpoint, msg: object, addr: object) -> None:
        try:
            self._handle(link, msg, addr)
        except Exception as exc:  # never let one odd message stop the vehicle
            self.unhandled += 1
            self.svc.log(f"ground message {msg!r} failed: {exc!r}")

    def _handle(self, link: Endpoint, msg: object, addr: object) -> None:
        t = msg.get_type()  # type: ignore[attr-defined]
        if not self.svc.ground_loop.admit(link, msg, addr, t):  # the senders' caps
            return
        svc = self.svc
        if t in GCS_HEARTBEAT_TYPES:
            # The GCS failsafe's clock: its arrival, on the vehicle clock. With signing on, a
            # HEARTBEAT is taken unsigned (MAVLink spec) but only a signed one keeps the GCS
            # alive: an unsigned one is anybody's and must not hold off the failsafe.
            if t == "HEARTBEAT" and (not link.signing or msg.get_signed()):  # type: ignore[attr-defined]
                src = msg.get_srcSystem()  # type: ignore[attr-defined]
                svc.vehicle.failsafe.gcs_heartbeat(src, max(svc.last_t_us, 0))
            return
        sender = (msg.get_srcSystem(), msg.get_srcComponent())  # type: ignore[attr-defined]
        if t == "MANUAL_CONTROL":
            if msg.target not in (0, svc.sysid):  # type: ignore[attr-defined]
                link.stats.wrong_target += 1
            elif svc.authority.may_fly(sender):
                m = msg
                svc.pilot.manual_control(m.x, m.y, m.z, m.r, max(svc.last_t_us, 0))  # type: ignore[attr-defined]
            return
        if not self._for_us(link, msg):
            return
        reply = link.send
        if t == "RC_CHANNELS_OVERRIDE":
            if svc.authority.may_fly(sender):
                m = msg
                chans = [m.chan1_raw, m.chan2_raw, m.chan3_raw, m.chan4_raw, m.chan5_raw]  # type: ignore[attr-defined]
                svc.pilot.rc_override(chans, max(svc.last_t_us, 0))
        elif t in ("COMMAND_LONG", "COMMAND_INT"):
            m = msg
            frame = None
            if t == "COMMAND_LONG":
                params = [m.param1, m.param2, m.param3, m.param4, m.param5, m.param6, m.param7]  # type: ignore[attr-defined]
                conf = m.confirmation  # type: ignore[attr-defined]
            else:
                params = [m.param1, m.param2, m.param3, m.param4, float(m.x), float(m.y), m.z]  # type: ignore[attr-defined]
                conf = 0
                frame = m.frame  # type: ignore[attr-defined]
            cs = svc.commands
            was = svc.authority.before()
            result, replies = cs.handle((link, addr, *sender), m.command, params, conf, frame)  # type: ignore[attr-defined]
            force = m.command == CMD_ARM and params[1] in FORCE_CODES  # type: ignore[attr-defined]
            svc.authority.after_command(sender, was, force)  # names the sender in the events
            svc.flush_events()  # the reasons (PreArm: …) before the result
            for r in replies:
                reply(r, addr)
            reply(cs.ack(m.command, result, sender), addr)  # type: ignore[attr-defined]
        elif t in ("SET_POSITION_TARGET_LOCAL_NED", "SET_POSITION_TARGET_GLOBAL_INT"):
            svc.commands.position_target(msg, t == "SET_POSITION_TARGET_GLOBAL_INT")
            svc.flush_events()
        elif t in MISSION_TYPES:
            for r in svc.missions.handle(msg, sender, (link, addr), time.monotonic()):
                reply(r, addr)
        elif t == "SET_MODE":
            cs = svc.commands
            was = svc.authority.before()
            result = cs.set_mode_message(msg.base_mode, msg.custom_mode)  # type: ignore[attr-defined]
            svc.authority.after_command(sender, was)
            svc.flush_events()
            reply(cs.ack(SET_MODE_MSG, result, sender), addr)
        elif t == "PARAM_REQUEST_LIST":
            svc.params.request_list((link, addr))
        elif t == "PARAM_REQUEST_READ":
            m = msg
            pv = svc.params.request_read(m.param_id, m.param_index)  # type: ignore[attr-defined]
            if pv is not None:
                reply(pv, addr)
        elif t == "PARAM_SET":
            m = msg
            value = m.param_value  # type: ignore[attr-defined]
            pv, reason = svc.params.set(m.param_id, value)  # type: ignore[attr-defined]
            if pv is not None and not svc.param_store.hold((link, addr), pv):
                reply(pv, addr)  # else sent once the set is on disk (Service.send_param_echoes)
            if reason:
                svc.statustext(SEVERITY_WARNING, reason)
            elif pv is not None:
                svc.authority.after_param_set(sender, param_name(m.param_id))  # type: ignore[attr-defined]
        elif t == "SETUP_SIGNING":
            svc.statustext(*svc.signing.setup(link, msg, addr, svc.authority.in_control(sender)))
        elif t == "REQUEST_DATA_STREAM":
            m = msg
            rate = m.req_message_rate  # type: ignore[attr-defined]
            svc.scheduler.set_stream(m.req_stream_id, float(rate), bool(m.start_stop))  # type: ignore[attr-defined]
