"""What the operator's actions send: arming (with confirmations where the vehicle could fall),
modes, parameters, sticks, sim disturbances, and the ":" command line (:mod:`gcs.cmdline`).

Everything goes through the app's :class:`protocol.ground.link.GcsLink`; commands are tracked until their
ACK there, and a refusal is shown with the vehicle's own reason (the STATUSTEXT it sent just
before the ACK, e.g. ``PreArm: …``)."""

from __future__ import annotations

import fnmatch
import math
from typing import TYPE_CHECKING

from gcs import cmdline as c
from gcs.cmdline_nav import FenceList, NavAction, WpList
from gcs.cmdline_replay import Pause, Seek, Speed
from gcs.cmdline_signing import SigningAction, SigningStatus
from gcs.cmdline_sim import SimFault
from gcs.confirm import ConfirmScreen
from gcs.mission_commands import MissionCommands
from gcs.sticks import KeyboardSticks
from protocol.ground.link import mavlink
from protocol.ground.mode_tables import ModeEntry, find_mode, px4_split
from protocol.ground.param_client import RequestList, RequestRead, SetParam
from protocol.hil import CMD_SIM_PUSH, CMD_SIM_WIND
from protocol.params import declarations

if TYPE_CHECKING:
    from gcs.app import GcsApp
    from protocol.ground.state import VehicleView

ARM = mavlink.MAV_CMD_COMPONENT_ARM_DISARM
SHOW_MAX = 100  # :param show lists this many in the messages log (the parameter screen: all)
FORCE_MAGIC = 21196.0
PX4 = mavlink.MAV_AUTOPILOT_PX4
# what the command line may do in a replay (read-only: nothing here sends); the rest is refused
READ_ONLY_ACTIONS = (c.ParamShow, c.ParamSave, c.ParamDiff, c.Vehicle, c.Link, c.Tune, c.ShowLog,
                     c.Help, c.Quit, WpList, FenceList, Seek, Speed, Pause,
                     SigningStatus)  # fmt: skip


