"""``quadpilot sim``: the simulator process, the time master of the sim link
(docs/architecture.md §1–§3).

Lockstep over MAVLink 2 / UDP (default ``udpout:127.0.0.1:4560``, the autopilot binds it):

1. send ``HIL_SENSOR`` for sim time ``t`` (``HIL_GPS`` and ``BATTERY_STATUS`` too every 0.1 s of
   sim time), then ``HIL_STATE_QUATERNION`` — the ground truth at ``t`` (logs and tests only),
   see :mod:`sim.publisher`;
2. wait for ``HIL_ACTUATOR_CONTROLS`` with the lockstep flag and ``time_usec >= t``;
3. hold its ``controls[0..3]`` for one control period (:meth:`sim.world.Simulation.step`),
   ``t += period``; repeat.

Every run is lockstep unless ``free_run`` is asked for: the physics never steps without the
answer to its sample, so the same seed gives the same flight, byte for byte, at any speed and
however busy the machine is (docs/architecture.md §2). Before the first answer the current
sample is resent every 0.1 s of wall time (the autopilot may start later), mid-run after 0.5 s
of silence.

* ``--speedup max``: as fast as the answers come.
* ``--speedup N``: paced to the wall clock too. Step ``k`` is published at ``k·period/N`` after
  the first answer and is due within ``period/N``. An answer later than that delays the wall
  clock, never the physics: it is counted (``late_steps``) with the worst delay
  (``max_lag_ms``). Falling more than one period behind re-anchors the schedule (no bursts).
  So ``--speedup 1`` is real time when the machine keeps up and the same flight when it cannot.
* ``--speedup N --free-run``: the real-time bench of a hardware rig: the sim never waits; an
  answer not in by the deadline is a late step that flies on the last command. Only here can
  the machine's load change a flight.

Disturbances on demand: ``COMMAND_LONG`` 31010 (push), 31011 (wind), 31012 (the pilot's
transmitter: sticks, mode switch, radio off), 31013 (GPS lost / back) and 31014 (a battery
fault: the pack reads low by p1 volts), see
:data:`protocol.hil.CMD_SIM_PUSH`, arrive on the sim link (the autopilot relays them from the
ground) and are applied before the next step and answered with ``COMMAND_ACK`` (``ACCEPTED``, or
``DENIED`` for NaN/out-of-range parameters: a push beyond 100 N, 10 N·m or 10 s, wind or gusts
beyond 40 m/s). Everything else received is ignored and counted.

Sim identity on the link: ``--sysid`` (default 1, the vehicle's) and component
:data:`SIM_COMPONENT_ID` = 51. The command line is :mod:`sim.server_cli`, the transports
:mod:`sim.transport`.

Speed: the per-step messages are framed and a lone ``HIL_ACTUATOR_CONTROLS`` datagram decoded by
:mod:`protocol.fastframe`; everything else goes through pymavlink's parser. The UDP socket is
read raw (:class:`sim.transport.UdpTransport`). Signing is not supported on the sim link. One
datagram per step: the sample, with the previous sample's truth after it (the truth is computed
while the autopilot steps; see :mod:`sim.publisher`). Waiting for an answer polls without
sleeping for the first 200 µs (``QUADPILOT_SPIN_US``), and so does the autopilot between
samples when they come faster than that: waking a sleeping process costs as much as the
loopback round trip. Measured on this 2-vCPU VM, sim and autopilot on a core each, lockstep
max, median of 5 runs each, A/B in one session: 400 Hz 27.0× → 41.3× with both
(truth in its own datagram, no spin: 27.6×); 1 kHz 11.2× → 17.8×. Both on one core is slower:
the per-process cost of a context switch (cold caches) outweighs the loopback round trip.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TextIO

from protocol import hil
from protocol.fastframe import ActuatorDecoder
from sim.publisher import Publisher
from sim.transmitter import Transmitter

SIM_COMPONENT_ID = 51
FIRST_RESEND_S = 0.1  # before the first answer: resend the sample every 0.1 s of wall time
STALL_RESEND_S = 0.5  # mid-run (lockstep max): resend after 0.5 s without an answer
PUSH_MAX_N = 100.0  # a push beyond these is refused (garbage, not a disturbance)
PUSH_MAX_NM = 10.0
PUSH_MAX_S = 10.0
WIND_MAX_MPS = 40.0
MAV_RESULT_ACCEPTED = 0
MAV_RESULT_DENIED = 2


@dataclass
class ServerStats:
    steps: int = 0
    late_steps: int = 0  # answers later than their wall-clock deadline (paced runs only)
    max_lag_s: float = 0.0  # paced lockstep: the worst delay of an answer past its deadline
    resends: int = 0
    stale_answers: int = 0  # actuator controls without lockstep flag or for an older sample
    ignored: int = 0  # other messages received
    commands: int = 0  # sim commands accepted
    denied: int = 0  # sim commands refused
    wall_s: float = 0.0


class SimServer:
    """Drives a :class:`sim.world.Simulation` in lockstep with an autopilot over a transport.

    ``transport`` has ``send(bytes)``, ``recv() -> bytes | None`` (non-blocking) and
    ``wait(timeout_s) -> bool``; ``mav`` is a pymavlink ``MAVLink`` (the link's ``.mav``) used
    to frame and parse. ``speedup`` None = as fast as the loop goes; N > 0 paces to the wall
    clock, still in lockstep unless ``free_run`` (then a late answer is not waited for: the
    last command is held). ``record`` is a text file for the truth CSV (or None). ``clock`` is
    the wall clock. ``transmitter``: the pilot's radio (None: the vehicle has no receiver).
    What goes out every step is :attr:`out` (a :class:`sim.publisher.Publisher`).
    """

    def __init__(
        self,
        sim: Any,
        transport: Any,
        mav: Any,
        *,
        speedup: float | None = None,
        free_run: bool = False,
        duration_s: float | None = None,
        record: TextIO | None = None,
        clock: Callable[[], float] = time.perf_counter,
        transmitter: Transmitter | None = None,
    ) -> None:
        self.sim = sim
        self.transport = transport
        self.mav = mav
        if free_run and speedup is None:
            raise ValueError("free run needs a speedup N to pace to (not max)")
        self.speedup = speedup
        self.free_run = free_run
        self.period_s = sim.control_period_s
        self.end_us = None if duration_s is None else round(duration_s * 1e6)
        self.clock = clock
        self.stats = ServerStats()
        self.stop_requested = False
        self.last_cmd = [0.0, 0.0, 0.0, 0.0]
        self.out = Publisher(sim, transport, mav, record, transmitter)
        self._actuator = ActuatorDecoder()

    # -- messages in -----------------------------------------------------------------------
    def _handle(self, data: bytes, t_us: int) -> bool:
        """Process one datagram; True if it holds the lockstep answer for sample ``t_us``."""
        a = self._actuator.decode(data) if self.mav.buf_len() == 0 else None
        if a is not None:
            return self._actuator_in(a[0], a[1], a[2], a[3], a[4], a[5], t_us)
        answered = False
        try:
            msgs = self.mav.parse_buffer(data) or ()
        except Exception:  # a malformed frame: pymavlink raises MAVError
            self.stats.ignored += 1
            return False
        for m in msgs:
            kind = m.get_type()
            if kind == "HIL_ACTUATOR_CONTROLS":
                c = m.controls
                answered |= self._actuator_in(m.time_usec, m.flags, c[0], c[1], c[2], c[3], t_us)
            elif kind == "COMMAND_LONG" and m.command in hil.SIM_COMMANDS:
                self._command(m)
            else:
                self.stats.ignored += 1
        return answered

    def _actuator_in(
        self, time_usec: int, flags: int, c0: float, c1: float, c2: float, c3: float, t_us: int
    ) -> bool:
        cmd = self.last_cmd
        cmd[0], cmd[1], cmd[2], cmd[3] = c0, c1, c2, c3
        if flags & hil.ACTUATOR_FLAG_LOCKSTEP and time_usec >= t_us:
            return True
        self.stats.stale_answers += 1
        return False

    def _command(self, m: Any) -> None:
        target = m.target_system
        if target not in (0, self.mav.srcSystem):
            self.stats.ignored += 1
            return
        p = (m.param1, m.param2, m.param3, m.param4, m.param5, m.param6, m.param7)
        ok = True
        try:
            if m.command == hil.CMD_SIM_PUSH:
                if not all(math.isfinite(v) for v in p) or not 0.0 <= p[3] <= PUSH_MAX_S:
                    raise ValueError("push needs finite params 1..7 and a duration 0..10 s")
                if max(map(abs, p[0:3])) > PUSH_MAX_N or max(map(abs, p[4:7])) > PUSH_MAX_NM:
                    raise ValueError("push force or torque out of range")
                self.sim.push(p[0:3], p[4:7], p[3])
            elif m.command == hil.CMD_SIM_RC:
                tx = self.out.transmitter
                if tx is None:
                    raise ValueError("no transmitter (--rc none)")
                if not (p[5] != p[5] or p[5] in (0.0, 1.0)):
                    raise ValueError("p6 is 1 (radio off) or 0 (on)")
                tx.set(list(p[:5]), off=p[5] == 1.0)
            elif m.command == hil.CMD_SIM_GPS:
                if p[0] not in (0.0, 1.0):
                    raise ValueError("p1 is 1 (GPS lost) or 0 (back)")
                self.sim.gps.set_lost(p[0] == 1.0)
            elif m.command == hil.CMD_SIM_BATTERY:
                if not 0.0 <= p[0] <= 100.0:  # NaN fails too
                    raise ValueError("p1 is the voltage drop, 0..100 V")
                self.sim.battery_fault(p[0])
            else:
                if not all(math.isfinite(v) for v in p[:3]):
                    raise ValueError("wind needs finite params 1..3")
                if not (0.0 <= p[0] <= WIND_MAX_MPS and 0.0 <= p[2] <= WIND_MAX_MPS):
                    raise ValueError("wind speed or gust out of range")
                self.sim.set_wind(p[0], p[1], p[2])
                self.out.wind = self.sim.environment.wind_ned_mps
        except ValueError:
            ok = False
        if ok:
            self.stats.commands += 1
        else:
            self.stats.denied += 1
        mav = self.mav
        ack = mav.command_ack_encode(
            m.command, MAV_RESULT_ACCEPTED if ok else MAV_RESULT_DENIED, 0, 0,
            m.get_srcSystem(), m.get_srcComponent(),
        )  # fmt: skip
        self.transport.send(ack.pack(mav))

    def _poll_until(self, t_us: int, deadline: float | None, resend_s: float) -> bool:
        """Wait for the answer to sample ``t_us`` until wall ``deadline`` (None: forever,
        resending the sample every ``resend_s`` of silence). True if answered."""
        tr, handle, clock = self.transport, self._handle, self.clock
        recv, wait = tr.recv, tr.wait
        quiet_since = clock()
        while True:
            data = recv()
            if data is not None:
                if handle(data, t_us):
                    return True
                continue
            if self.stop_requested:
                return False
            now = clock()
            if deadline is None:
                left = quiet_since + resend_s - now
                if left <= 0.0:
                    tr.send(self.out.sensor_bytes)
                    self.stats.resends += 1
                    quiet_since = now
                    left = resend_s
                wait(min(left, 0.1))  # bounded: stop requests are seen within 0.1 s
            else:
                left = deadline - now
                if left <= 0.0:
                    return False
                wait(min(left, 0.1))

    def _drain_until(self, deadline: float, t_us: int) -> None:
        """Paced mode: handle what arrives (commands, late answers) until wall ``deadline``."""
        tr, clock = self.transport, self.clock
        while not self.stop_requested:
            data = tr.recv()
            if data is not None:
                self._handle(data, t_us)
                continue
            left = deadline - clock()
            if left <= 0.0:
                return
            tr.wait(min(left, 0.1), spin=False)  # nothing is awaited: sleep

    # -- one step at a time (a driver that is its own sim: sim.scenarios.udp_loop) ----------
    def exchange(self, frame: hil.SensorFrame, timeout_s: float) -> bool:
        """Publish ``frame`` and wait for its lockstep answer (then in :attr:`last_cmd`),
        resending it every 0.1 s of silence; False after ``timeout_s`` of wall time."""
        self.out.publish(frame)
        deadline = self.clock() + timeout_s
        while True:
            left = deadline - self.clock()
            if left <= 0.0:
                return False
            if self._poll_until(frame.time_us, self.clock() + min(left, FIRST_RESEND_S), 0.0):
                self.stats.steps += 1
                return True
            self.transport.send(self.out.sensor_bytes)
            self.stats.resends += 1

    def drain(self) -> None:
        """Handle every datagram waiting now (sim commands relayed by the autopilot)."""
        t_us = self.sim.time_us
        while (data := self.transport.recv()) is not None:
            self._handle(data, t_us)

    def run(self) -> ServerStats:
        """Run until ``duration_s`` of sim time, or :attr:`stop_requested`."""
        sim, stats, clock = self.sim, self.stats, self.clock
        step, publish, poll_until = sim.step, self.out.publish, self._poll_until
        end_us, cmd = self.end_us, self.last_cmd
        frame = sim.sensors()
        publish(frame)
        # first answer: wait as long as it takes (resending every 0.1 s)
        t0 = clock()
        if not poll_until(frame.time_us, None, FIRST_RESEND_S):
            stats.wall_s = clock() - t0
            return stats
        t0 = clock()
        paced, free_run = self.speedup is not None, self.free_run
        period_wall = self.period_s / self.speedup if paced else 0.0
        slot = t0
        answered = True
        while True:
            if end_us is not None and sim.time_us >= end_us:
                break
            if not answered:
                stats.late_steps += 1
            frame = step(cmd)
            stats.steps += 1
            if self.stop_requested or (end_us is not None and frame.time_us >= end_us):
                publish(frame)  # the final state goes out (and into the record)
                self.out.flush()
                break
            if paced:
                slot += period_wall
                now = clock()
                if now > slot + period_wall:  # more than a period behind: re-anchor
                    slot = now
                elif now < slot:
                    self._drain_until(slot, frame.time_us)
                publish(frame)
                due = slot + period_wall
                if free_run:
                    answered = poll_until(frame.time_us, due, 0.0)
                else:  # lockstep: a late answer delays the wall clock, never the physics
                    poll_until(frame.time_us, None, STALL_RESEND_S)
                    lag = clock() - due
                    if lag > 0.0:
                        stats.late_steps += 1
                        if lag > stats.max_lag_s:
                            stats.max_lag_s = lag
            else:
                publish(frame)
                poll_until(frame.time_us, None, STALL_RESEND_S)
            if self.stop_requested:
                self.out.flush()
                break
        stats.wall_s = clock() - t0
        return stats

    def summary(self) -> str:
        st, t = self.stats, self.sim.time_us / 1e6
        rtf = t / st.wall_s if st.wall_s > 0 else 0.0
        return (
            f"sim: t={t:.3f} s steps={st.steps} late_steps={st.late_steps} "
            f"max_lag_ms={st.max_lag_s * 1e3:.3f} wall_s={st.wall_s:.3f} rtf={rtf:.1f}x "
            f"resends={st.resends} commands={st.commands} denied={st.denied} "
            f"ignored={st.ignored} stale={st.stale_answers}"
        )
