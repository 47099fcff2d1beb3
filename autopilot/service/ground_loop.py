"""The ground side of the vehicle's loop, kept behind the control loop (docs/architecture.md §2,
"Loop order and budgets"): the I/O around :class:`~autopilot.service.ground_budget.GroundBudget`.

* :meth:`GroundLoop.serve` — read what the UDP ground sockets hold into the senders' queues,
  then serve them round-robin within the senders' rates, for at most ``slice_s`` of wall time and
  never while a sensor sample is waiting (``sample_waiting()``: the sample goes first).
* :meth:`GroundLoop.prestep` — just before a step: at most ``PRESTEP_MAX`` messages just
  arrived (a lockstep pilot's RC override for this very step, as ``quadpilot scenario
  --transport udp`` sends it), within the same rates; nothing while a flood lasts or a backlog
  waits.
* :meth:`GroundLoop.admit` — the handler's gate, per message (pilot input from the GCS only is
  :mod:`autopilot.service.authority`'s): a PARAM_REQUEST_LIST from a sender whose
  download is under way does not restart it; PARAM_VALUE reads and protocol queries
  (REQUEST_MESSAGE, …) within the sender's answer caps.

Non-UDP ground links (``tcp:``, serial) are read as before: a byte stream has one sender.
"""

from __future__ import annotations

import select
import time
from collections.abc import Callable, Hashable
from typing import TYPE_CHECKING

from autopilot.service.command_server import CMD_CAPABILITIES, CMD_GET_INTERVAL, CMD_REQUEST_MESSAGE
from autopilot.service.ground_budget import GroundBudget
from autopilot.service.links import UDP_MAX
from autopilot.types import SEVERITY_WARNING

if TYPE_CHECKING:
    from autopilot.service.links import Endpoint
    from autopilot.service.service import Service

GROUND_SLICE_S = 0.0005  # ground work per loop pass while a sim is attached
IDLE_SLICE_S = 0.005  # … and without one (nothing to keep up with)
INTAKE_MAX = 512  # datagrams read per socket per pass (the kernel queues, then drops, the rest)
INTAKE_CHECK = 32  # … looking for a waiting sample every so many
PRESTEP_MAX = 4  # messages served just before a step
PRESTEP_INTAKE = 16
FLOOD_INTAKE = 16  # a pass that read this many datagrams (or left some queued) saw a flood:
FLOOD_PASS_S = 0.001  # … the loop then reads the ground this often, not at every datagram
QUERY_COMMANDS = frozenset({CMD_REQUEST_MESSAGE, CMD_CAPABILITIES, CMD_GET_INTERVAL})