class CommandRunner:
    def __init__(self, app: GcsApp) -> None:
        self.app = app
        self.nav = MissionCommands(app)  # wp, fence, guided

    @property
    def link(self):  # type: ignore[no-untyped-def]
        return self.app.link

    def _vehicle(self) -> VehicleView | None:
        return self.link.state.vehicle

    # ------------------------------------------------------------------ arming
    def arm(self, force: bool = False) -> None:
        if self.app.refuse_in_replay("arm"):
            return
        if self._vehicle() is None:
            self.app.say("no vehicle", ok=False)
            return
        self.link.command(ARM, 1, FORCE_MAGIC if force else 0, label="arm")
        self.app.say("arming…")

    def disarm(self, force: bool = False) -> None:
        if self.app.refuse_in_replay("disarm"):
            return
        v = self._vehicle()
        if v is None:
            self.app.say("no vehicle", ok=False)
            return
        in_air = v.in_air

        def send(yes: bool | None = True) -> None:
            if yes:
                self.link.command(ARM, 0, FORCE_MAGIC if force else 0,
                                  label="force disarm" if force else "disarm")  # fmt: skip
                self.app.say("disarming…")
            else:
                self.app.say("disarm cancelled")

        if force:

            def second(yes: bool | None) -> None:
                if yes:
                    self.app.push_screen(
                        ConfirmScreen("Really force-disarm?",
                                      "The motors stop at once, whatever the vehicle is doing."),
                        send,
                    )  # fmt: skip
                else:
                    send(False)

            self.app.push_screen(ConfirmScreen("Force disarm?", "Skips the vehicle's checks."),
                                 second)  # fmt: skip
        elif in_air:
            self.app.push_screen(
                ConfirmScreen("Disarm in the air?", "The vehicle is flying: it will fall."), send
            )
        else:
            send(True)

    # ------------------------------------------------------------------ modes
    def set_mode(self, entry: ModeEntry) -> None:
        if self.app.refuse_in_replay(f"mode {entry.name}"):
            return
        v = self._vehicle()
        if v is None:
            self.app.say("no vehicle", ok=False)
            return
        if v.autopilot == PX4:
            main, sub = px4_split(entry.custom_mode)
            self.link.command(mavlink.MAV_CMD_DO_SET_MODE, entry.base_mode, main, sub,
                              label=f"mode {entry.name}")  # fmt: skip
        else:
            self.link.command(mavlink.MAV_CMD_DO_SET_MODE, entry.base_mode, entry.custom_mode,
                              label=f"mode {entry.name}")  # fmt: skip
        self.app.say(f"mode {entry.name}…")

    # ------------------------------------------------------------------ sticks
    def send_sticks(self, sticks: KeyboardSticks, now_s: float) -> None:
        v = self._vehicle()
        if v is None:
            return
        if v.autopilot != mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA:  # PX4 and the rest
            if sticks.active:
                x, y, z, r = sticks.manual_control(now_s)
                self.link.send(lambda mav: mav.manual_control_send(v.sysid, x, y, z, r, 0))
            return
        chans = sticks.rc_override(now_s)
        self.link.send(lambda mav: mav.rc_channels_override_send(v.sysid, v.compid, *chans))

    # ------------------------------------------------------------------ parameters
    def known_params(self, v: VehicleView) -> dict | None:
        """Our declarations when the vehicle is a quadpilot one (AUTOPILOT_VERSION's uid)."""
        if v.is_quadpilot:
            return {d.name: d for d in declarations()}
        return None

    def send_param_requests(self, requests: list) -> None:
        v = self._vehicle()
        if v is None:
            return
        for r in requests:
            if isinstance(r, RequestList):
                self.link.send(lambda mav: mav.param_request_list_send(v.sysid, v.compid))
            elif isinstance(r, RequestRead):
                name = (r.name or "").encode()
                self.link.send(lambda mav, r=r, n=name: mav.param_request_read_send(
                    v.sysid, v.compid, n, r.index
                ))  # fmt: skip
            elif isinstance(r, SetParam):
                self.link.send(lambda mav, r=r: mav.param_set_send(
                    v.sysid, v.compid, r.name.encode(), r.value, r.type
                ))  # fmt: skip

    def param_set(self, name: str, value: float) -> bool:
        if self.app.refuse_in_replay(f"param set {name}"):
            return False
        with self.link.lock:
            requests, reason = self.app.params.set(name, value, self.link.clock())
        if reason:
            self.app.say(reason, ok=False)
            return False
        self.send_param_requests(requests)
        self.app.param_echoes.want(self.app.params.last_change())
        self.app.say(f"{name} → {value:g} sent, waiting for the vehicle's echo…")
        return True

    def pick_vehicle(self, sysid: int) -> None:
        with self.link.lock:
            ok = self.link.state.select(sysid)
        self.app.say(f"vehicle {sysid}" if ok else f"no vehicle {sysid} on the link", ok=ok)

    # ------------------------------------------------------------------ the command line
    def run_line(self, line: str) -> None:
        action = c.parse(line)
        if isinstance(action, c.ParseError):
            self.app.say(action.message, ok=False)
            return
        self.run(action, line.strip().removeprefix(":").strip())

    def run(self, a: object, line: str = "") -> None:
        app = self.app
        if not isinstance(a, READ_ONLY_ACTIONS) and app.refuse_in_replay(line):
            return
        if isinstance(a, Seek | Speed | Pause):
            app.replay_command(a)
        elif isinstance(a, SigningAction):
            from gcs.signing_commands import run_signing

            run_signing(app, a)
        elif isinstance(a, NavAction):
            self.nav.run(a)
        elif isinstance(a, c.Arm):
            self.arm(a.force)
        elif isinstance(a, c.Disarm):
            self.disarm(a.force)
        elif isinstance(a, c.SetMode):
            entry = find_mode(app.mode_entries(), a.name)
            if entry is None:
                app.say(f"unknown mode {a.name}; known: "
                        + " ".join(e.name for e in app.mode_entries()), ok=False)  # fmt: skip
            else:
                self.set_mode(entry)
        elif isinstance(a, c.ListModes):  # printed, as MAVProxy does; m opens the pick list
            names = [e.name for e in app.mode_entries()]
            if names:
                app.report("modes: " + " ".join(names) + "  (m: pick list)", always_log=True)
            else:
                app.say("this vehicle offers no mode list")
        elif isinstance(a, c.ParamSet):
            self.param_set(a.name, a.value)
        elif isinstance(a, c.ParamShow):
            with self.link.lock:
                hits = [p for p in app.params.all() if fnmatch.fnmatchcase(p.name, a.pattern)]
            if not hits:
                app.say(f"no parameter matches {a.pattern}")
            else:
                listed = hits[:SHOW_MAX]
                more = len(hits) - len(listed)
                app.report("  ".join(f"{p.name}={p.value:g}" for p in hits),
                           [f"{p.name} = {p.value:.7g}" for p in listed]
                           + ([f"+{more} more: the parameter screen (p, / to search) lists all"]
                              if more else []),
                           f"{len(hits)} match {a.pattern}")  # fmt: skip
        elif isinstance(a, c.ParamFetch):
            with self.link.lock:
                reqs = ([RequestRead(a.name, -1)] if a.name
                        else app.params.start_download(self.link.clock()))  # fmt: skip
            self.send_param_requests(reqs)
            app.say(f"fetching {a.name or 'all parameters'}…")
        elif isinstance(a, c.ParamSave):
            with self.link.lock:
                err = app.params.save_parm(a.path)
            app.say(err or f"saved {len(app.params)} parameters to {a.path}", ok=err is None)
        elif isinstance(a, c.ParamLoad):
            with self.link.lock:
                reqs, errors = app.params.load_parm(a.path, self.link.clock())
            self.send_param_requests(reqs)
            n = sum(1 for r in reqs if isinstance(r, SetParam))
            if not errors:
                app.say(f"{a.path}: {n} changes sent", ok=True)
            else:
                head = f"{a.path}: {n} changes sent; {len(errors)} problem(s): {errors[0]}"
                more = f" (+{len(errors) - 1} more)" if len(errors) > 1 else ""
                app.report(f"{head}; " + "; ".join(errors[1:]) if more else head,
                           [f"{a.path}: {e}" for e in errors], head + more, ok=False,
                           always_log=True)  # fmt: skip
        elif isinstance(a, c.ParamDiff):
            with self.link.lock:
                diff = app.params.changed_from_default()
            app.say("  ".join(f"{p.name}={p.value:g} (default {p.default:g})" for p in diff[:8])
                    or "all parameters at their defaults (or defaults unknown)")  # fmt: skip
        elif isinstance(a, c.ParamUndo):
            with self.link.lock:
                reqs, reason = app.params.undo(self.link.clock())
            if reason:
                app.say(reason, ok=False)
            else:
                self.send_param_requests(reqs)
                app.param_echoes.want(app.params.last_change())
                app.say("undo sent")
        elif isinstance(a, c.Push):
            self.link.command(CMD_SIM_PUSH, 0.0, a.force_n, 0.0, a.duration_s, a.roll_nm, 0, 0,
                              label="push", detail=push_detail(a))  # fmt: skip
        elif isinstance(a, c.Wind):
            self.link.command(CMD_SIM_WIND, a.speed_mps, a.dir_deg, a.gust_mps, label="wind",
                              detail=wind_detail(a))  # fmt: skip
        elif isinstance(a, SimFault):
            cmd, params = a.command()
            self.link.command(cmd, *params, label=f"sim {a.what}", detail=a.detail())
        elif isinstance(a, c.Takeoff):
            alt = a.alt_m if a.alt_m is not None else 2.0
            self.link.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan,
                              math.nan, alt, label="takeoff")  # fmt: skip
        elif isinstance(a, c.Land):
            self.link.command(mavlink.MAV_CMD_NAV_LAND, label="land")
        elif isinstance(a, c.Rtl):
            self.link.command(mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, label="rtl")
        elif isinstance(a, c.Sticks):
            if a.state == "on":
                app.sticks.activate()  # at idle throttle
                app.say("sticks active: arrows roll/pitch, a/d yaw, w/s throttle, x release")
            else:
                app.action_release_sticks()
        elif isinstance(a, c.Throttle):
            app.sticks.set_throttle(a.pct / 100.0, self.link.clock())
        elif isinstance(a, c.Rate):
            self._rate(a.message, a.hz)
        elif isinstance(a, c.Vehicle):
            self.pick_vehicle(a.sysid)
        elif isinstance(a, c.Link):
            status = self.link.status
            shown = f"link {self.link.url}" + ("" if status == self.link.url else f": {status}")
            app.say(shown + (" (reconnect with quadpilot gcs --connect URL)" if a.url else ""))
        elif isinstance(a, c.Tune):
            app.action_tuning()  # opens it unless it is showing
            app.call_after_refresh(lambda: app.screen.set_axis(a.axis))  # type: ignore[attr-defined]
        elif isinstance(a, c.Step):
            step = getattr(app.screen, "start_step", None)
            if step is None:
                app.say("step tests run on the tuning screen (t)", ok=False)
            else:
                step(a.size_deg)
        elif isinstance(a, c.ShowLog):
            app.say(app.logs_note)
        elif isinstance(a, c.Help):
            app.say(c.HELP.get(a.verb or "", "verbs: " + " ".join(c.VERBS)))
        elif isinstance(a, c.Quit):
            app.stick_control.quit()  # armed in the air: asks first

    def _rate(self, name: str, hz: float) -> None:
        msgid = getattr(mavlink, f"MAVLINK_MSG_ID_{name}", None)
        if msgid is None:
            self.app.say(f"unknown message {name}", ok=False)
            return
        interval = 1e6 / hz if hz > 0 else -1
        self.link.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msgid, interval,
                          label=f"rate {name} {hz:g} Hz")  # fmt: skip


def push_detail(a: c.Push) -> str:
    """What a ``push`` asked the sim for (its result line echoes it)."""
    return f"roll torque {a.roll_nm:g} N·m, force {a.force_n:g} N east, for {a.duration_s:g} s"


def wind_detail(a: c.Wind) -> str:
    return f"{a.speed_mps:g} m/s from {a.dir_deg:g}°, gusts {a.gust_mps:g} m/s"
