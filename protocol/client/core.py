"""What every part of the client stands on: the reader, the vehicle's id, bounded waits on its
telemetry, the refusal reasons and the command round trip (COMMAND_LONG / COMMAND_INT → one
COMMAND_ACK, docs/architecture.md §3; resent with ``confirmation`` + 1 when no ACK comes)."""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Sequence
from contextlib import AbstractContextManager
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from protocol.client.errors import ClientTimeout, CommandError, CommandTimeout, LinkLostError
from protocol.client.reader import Reader, Subscription
from protocol.client.telemetry import Telemetry, TelemetryState

ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
IN_PROGRESS = mavlink.MAV_RESULT_IN_PROGRESS
SEVERITY_WARNING = mavlink.MAV_SEVERITY_WARNING
REASON_WAIT_S = 0.5  # a refusal's STATUSTEXT may trail its answer (a PARAM_VALUE echo) this long
WAKE_S = 0.05  # a waiter re-checks its condition at least this often


class VehicleCore:
    """One vehicle (``sysid``, component 1) behind a :class:`~protocol.client.reader.Reader`."""

    def __init__(self, reader: Reader, heartbeat_timeout_s: float) -> None:
        self._reader = reader
        self.heartbeat_timeout_s = heartbeat_timeout_s
        self._mission_lock = threading.Lock()  # one mission transfer at a time

    # ---- identity and lifetime -----------------------------------------------------------
    @property
    def sysid(self) -> int:
        """The vehicle's MAVLink system id (0 before its first heartbeat)."""
        return self._reader.sysid or 0

    @property
    def target(self) -> tuple[int, int]:
        return (self.sysid, 1)

    def close(self) -> None:
        """Stop the reader thread and close the link."""
        self._reader.close()

    def __enter__(self) -> VehicleCore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def send(self, msg: Any) -> None:
        """Send one pymavlink message (thread-safe)."""
        self._reader.send(msg)

    def messages(self, match: Callable[[Any], bool]) -> AbstractContextManager[Subscription]:
        """Every message ``match`` accepts from now until the ``with`` block ends, queued in
        order (``.get(timeout_s)``): what a snapshot polled now and then would miss — e.g.
        each MISSION_CURRENT of a mission flown faster than real time."""
        return self._reader.subscribe(match)

    # ---- telemetry and waits -------------------------------------------------------------
    def _state(self) -> TelemetryState:
        st = self._reader.state
        if st is None:  # connect() waits for the first heartbeat, so only before that
            st = self._reader.state = TelemetryState(self.sysid)
        return st

    def telemetry(self) -> Telemetry:
        """A snapshot of what the vehicle last reported."""
        with self._reader.cond:
            return self._state().snapshot()

    def wait_until(
        self, predicate: Callable[[Telemetry], object], timeout_s: float,
        what: str = "the condition",
    ) -> Telemetry:  # fmt: skip
        """Wait (at most ``timeout_s`` of wall time) until ``predicate(snapshot)`` is true; the
        snapshot that made it true. Raises :class:`LinkLostError` when the heartbeat stops for
        ``heartbeat_timeout_s``, :class:`ClientTimeout` naming ``what`` at the deadline."""
        deadline = time.monotonic() + timeout_s
        cond = self._reader.cond
        while True:
            t = self.telemetry()
            if predicate(t):  # outside the lock: a slow predicate never holds up the reader
                return t
            age_s = t.heartbeat_age_s
            if math.isfinite(age_s) and age_s > self.heartbeat_timeout_s:
                raise LinkLostError(f"a heartbeat (while waiting for {what})",
                                    self.heartbeat_timeout_s)  # fmt: skip
            left = deadline - time.monotonic()
            if left <= 0:
                raise ClientTimeout(what, timeout_s)
            with cond:
                cond.wait(min(left, WAKE_S))

    def _text_mark(self) -> int:
        with self._reader.cond:
            return self._state().text_count

    def _reason(self, mark: int, wait_s: float = REASON_WAIT_S) -> str:
        """The STATUSTEXTs received since ``mark`` (waiting up to ``wait_s`` for a first one):
        the warnings among them if any, else all, joined with '; '."""
        deadline = time.monotonic() + wait_s
        cond = self._reader.cond
        with cond:
            st = self._state()
            while st.text_count <= mark and (left := deadline - time.monotonic()) > 0:
                cond.wait(left)
            texts = st.texts_since(mark)
        warnings = [t.text for t in texts if t.severity <= SEVERITY_WARNING]
        return "; ".join(dict.fromkeys(warnings or [t.text for t in texts]))  # each text once

    # ---- commands ------------------------------------------------------------------------
    def command(
        self, command: int, params: Sequence[float] = (), *, frame: int | None = None,
        timeout_s: float = 5.0, attempts: int = 3,
    ) -> None:  # fmt: skip
        """Send ``command`` (COMMAND_LONG, or COMMAND_INT in ``frame`` — then params[4]/[5] are
        degE7) and wait for its COMMAND_ACK, resending up to ``attempts`` times in
        ``timeout_s``. Returns when ACCEPTED; raises :class:`CommandError` (result + the
        vehicle's reason) or :class:`CommandTimeout`."""
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        me = self._reader.link.mav.srcSystem

        def is_ack(m: Any) -> bool:
            return (m.get_type() == "COMMAND_ACK" and m.command == command
                    and getattr(m, "target_system", 0) in (0, me))  # fmt: skip

        deadline = time.monotonic() + timeout_s
        per_try_s = timeout_s / max(attempts, 1)
        with self._reader.subscribe(is_ack) as sub:
            mark = self._text_mark()
            for attempt in range(max(attempts, 1)):
                ts, tc = self.target
                if frame is None:
                    msg = mavlink.MAVLink_command_long_message(ts, tc, command, attempt, *p)
                else:
                    msg = mavlink.MAVLink_command_int_message(
                        ts, tc, frame, command, 0, 0, *p[:4], round(p[4]), round(p[5]), p[6]
                    )
                self.send(msg)
                try_end = min(deadline, time.monotonic() + per_try_s)
                while (m := sub.get(try_end - time.monotonic())) is not None:
                    if m.result == IN_PROGRESS:
                        try_end = deadline
                        continue
                    if m.result == ACCEPTED:
                        return
                    raise CommandError(command, int(m.result), self._reason(mark))
        raise CommandTimeout(command, timeout_s)