class GroundLoop:
    """Reads and serves the ground links of ``svc`` under a :class:`GroundBudget`."""

    def __init__(self, svc: Service, wall: Callable[[], float] = time.monotonic) -> None:
        self.svc = svc
        self.wall = wall
        self._wall0_s = wall()
        self._t_us = -1
        self._vehicle_s = 0.0  # vehicle time seen, jumps of the sim left out
        self.flooded = False  # the last pass read a flood: read the next one FLOOD_PASS_S later
        self.next_pass_s = 0.0  # (wall time)
        self.budget = GroundBudget()
        self.counters = self.budget.counters
        self.udp = [link for link in svc.ground if link.udp is not None]
        self.streams = [link for link in svc.ground if link.udp is None]
        self._ready = select.poll()
        for link in self.udp:
            self._ready.register(link.udp.fileno(), select.POLLIN)  # type: ignore[union-attr]
        self._names: dict[Hashable, str] = {}

    def clock(self) -> float:
        """The budget's clock: the faster of wall time and the vehicle's (lockstep) clock, so
        a lockstep run faster than real time gets its pilot's messages through at its pace, and
        a vehicle without a sim still has its ground served. Never goes back."""
        t = self.svc.last_t_us
        dt_s = (t - self._t_us) * 1e-6
        self._t_us = t
        if 0.0 < dt_s < 1.0:  # a jump of the sim (a restart, the first sample) is not time
            self._vehicle_s += dt_s
        return max(self.wall() - self._wall0_s, self._vehicle_s)

    # ------------------------------------------------------------------ reading
    def intake(
        self, now: float, limit: int = INTAKE_MAX, sample_waiting: Callable[[], object] = bool
    ) -> int:
        """Move up to ``limit`` datagrams a socket from the kernel into the senders' queues,
        stopping (every ``INTAKE_CHECK`` datagrams) when a sensor sample is waiting."""
        put = self.budget.put
        n = 0
        for link in self.udp:
            recv = link.udp.recvfrom  # type: ignore[union-attr]
            for i in range(limit):
                try:
                    data, addr = recv(UDP_MAX)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:  # e.g. ICMP port unreachable reported on a udpout socket
                    break
                key = (link, addr)
                put(key, data, now, self._name(key, addr))
                n += 1
                if i % INTAKE_CHECK == INTAKE_CHECK - 1 and sample_waiting():
                    self.counters.slices_cut += 1
                    return n
        return n

    def _name(self, key: Hashable, addr: object) -> str:
        name = self._names.get(key)
        if name is None:
            if len(self._names) > 4 * self.budget.max_senders:
                self._names.clear()
            name = self._names[key] = (
                f"{addr[0]}:{addr[1]}" if isinstance(addr, tuple) else str(addr)
            )
        return name

    def pending(self) -> bool:
        """Anything on a ground socket or in a queue."""
        return bool(self._ready.poll(0)) or self.budget.waiting()

    # ------------------------------------------------------------------ serving
    def serve(self, sample_waiting: Callable[[], object], slice_s: float) -> None:
        """One pass of ground work: at most ``slice_s``, ending early for a sensor sample."""
        now, wall = self.clock(), self.wall()
        if self.udp:
            n = self.intake(now, INTAKE_MAX, sample_waiting)
            self._serve_queued(now, wall + slice_s, sample_waiting, 1 << 30)
            self.flooded = n >= FLOOD_INTAKE or self.budget.waiting()
            self.next_pass_s = wall + FLOOD_PASS_S
        handle = self.svc.handler.handle
        for link in self.streams:
            for msg, addr in link.poll():
                handle(link, msg, addr)
        for text in self.budget.pop_notices():
            self.svc.statustext(SEVERITY_WARNING, text)

    def prestep(self) -> None:
        """Before a step: what a lockstep pilot sent for it (bounded, see module). Nothing
        during a flood: a backlog served here would be served before every step."""
        if not self.udp or self.flooded or self.budget.backlog or not self._ready.poll(0):
            return
        now = self.clock()
        self.intake(now, PRESTEP_INTAKE)
        self._serve_queued(now, self.wall() + 1.0, bool, PRESTEP_MAX)

    def _serve_queued(
        self, now: float, end: float, sample_waiting: Callable[[], object], most: int
    ) -> None:
        take, handle, wall = self.budget.take, self.svc.handler.handle, self.wall
        for _ in range(most):
            item = take(now)
            if item is None:
                return
            key, data = item
            link, addr = key  # type: ignore[misc]
            for msg in link.parse_datagram(data):
                if link.is_server:
                    link.clients.add(addr)
                handle(link, msg, addr)
            if sample_waiting():
                self.counters.slices_cut += 1
                return
            if wall() >= end:
                self.counters.slices_cut += 1
                return

    # ------------------------------------------------------------------ the gate
    def admit(self, link: Endpoint, msg: object, addr: object, kind: str) -> bool:
        """May the handler act on ``msg`` (of type ``kind``) from ``addr`` on ``link``?"""
        key = (link, addr)
        if kind == "PARAM_REQUEST_LIST":
            if key in self.svc.params.queues:
                self.counters.param_list_repeats += 1
                return False
            return True
        if kind == "PARAM_REQUEST_READ":
            return self.budget.allow_param_value(key, self.clock())
        if kind in ("COMMAND_LONG", "COMMAND_INT") and msg.command in QUERY_COMMANDS:  # type: ignore[attr-defined]
            return self.budget.allow_query(key, self.clock())
        return True

    def param_pump_allow(self) -> Callable[[Hashable], bool]:
        """For :meth:`ParamServer.pump`: may ``key`` get one more streamed PARAM_VALUE now?"""
        now = self.clock()
        budget = self.budget
        return lambda key: budget.take_param_value(key, now)
