"""Ground work under a budget, so the control loop comes first (docs/architecture.md §2,
"Loop order and budgets"). Pure: the caller passes the time and does the I/O
(:mod:`autopilot.service.ground_loop`). Rates are per second of that time: the faster of wall
time and the vehicle's clock, so a lockstep pilot faster than real time is not throttled.

* Every ground datagram goes into its **sender's bounded queue** (``SENDER_QUEUE`` datagrams; a
  full queue drops its *oldest*, counted), a sender being a link and a source address.
* :meth:`GroundBudget.take` serves the queues **round-robin** while the sender has tokens: each
  sender may have ``SENDER_RATE_HZ`` messages a second served (bursts of ``SENDER_BURST``), so
  one flooder cannot starve another sender, and what it sends beyond its rate ages out of its
  queue. A sender whose queue overflowed is a flooder: ``FLOODER_RATE_HZ`` until its queue is
  empty again (no GCS keeps 256 messages waiting), so a flood costs the vehicle little. The loop gives ground work a **time slice per step** on top (``GROUND_SLICE_S``).
* **Answers to one sender are capped**: PARAM_VALUEs streamed or read (``PARAM_VALUES_PER_S``,
  bursts of ``PARAM_VALUES_BURST``: three downloads at once, then two a second), the answers to
  protocol queries — REQUEST_MESSAGE and friends — (``QUERIES_PER_S`` / ``QUERIES_BURST``);
  a PARAM_REQUEST_LIST from a sender whose download is under way does not restart it (the
  decision is the caller's, counted here).
* Everything is counted (:class:`GroundCounters`, the ``-v`` exit stats), and the first drop of
  a sender is reported once (:meth:`GroundBudget.pop_notices`: a STATUSTEXT).
"""

from __future__ import annotations

from collections import OrderedDict, deque
from collections.abc import Hashable
from dataclasses import dataclass, field, fields

SENDER_QUEUE = 256  # datagrams waiting per sender; a full queue drops its oldest
SENDER_RATE_HZ = 2000.0  # messages served per sender per second (a lockstep pilot: ~3 a step)
SENDER_BURST = 400.0
FLOODER_RATE_HZ = 200.0  # … once its queue overflowed, until it is empty again (a flooder)
FLOODER_BURST = 20.0
MAX_SENDERS = 64  # senders tracked at once; beyond it the one idle longest is forgotten
PARAM_VALUES_PER_S = 220.0  # PARAM_VALUEs to one sender (109 parameters: two downloads a second)
PARAM_VALUES_BURST = 330.0  # three downloads at once
QUERIES_PER_S = 1000.0  # REQUEST_MESSAGE-like answers to one sender (a lockstep pilot: 1 a step)
QUERIES_BURST = 200.0
NOTICE_EVERY_S = 10.0  # at most one "dropping" STATUSTEXT in this long


@dataclass
class Bucket:
    """A token bucket: ``rate`` tokens a second up to ``burst``."""

    rate: float
    burst: float
    tokens: float = -1.0  # full at the first use
    t: float = 0.0

    def take(self, now: float, n: float = 1.0) -> bool:
        if self.tokens < 0.0:
            self.tokens, self.t = self.burst, now
        elif now > self.t:
            self.tokens = min(self.burst, self.tokens + (now - self.t) * self.rate)
            self.t = now
        if self.tokens >= n:
            self.tokens -= n
            return True
        return False

    def available(self, now: float) -> bool:
        """A token could be taken now (nothing is taken)."""
        if self.tokens < 0.0:
            return True
        return self.tokens + max(0.0, now - self.t) * self.rate >= 1.0


@dataclass
class GroundCounters:
    """What the ground budget did (printed with ``-v`` at exit)."""

    queued: int = 0  # datagrams into the queues
    served: int = 0  # datagrams handed to the handler
    dropped_oldest: int = 0  # pushed out of a full queue
    senders_forgotten: int = 0  # queues dropped to make room for a new sender
    param_list_repeats: int = 0  # PARAM_REQUEST_LIST during that sender's download: ignored
    param_values_capped: int = 0  # PARAM_VALUEs held back (the sender's cap)
    queries_capped: int = 0  # REQUEST_MESSAGE & co. not answered (the sender's cap)
    slices_cut: int = 0  # ground slices ended early for a sample or the time budget

    def line(self) -> str:
        return "ground: " + " ".join(f"{f.name}={getattr(self, f.name)}" for f in fields(self))


