"""The parameter protocol, client side (the vehicle's side: ``autopilot/service/param_server.py``,
docs/architecture.md §3 "Parameters"): read one, set one and check the echo, fetch all.

Every value travels as REAL32; a float32 read back (0.15 → 0.15000000596…) is reported as the
shortest decimal with the same float32, as the vehicle does, so values stay what was typed. A
set is refused by the vehicle (out of range, NaN, unknown) by echoing the old value and sending
a STATUSTEXT with the reason: :meth:`ParamsMixin.param_set` raises :class:`ParamError` with it.
"""

from __future__ import annotations

import time
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from protocol.client.core import VehicleCore
from protocol.client.errors import ClientTimeout, ParamError, ParamTimeout
from protocol.params import f32, from_wire, param_name

REAL32 = mavlink.MAV_PARAM_TYPE_REAL32
RETRY_S = 1.0  # resend a read / set not answered by then
QUIET_S = 0.5  # a full download with gaps asks for the missing ones after this long silence
class ParamsMixin(VehicleCore):
    def param_get(self, name: str, *, timeout_s: float = 5.0) -> float:
        """The vehicle's value of ``name`` (PARAM_REQUEST_READ, resent every 1 s). Raises
        :class:`ParamTimeout` when no PARAM_VALUE comes (no such parameter: the vehicle does
        not answer an unknown name)."""
        name = name.strip().upper()
        msg = mavlink.MAVLink_param_request_read_message(*self.target, name.encode(), -1)
        m = self._param_round_trip(name, msg, timeout_s)
        if m is None:
            raise ParamTimeout(name, timeout_s)
        return from_wire(float(m.param_value))

    def param_set(self, name: str, value: float, *, timeout_s: float = 5.0) -> float:
        """Set ``name`` to ``value`` and wait for the vehicle's PARAM_VALUE echo; the value now
        in force. Raises :class:`ParamError` (with the vehicle's reason) when the echo differs
        — the vehicle refused and kept the old value — and :class:`ParamTimeout` when nothing
        is echoed (an unknown name: the reason says so)."""
        name = name.strip().upper()
        value = float(value)
        mark = self._text_mark()
        msg = mavlink.MAVLink_param_set_message(*self.target, name.encode(), value, REAL32)
        m = self._param_round_trip(name, msg, timeout_s)
        if m is None:
            raise ParamTimeout(name, timeout_s, self._reason(mark, 0.0))
        actual = from_wire(float(m.param_value))
        if f32(actual) != f32(value):  # NaN never equals: the vehicle refuses NaN
            raise ParamError(name, value, actual, self._reason(mark))
        return actual

    def _param_round_trip(self, name: str, msg: Any, timeout_s: float) -> Any | None:
        deadline = time.monotonic() + timeout_s

        def match(m: Any) -> bool:
            return m.get_type() == "PARAM_VALUE" and param_name(m.param_id) == name

        with self._reader.subscribe(match) as sub:
            while (left := deadline - time.monotonic()) > 0:
                self.send(msg)
                m = sub.get(min(left, RETRY_S))
                if m is not None:
                    return m
        return None

    def param_fetch_all(self, *, timeout_s: float = 30.0) -> dict[str, float]:
        """Every parameter {name: value} (PARAM_REQUEST_LIST; the ones missing after a pause
        are asked for by index). Raises :class:`ClientTimeout` naming how many are missing."""
        deadline = time.monotonic() + timeout_s
        got: dict[int, tuple[str, float]] = {}
        count = -1
        with self._reader.subscribe(lambda m: m.get_type() == "PARAM_VALUE") as sub:
            self.send(mavlink.MAVLink_param_request_list_message(*self.target))
            while count < 0 or len(got) < count:
                left = deadline - time.monotonic()
                if left <= 0:
                    missing = "all" if count < 0 else f"{count - len(got)} of {count}"
                    raise ClientTimeout(f"PARAM_VALUE ({missing} missing)", timeout_s)
                m = sub.get(min(left, QUIET_S))
                if m is None:  # a pause: ask again, for what is missing if the count is known
                    if count < 0:
                        self.send(mavlink.MAVLink_param_request_list_message(*self.target))
                    for i in [i for i in range(count) if i not in got][:32]:
                        self.send(mavlink.MAVLink_param_request_read_message(
                            *self.target, b"", i))  # fmt: skip
                    continue
                count = int(m.param_count)
                if 0 <= m.param_index < count:
                    got[int(m.param_index)] = (param_name(m.param_id), from_wire(float(m.param_value)))
        return dict(sorted(got.values()))
