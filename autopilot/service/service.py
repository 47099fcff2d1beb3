"""``quadpilot autopilot``: the vehicle process — the flight core behind its MAVLink links.

The loop is thin: wait on the sockets; the newest ``HIL_SENSOR`` steps
:class:`~autopilot.vehicle.Vehicle` and is answered at once with ``HIL_ACTUATOR_CONTROLS``; then
telemetry due on the vehicle clock (the sim's ``time_usec``), ground requests within their
budgets (:mod:`autopilot.service.ground_loop`, docs/architecture.md §2 "Loop order and
budgets"), and a few queued PARAM_VALUEs. With the sim silent for
``SIM_TIMEOUT_S`` of wall time the vehicle clock stops: a STATUSTEXT says so (and, with the gap's
duration, when it resumes: :mod:`autopilot.service.sim_link`), the heartbeat and
SYS_STATUS (sensor health cleared) go on at 1 Hz of wall time, ground links stay served.
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import math
import select
import signal
import sys
import time
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from autopilot.params import make_registry
from autopilot.service import scheduler as sch
from autopilot.service import telemetry as tm
from autopilot.service.authority import Authority
from autopilot.service.command_server import CommandServer
from autopilot.service.ground import GroundHandler
from autopilot.service.ground_loop import GROUND_SLICE_S, IDLE_SLICE_S, GroundLoop
from autopilot.service.links import Endpoint
from autopilot.service.missions import open_missions
from autopilot.service.param_server import ParamServer
from autopilot.service.param_store import ParamStore
from autopilot.service.pilot import PilotMapper
from autopilot.service.signing import VehicleSigning
from autopilot.service.sim_intake import poll_newest
from autopilot.service.sim_link import SIM_TIMEOUT_S, SimLinkTexts
from autopilot.service.sim_peer import FOREIGN, NEW_SIM_AFTER_S, NEW_WORLD, SimPeer
from autopilot.types import SEVERITY_CRITICAL, SEVERITY_WARNING
from autopilot.vehicle import Vehicle
from protocol.fastframe import (
    HIL_ACTUATOR_CONTROLS,
    Framer,
    LoneFrameDecoder,
    decode_hil_sensor,
    is_frame_of,
)
from protocol.hil import (
    ACTUATOR_FLAG_LOCKSTEP,
    MODE_FLAG_SAFETY_ARMED,
    SIM_BATTERY_ID,
    SensorFrame,
    hil_gps_to_gps_fix,
    hil_sensor_to_sensor_frame,
    motor_commands_from_pwm,
)
from protocol.link import ArgumentParser, lockstep_spin_s, url_arg
from protocol.paths import default_state_dir
from protocol.signing import KeyStore, key_from_flags

DEFAULT_SIM = "udpin:127.0.0.1:4560"
DEFAULT_OUTS = ("udpout:127.0.0.1:14550", "udpout:127.0.0.1:14540")
HIL_STATE_QUATERNION_ID = mavlink.MAVLINK_MSG_ID_HIL_STATE_QUATERNION
WALL_HEARTBEAT_S = 1.0
PARAM_BUDGET = 8  # PARAM_VALUEs per loop iteration
SPIN_S = lockstep_spin_s()  # see Service.run


class Service:
    """One vehicle: the core, its sim link and its ground links."""

    def __init__(
        self, sim_url: str, outs: list[str], sysid: int, state_dir: Path, preset: str = "tuned",
        log=None, signing_key: bytes | None = None, new_sim_after_s: float = NEW_SIM_AFTER_S,
    ) -> None:  # fmt: skip
        self.sysid = sysid
        self.log = log or (lambda text: None)
        self.parm_path = Path(state_dir) / f"params-{sysid}.parm"
        reg = make_registry(preset)
        self.param_store = ParamStore(self.parm_path, reg)  # echoes held until on disk
        self.boot_messages = [(SEVERITY_WARNING, f"Params: {e}") for e in self.param_store.open()]
        self.vehicle = Vehicle(reg)
        self.pilot = PilotMapper()
        self.simstate = tm.SimState()
        self.scheduler = sch.Scheduler()
        self.params = ParamServer(  # MOT_THST_HOVER reads live: the learned hover throttle
            reg, self.param_store.record,
            live={"MOT_THST_HOVER": lambda: self.vehicle.alt.hover_throttle},
        )  # fmt: skip
        self.missions = open_missions(state_dir, sysid, self.vehicle, self.boot_messages)
        self._auto = auto = self.vehicle.auto  # MISSION_CURRENT goes out on every change
        self.scheduler.watch(sch.MISSION_CURRENT, lambda: auto.current * 64 + auto.state * 2
                             + auto.active)  # fmt: skip
        self.commands = CommandServer(
            self.vehicle, self.scheduler, self.build, self.sim_attached, self.relay_to_sim
        )
        self.sim = Endpoint(sim_url, sysid, 1)
        self._frame_actuator = Framer(self.sim.mav, HIL_ACTUATOR_CONTROLS).frame
        decoders = [
            LoneFrameDecoder(c)
            for c in (
                mavlink.MAVLink_hil_rc_inputs_raw_message,
                mavlink.MAVLink_hil_gps_message,
                mavlink.MAVLink_battery_status_message,
            )
        ]
        self._sim_decoders = {d.msg_id: d for d in decoders}
        self.ground = [Endpoint(u, sysid, 1) for u in outs]
        self.authority = Authority(self.vehicle, self.statustext)
        self.signing = VehicleSigning(KeyStore(state_dir, sysid), self.ground, signing_key)
        self.handler = GroundHandler(self)
        # Ground work comes after the sample, within budgets (docs/architecture.md §2, "Loop
        # order and budgets"); a few messages that arrived before a sample are served just
        # before it is stepped, so a lockstep scripted pilot's RC override lands on that step.
        self.ground_loop = GroundLoop(self)
        self.skipped_samples = 0  # older samples passed over for a newer one (never stepped)
        self._sim_ready = select.poll()
        if self.sim.udp is not None:
            self._sim_ready.register(self.sim.udp.fileno(), select.POLLIN)
        self._sample_waiting = functools.partial(self._sim_ready.poll, 0)
        self.sim_addr: object = None
        self.peer = SimPeer(new_sim_after_s)  # which sim is served: its address and clock
        self.last_sensor_wall = -math.inf  # time.monotonic() of the last sample
        self.sim_texts = SimLinkTexts()  # "Sim link lost" / "back", as a pair
        self._step_gap_s = math.inf  # wall time between the last two samples
        self.last_t_us = -1
        self._last_answer = b""  # the HIL_ACTUATOR_CONTROLS datagram for sample last_t_us
        self.resent_samples = 0  # samples the sim sent again, answered without a step
        self.battery_v = math.nan
        self.battery_a = math.nan
        self._next_wall_hb = 0.0
        self._chunk_id = 0
        self.steps = 0
        self.running = True

    # ------------------------------------------------------------------ parameter file
    def send_param_echoes(self, now: float) -> None:
        """The PARAM_SET echoes whose values are now on disk (:mod:`.param_store`)."""
        released, error = self.param_store.poll(now)
        if error:
            self.statustext(SEVERITY_WARNING, error)
        for (link, addr), msg in released:
            link.send(msg, addr)

    # ------------------------------------------------------------------ helpers
    def build(self, msgid: int) -> object | None:
        if msgid == sch.MISSION_CURRENT:
            return self.missions.current_message()
        return tm.build(msgid, self.vehicle, self.pilot, self.simstate, self.sysid)

    def sim_attached(self) -> bool:
        return time.monotonic() - self.last_sensor_wall <= SIM_TIMEOUT_S

    def relay_to_sim(self, command: int, params: list[float]) -> None:
        msg = mavlink.MAVLink_command_long_message(0, 0, command, 0, *params[:7])
        self.sim.send(msg, self.sim_addr)

    def broadcast(self, msg: object) -> None:
        """To every ground link, packed once: the other links get the same frame with their
        own sequence number (and CRC) patched in; signed, each link packs (and signs) its own."""
        links = self.ground
        if len(links) == 1 or self.signing.on:
            for link in links:
                link.send(msg)
            return
        first = links[0]
        buf = first.pack(msg)
        if buf is None:
            return
        first.send_bytes(buf)
        for link in links[1:]:
            link.send_bytes(link.reframe(buf, msg.crc_extra))  # type: ignore[attr-defined]

    def statustext(self, severity: int, text: str) -> None:
        self._chunk_id = self._chunk_id % 65535 + 1
        for m in tm.statustext(severity, text, self._chunk_id):
            self.broadcast(m)
        self.log(f"[{severity}] {text}")

    def flush_events(self) -> None:
        for ev in self.vehicle.pop_events():
            self.statustext(ev.severity, ev.text)

    # ------------------------------------------------------------------ sim link
    @property
    def foreign_sim_datagrams(self) -> int:
        """Sim-link samples and messages from another address than the served sim's."""
        return self.peer.foreign

    def accept_sim_peer(self, addr: object) -> bool:
        """A sim-link message without a clock (GPS, battery, receiver): the served sim's only."""
        return self.peer.accepts(addr)

    def accept_sim_sample(self, frame: SensorFrame, addr: object) -> bool:
        """The sim link serves one sim, known by its address and its clock
        (:mod:`autopilot.service.sim_peer`): a sample from anyone else is never stepped on nor
        answered; a restarted sim (a new world) is, once the vehicle has forgotten the old one."""
        t_us = int(frame.time_us)
        verdict = self.peer.judge(addr, t_us, frame.pressure_alt_m, self.last_sensor_wall)
        if verdict == FOREIGN:
            return False
        self.sim_addr = addr
        if verdict == NEW_WORLD:
            self.reset_world(t_us)
        return True

    def reset_world(self, t_us: int) -> None:
        """A new sim (a new world, first sample at ``t_us``): disarm, forget the estimate."""
        armed = self.vehicle.armed
        self.vehicle.reset_world("sim restarted (new world)")
        self._last_answer = b""  # that answer was to the old world
        self.pilot.restamp(t_us)
        self.simstate.gps = None
        self.statustext(SEVERITY_CRITICAL, "Sim restarted (new world): "
                        + ("disarmed, " if armed else "") + "estimate reset")  # fmt: skip

    def on_sim_message(self, msg: object, addr: object) -> None:
        t = msg.get_type()  # type: ignore[attr-defined]
        if t == "HIL_SENSOR":
            self.on_hil_sensor(msg, addr)
            return
        if not self.accept_sim_peer(addr):
            return
        if t == "BATTERY_STATUS":
            if msg.id == SIM_BATTERY_ID:  # type: ignore[attr-defined]
                mv = msg.voltages[0]  # type: ignore[attr-defined]
                ca = msg.current_battery  # type: ignore[attr-defined]
                self.battery_v = mv / 1000.0 if 0 < mv < 65535 else math.nan
                self.battery_a = ca / 100.0 if ca >= 0 else math.nan
                self.simstate.battery_current_a = self.battery_a
                self.simstate.battery_remaining_pct = msg.battery_remaining  # type: ignore[attr-defined]
        elif t == "HIL_RC_INPUTS_RAW":  # the vehicle's receiver (in SITL: the sim's transmitter)
            m = msg
            chans = [m.chan1_raw, m.chan2_raw, m.chan3_raw, m.chan4_raw, m.chan5_raw]  # type: ignore[attr-defined]
            self.pilot.receiver(chans, m.rssi, max(self.last_t_us, 0))  # type: ignore[attr-defined]
        elif t == "HIL_GPS":  # stamped on the vehicle clock: its arrival (a GPS may send UTC)
            fix = hil_gps_to_gps_fix(msg, max(self.last_t_us, 0))
            self.simstate.gps = fix
            self.vehicle.feed_gps(fix)

    def fast_sensor(self, data: bytes, addr: object, step: bool = True) -> bool:
        """The hot path: a datagram that starts with a HIL_SENSOR, decoded without pymavlink.
        The truth the sim appends to it is skipped unparsed; anything else after it goes
        through pymavlink. ``step`` False: a newer sample is waiting, this one is not stepped
        on (:mod:`autopilot.service.sim_intake`)."""
        frame = decode_hil_sensor(data, self.battery_v, self.battery_a)
        if frame is None:
            # The sim's other messages (RC 50 Hz, GPS and battery 10 Hz), one a datagram.
            dec = self._sim_decoders.get(data[7]) if len(data) > 12 else None
            msg = dec.decode_message(data) if dec is not None else None
            if msg is None:
                return False
            self.on_sim_message(msg, addr)
            return True
        if step and self.accept_sim_sample(frame, addr):
            self.on_sensor_frame(frame)
        end = 12 + data[1]
        n = len(data)
        while end < n:  # the frames after the sample, one by one
            size = 12 + data[end + 1] if end + 1 < n else n - end
            part = data[end : end + size]
            end += size
            if is_frame_of(part, HIL_STATE_QUATERNION_ID):
                continue  # the truth: for logs and tests, never read here
            dec = self._sim_decoders.get(part[7]) if size > 12 else None
            msg = dec.decode_message(part) if dec is not None else None
            if msg is not None:
                self.on_sim_message(msg, addr)
            else:  # anything else (or a bad frame): pymavlink parses (and counts) the rest
                for m in self.sim.parse_datagram(data[end - size :]):
                    self.on_sim_message(m, addr)
                break
        return True

    def on_hil_sensor(self, msg: object, addr: object) -> None:
        frame = hil_sensor_to_sensor_frame(msg, self.battery_v, self.battery_a)
        if self.accept_sim_sample(frame, addr):
            self.on_sensor_frame(frame)

    def on_sensor_frame(self, frame: SensorFrame) -> None:
        """Step the core on one sample and answer the sim at once, then telemetry."""
        self.ground_loop.prestep()
        t_us = int(frame.time_us)
        now = time.monotonic()
        self._step_gap_s = gap = now - self.last_sensor_wall
        self.last_sensor_wall = now
        if gap > SIM_TIMEOUT_S:  # was not attached (sim_attached(), one clock read per step)
            self.simstate.attached = True
            self.scheduler.resync(t_us)
            if self.steps:  # after a gap, not at the first sample
                for severity, text in self.sim_texts.back(gap):
                    self.statustext(severity, text)
        if t_us == self.last_t_us and self._last_answer:
            # The sim resent a sample whose answer it missed (lost, or later than its resend
            # timer): answer it again, do not step twice on one sample (one clock, the sim's).
            self.resent_samples += 1
            self.sim.send_bytes(self._last_answer, self.sim_addr)
            return
        if t_us < self.last_t_us:  # the sim restarted (Scheduler.due resyncs on a step back)
            self.pilot.restamp(t_us)
        self.last_t_us = t_us
        self.pilot.update(t_us)  # an override may have lapsed: the receiver again
        out = self.vehicle.step(frame, self.pilot.input, t_us)
        self.steps += 1
        self._last_answer = answer = self._frame_actuator(
            t_us,
            ACTUATOR_FLAG_LOCKSTEP,
            *motor_commands_from_pwm(out.motor_pwm_us),
            MODE_FLAG_SAFETY_ARMED if out.armed else 0,
        )
        self.sim.send_bytes(answer, self.sim_addr)
        if self.vehicle.events:
            self.flush_events()
        if self._auto.reached:
            for seq in self._auto.reached:
                self.broadcast(mavlink.MAVLink_mission_item_reached_message(seq))
            self._auto.reached.clear()
        for msgid in self.scheduler.due(t_us):
            m = self.build(msgid)
            if m is not None:
                self.broadcast(m)

    def check_sim_timeout(self, now: float) -> None:
        if self.simstate.attached and now - self.last_sensor_wall > SIM_TIMEOUT_S:
            self.simstate.attached = False
            for severity, text in self.sim_texts.lost():
                self.statustext(severity, text)
            self._next_wall_hb = now
        if not self.simstate.attached and now >= self._next_wall_hb:
            self._next_wall_hb = now + WALL_HEARTBEAT_S
            self.broadcast(tm.heartbeat(self.vehicle))
            self.broadcast(tm.sys_status(self.vehicle, self.pilot, self.simstate))

    # ------------------------------------------------------------------ loop
    def serve_ground(self) -> None:
        """One slice of ground work; it ends early when a sample is waiting (the sample first)."""
        slice_s = GROUND_SLICE_S if self.simstate.attached else IDLE_SLICE_S
        self.ground_loop.serve(self._sample_waiting, slice_s)

    def poll_sim(self) -> None:
        """Every datagram the sim link holds; the newest sample is stepped on."""
        if self.sim.udp is None:
            for msg, addr in self.sim.poll(self.fast_sensor):
                self.on_sim_message(msg, addr)
            return
        self.skipped_samples += poll_newest(
            self.sim, self.fast_sensor, self.on_sim_message, self.peer.is_peer
        )

    def run(self, duration_s: float = math.inf) -> None:
        for sev, text in self.boot_messages:
            self.statustext(sev, text)
        fds = {}
        for link in [self.sim, *self.ground]:
            fd = link.fileno()
            if fd is not None:
                fds[fd] = link
        all_udp = all(link.udp is not None for link in [self.sim, *self.ground])
        ground = self.ground_loop
        end = time.monotonic() + duration_s
        sim_ready = self._sim_ready
        clock = time.perf_counter
        fd_list = [*fds, self.param_store.wake_r]  # the param writer wakes the loop
        sim_fds = [fd for fd, link in fds.items() if link is self.sim]
        capped = False  # the downloads under way all wait for their senders' caps
        while self.running:
            timeout = 0.0005 if self.params.pending() else (0.05 if all_udp else 0.005)
            if capped:
                timeout = 0.005
            if ground.budget.waiting():  # queued beyond the senders' rates: soon
                timeout = 0.002
            if SPIN_S > 0.0 and self._step_gap_s < SPIN_S:
                # Lockstep as fast as it goes: the next sample comes within tens of µs, so poll
                # for it without sleeping (waking a sleeping process costs as long again), then
                # block. Paced runs (samples ms apart) never spin.
                spin_end = clock() + SPIN_S
                while not (ready := sim_ready.poll(0)) and clock() < spin_end:
                    pass
            else:
                ready = []
            waits = fd_list
            if ground.flooded:  # a flood is read in batches, not a wake-up a datagram
                left = ground.next_pass_s - time.monotonic()
                if left > 0.0:
                    waits, timeout = sim_fds, min(timeout, left)
            if not ready:
                try:
                    select.select(waits, [], [], timeout)
                except (OSError, ValueError):
                    time.sleep(timeout)
            self.poll_sim()  # the sample first, then ground work within its budget
            if not all_udp or ground.pending():
                self.serve_ground()
            if not self.simstate.attached:  # no steps: announce a mode change by command now
                for msgid in self.scheduler.changed():
                    m = self.build(msgid)
                    if m is not None:
                        self.broadcast(m)
            if self.params.queues:
                pumped = self.params.pump(PARAM_BUDGET, ground.param_pump_allow())
                for (link, addr), msg in pumped:
                    link.send(msg, addr)
                capped = not pumped
            else:
                capped = False
            now = time.monotonic()
            for (link, addr), msg in self.missions.tick(now):  # one clock read for both
                link.send(msg, addr)
            self.check_sim_timeout(now)
            if self.param_store.busy() or self.param_store.journal_lines:
                self.send_param_echoes(now)
            for severity, text in self.signing.tick(now):
                self.statustext(severity, text)
            if now >= end:
                break

    def close(self) -> None:
        for (link, addr), msg in self.param_store.close():
            link.send(msg, addr)
        with contextlib.suppress(OSError):
            self.signing.close()
        for link in [self.sim, *self.ground]:
            link.close()


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``autopilot`` subcommand to a ``quadpilot`` argument parser."""
    p = subparsers.add_parser(
        "autopilot",
        help="run the vehicle: the flight core behind its MAVLink links",
        description="The vehicle process. Binds the sim link, steps the flight core once per "
        "HIL_SENSOR on the sim's clock, and serves any MAVLink GCS or script on the ground "
        "links (ArduCopter dialect: heartbeat, telemetry, commands, parameters, RC override).",
    )
    configure_parser(p)
    return p


def configure_parser(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--sim", default=DEFAULT_SIM, metavar="URL", type=url_arg,
        help=f"sim link connection string (default {DEFAULT_SIM})",
    )  # fmt: skip
    p.add_argument(
        "--out", action="append", metavar="URL", type=url_arg,
        help="ground endpoint, repeatable, any pymavlink connection string (default "
        + " and ".join(DEFAULT_OUTS) + ")",
    )  # fmt: skip
    p.add_argument("--sysid", type=int, default=1, help="MAVLink system id (default 1)")
    p.add_argument(
        "--state-dir", type=Path, default=None, metavar="DIR",
        help="where params-<sysid>.parm lives (default $XDG_DATA_HOME/quadpilot or "
        "~/.local/share/quadpilot)",
    )  # fmt: skip
    p.add_argument(
        "--preset", default="tuned", choices=["tuned", "paper-table6"],
        help="gain preset applied before the saved parameters (default tuned)",
    )  # fmt: skip
    key = p.add_mutually_exclusive_group()
    key.add_argument(
        "--signing-passphrase", metavar="TEXT",
        help="MAVLink 2 signing with the key SHA-256(TEXT), as MAVProxy's `signing setup TEXT`; "
        "stored in the state dir (README \"Signing\")",
    )  # fmt: skip
    key.add_argument(
        "--signing-key", type=Path, metavar="FILE",
        help="MAVLink 2 signing with the key in FILE (32 bytes, or 64 hex digits); stored",
    )  # fmt: skip
    p.add_argument(
        "--new-sim-after", type=float, default=NEW_SIM_AFTER_S, metavar="S",
        help="a sim other than the one attached (a new world: its clock or altitude does not "
        "continue) is served only after the attached one has been silent this long, wall "
        f"time; the vehicle is then disarmed and its estimate reset (default {NEW_SIM_AFTER_S:g})",
    )  # fmt: skip
    p.add_argument("-v", "--verbose", action="store_true", help="print STATUSTEXTs and stats")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the ``autopilot`` subcommand until interrupted; returns the exit status."""
    if not 1 <= args.sysid <= 255:
        print("quadpilot autopilot: --sysid must be 1..255", file=sys.stderr)
        return 2
    if not SIM_TIMEOUT_S <= args.new_sim_after < math.inf:
        print(f"quadpilot autopilot: --new-sim-after must be >= {SIM_TIMEOUT_S:g} s (the sim "
              "link timeout)", file=sys.stderr)  # fmt: skip
        return 2
    state_dir = args.state_dir if args.state_dir is not None else default_state_dir()
    log = (lambda text: print(text, file=sys.stderr, flush=True)) if args.verbose else None
    try:
        key = key_from_flags(args.signing_passphrase, args.signing_key)
        svc = Service(args.sim, list(args.out or DEFAULT_OUTS), args.sysid, state_dir,
                      args.preset, log, key, args.new_sim_after)  # fmt: skip
    except (OSError, ValueError) as exc:
        print(f"quadpilot autopilot: {exc}", file=sys.stderr)
        return 2

    def _stop(signum: int, frame: object) -> None:
        svc.running = False

    with contextlib.suppress(ValueError):  # ValueError: not the main thread
        signal.signal(signal.SIGTERM, _stop)
    try:
        svc.run()
    except KeyboardInterrupt:
        pass
    finally:
        if args.verbose:
            for link in [svc.sim, *svc.ground]:
                print(f"{link.url}: {link.stats}", file=sys.stderr)
            peer = svc.peer
            print(f"sim link: foreign_sim_datagrams={svc.foreign_sim_datagrams} discontinuous="
                  f"{peer.discontinuous} new_worlds={peer.new_worlds}", file=sys.stderr)  # fmt: skip
            print(f"pilot input ignored (not SYSID_MYGCS): {svc.authority.sticks_ignored}",
                  file=sys.stderr)  # fmt: skip
            print(f"sim samples passed over for a newer one: {svc.skipped_samples}",
                  file=sys.stderr)  # fmt: skip
            print(svc.ground_loop.counters.line(), file=sys.stderr)
        svc.close()
    return 0


def main(argv: list[str] | None = None) -> int:
    p = ArgumentParser(
        prog="python -m autopilot.service",
        description="The quadpilot vehicle process (as `quadpilot autopilot`).",
    )
    configure_parser(p)
    return run(p.parse_args(argv))