@dataclass
class _Sender:
    queue: deque
    rate: Bucket
    slow: Bucket  # the rate while it floods
    params: Bucket
    queries: Bucket
    last_s: float = 0.0
    dropping: bool = False


@dataclass
class GroundBudget:
    """The per-sender queues, rate limits and answer caps (see module)."""

    queue_len: int = SENDER_QUEUE
    rate_hz: float = SENDER_RATE_HZ
    burst: float = SENDER_BURST
    max_senders: int = MAX_SENDERS
    flood_rate_hz: float = FLOODER_RATE_HZ
    flood_burst: float = FLOODER_BURST
    param_rate: float = PARAM_VALUES_PER_S
    param_burst: float = PARAM_VALUES_BURST
    query_rate: float = QUERIES_PER_S
    query_burst: float = QUERIES_BURST
    counters: GroundCounters = field(default_factory=GroundCounters)
    senders: OrderedDict = field(default_factory=OrderedDict)  # key → _Sender, RR order
    backlog: int = 0  # datagrams in the queues
    _notices: list[str] = field(default_factory=list)
    _next_notice_s: float = -1e18

    def _sender(self, key: Hashable, now: float) -> _Sender:
        s = self.senders.get(key)
        if s is None:
            if len(self.senders) >= self.max_senders:
                idle = min(self.senders, key=lambda k: self.senders[k].last_s)
                gone = len(self.senders.pop(idle).queue)
                self.counters.dropped_oldest += gone
                self.backlog -= gone
                self.counters.senders_forgotten += 1
            s = self.senders[key] = _Sender(
                deque(), Bucket(self.rate_hz, self.burst), Bucket(self.flood_rate_hz, self.flood_burst),
                Bucket(self.param_rate, self.param_burst), Bucket(self.query_rate, self.query_burst),
            )  # fmt: skip
        s.last_s = now
        return s

    def put(self, key: Hashable, item: object, now: float, who: str = "") -> None:
        """A datagram from ``key`` (``who`` names it in the notice)."""
        s = self._sender(key, now)
        q = s.queue
        if len(q) >= self.queue_len:
            q.popleft()
            self.backlog -= 1
            self.counters.dropped_oldest += 1
            if not s.dropping:
                s.dropping = True
                if now >= self._next_notice_s:
                    self._next_notice_s = now + NOTICE_EVERY_S
                    self._notices.append(
                        f"Ground flood from {who or key}: dropping its oldest messages"
                    )
        q.append(item)
        self.backlog += 1
        self.counters.queued += 1

    def waiting(self) -> bool:
        return self.backlog > 0

    def take(self, now: float) -> tuple[Hashable, object] | None:
        """The next datagram to serve, round-robin over the senders with tokens; None when
        none may be served now."""
        senders = self.senders
        for _ in range(len(senders)):
            key, s = next(iter(senders.items()))
            senders.move_to_end(key)  # the next call starts with the next sender
            if s.queue and (s.slow if s.dropping else s.rate).take(now):
                self.counters.served += 1
                self.backlog -= 1
                item = s.queue.popleft()
                if not s.queue:
                    s.dropping = False
                return key, item
        return None

    def allow_param_value(self, key: Hashable, now: float) -> bool:
        """One more PARAM_VALUE to ``key`` now? (counted when not)"""
        s = self._sender(key, now)
        if s.params.take(now):
            return True
        self.counters.param_values_capped += 1
        return False

    def take_param_value(self, key: Hashable, now: float) -> bool:
        """A streamed PARAM_VALUE (a download) to ``key`` now? Not counted when not: it waits."""
        return self._sender(key, now).params.take(now)

    def allow_query(self, key: Hashable, now: float) -> bool:
        """Answer one more protocol query (REQUEST_MESSAGE, …) from ``key``? (counted when not)"""
        if self._sender(key, now).queries.take(now):
            return True
        self.counters.queries_capped += 1
        return False

    def pop_notices(self) -> list[str]:
        out, self._notices = self._notices, []
        return out
