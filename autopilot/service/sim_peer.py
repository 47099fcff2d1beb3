"""Which simulator the vehicle serves: the sim link as a peer it trusts (docs/architecture.md §2).

Once attached, a sim is known by its address and by the continuity of its clock: its next
sample comes from the same address with a ``time_usec`` at or after the last one (the same ``t``
again is a resend; lockstep advances one period; a free-running sim that went on while the
vehicle was held up jumps forward, in the same world). After a silence, only that peer is served
again — however long it was away (a SIGSTOPped sim resumes the flight where it stopped).

Anything else is *not the peer*: a sample from another address, or one from the peer's address
whose clock ran back. It is never served (not stepped on, not answered) and is counted, except
in one case: once the peer has been silent for ``new_sim_after_s`` (:data:`NEW_SIM_AFTER_S`, the
``--new-sim-after`` flag), a sample that shows a *new world* — its clock back or more than
:data:`MAX_STEP_US` ahead of the last served one, or its barometric altitude more than
:data:`WORLD_JUMP_M` away — is a restarted sim: it is served, and the vehicle is disarmed and its
estimate reset first (:meth:`autopilot.vehicle.Vehicle.reset_world`), because the vehicle it was
flying is gone and the new one stands where the new world put it. A sample that continues the
old world from another address is never a new sim, however long the peer has been silent: that
is what a spoofer imitating the sim would send.

Why 5 s: ten times the "Sim link lost" threshold (``SIM_TIMEOUT_S``, 0.5 s), well past any
stall of a loaded machine's lockstep (a sim resends a missed sample after 0.5 s), so a spoofer
cannot take the link in a hiccup of the real sim; and still shorter than a person notices when
restarting a sim by hand (a new ``quadpilot sim`` takes about a second to start and resends its
first sample every 0.1 s until answered).

The other messages of the sim link (GPS, battery, receiver, acknowledgements) carry no clock:
they are taken from the peer's address only, and not while its samples are refused.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

NEW_SIM_AFTER_S = 5.0
MAX_STEP_US = 100_000  # one period at the slowest control rate (10 Hz): more is a jump
WORLD_JUMP_M = 1.0  # baro altitude: the vehicle cannot move this far between two samples

SERVE = 0  # the peer's sample (or the first sim's): step on it
FOREIGN = 1  # not the peer: ignored and counted
NEW_WORLD = 2  # a restarted sim: disarm, reset the estimate, then step on it


@dataclass
class SimPeer:
    """The sim the vehicle serves, and the judge of every sample that claims to be it."""

    new_sim_after_s: float = NEW_SIM_AFTER_S
    clock: Callable[[], float] = field(default=time.monotonic, repr=False)
    known: bool = False  # a sim has been served (the first one is taken as it comes)
    addr: object = None  # its address (None on a stream link: tcp, serial)
    t_us: int = -1  # the last served sample's time
    alt_m: float = math.nan  # and its baro altitude
    foreign: int = 0  # samples and messages from another address, not served
    discontinuous: int = 0  # samples from the peer's address whose clock ran back, not served
    new_worlds: int = 0  # restarted sims accepted
    _refusing: bool = False  # the peer's address sent a discontinuous sample last

    def judge(self, addr: object, t_us: int, alt_m: float, last_served_s: float) -> int:
        """SERVE, FOREIGN or NEW_WORLD for a sample from ``addr`` stamped ``t_us`` with baro
        altitude ``alt_m``; ``last_served_s``: ``clock()`` time the last sample was served."""
        if addr == self.addr and t_us >= self.t_us and self.known:  # the peer's next sample
            self.t_us = t_us
            self.alt_m = alt_m
            self._refusing = False
            return SERVE
        if not self.known:
            self._take(addr, t_us, alt_m)
            return SERVE
        if self.clock() - last_served_s >= self.new_sim_after_s and self.new_world(t_us, alt_m):
            self._take(addr, t_us, alt_m)
            self.new_worlds += 1
            return NEW_WORLD
        if addr == self.addr:
            self.discontinuous += 1
            self._refusing = True
        else:
            self.foreign += 1
        return FOREIGN

    def new_world(self, t_us: int, alt_m: float) -> bool:
        """A sample stamped ``t_us`` at ``alt_m`` does not continue the last served one."""
        dt_us = t_us - self.t_us
        if not 0 <= dt_us <= MAX_STEP_US:
            return True
        return abs(alt_m - self.alt_m) > WORLD_JUMP_M  # NaN (no altitude): no jump seen

    def is_peer(self, addr: object) -> bool:
        """Is ``addr`` the served sim's (any address while none is known)? Counts nothing."""
        return not self.known or (addr == self.addr and not self._refusing)

    def accepts(self, addr: object) -> bool:
        """Another message of the sim link (no clock in it) from ``addr``: the peer's only."""
        if addr == self.addr and not self._refusing:
            return True
        if self.known:
            self.foreign += 1
        return False

    def _take(self, addr: object, t_us: int, alt_m: float) -> None:
        self.known = True
        self.addr = addr
        self.t_us = t_us
        self.alt_m = alt_m
        self._refusing = False
