"""The parameter protocol, vehicle side (pure: returns messages, the loop sends them).

* ``PARAM_REQUEST_LIST`` queues every index for that requester; :meth:`ParamServer.pump` hands
  out a few per loop iteration, so a download never floods a link.
* ``PARAM_REQUEST_READ`` by name, or by index (``param_index`` ≥ 0; −1 means "by name").
* ``PARAM_SET`` is always answered with ``PARAM_VALUE``: the new value when accepted, the old
  one plus a STATUSTEXT with the reason when refused. An accepted set is handed to ``journal``
  (:class:`~autopilot.service.param_store.ParamStore.record`); the service sends the echo only
  once it is on disk.

Every value travels as ``MAV_PARAM_TYPE_REAL32`` (integers too, as ArduPilot does). A float32
on the wire (0.15 → 0.15000000596…) is read back as the shortest decimal with the same float32,
so values typed in a GCS stay what was typed, and a bound sent as float32 is the bound.

A *live* parameter is reported from the flight core instead of the registry: ``live`` maps its
name to a getter (e.g. MOT_THST_HOVER → the learned hover throttle, as ArduCopter reports it).
Setting one still sets the registry (which re-seeds the core); the .parm file keeps the
registry's values.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Callable, Hashable, Mapping

from pymavlink.dialects.v20 import ardupilotmega as mavlink

import protocol.link  # noqa: F401
from autopilot.params import ParamRegistry
from protocol.params import f32, from_wire, param_name

REAL32 = mavlink.MAV_PARAM_TYPE_REAL32


class ParamServer:
    """Answers the parameter protocol for one registry. ``journal(name, value)`` is called
    after every accepted set (it makes it durable); ``Key`` identifies a requester
    (link+address)."""

    def __init__(
        self,
        params: ParamRegistry,
        journal: Callable[[str, float], None] | None = None,
        live: Mapping[str, Callable[[], float]] | None = None,
    ) -> None:
        self.params = params
        self.journal = journal
        self.live: dict[str, Callable[[], float]] = dict(live or {})
        for name in self.live:
            if name not in params:
                raise ValueError(f"live parameter {name!r} is not in the registry")
        self.queues: OrderedDict[Hashable, list[int]] = OrderedDict()

    def value(self, name: str) -> float:
        """What PARAM_VALUE reports: the live value when there is a finite one, else the
        registry's."""
        getter = self.live.get(name)
        if getter is not None:
            x = float(getter())
            if math.isfinite(x):
                return x
        return self.params[name]

    def value_msg(self, name: str) -> object:
        p = self.params
        return mavlink.MAVLink_param_value_message(
            name.encode("ascii"), f32(self.value(name)), REAL32, len(p), p.index(name)
        )

    # ---- requests ------------------------------------------------------------------------
    def request_list(self, key: Hashable) -> None:
        self.queues[key] = list(range(len(self.params) - 1, -1, -1))  # popped from the end

    def request_read(self, name_raw: object, index: int) -> object | None:
        """The PARAM_VALUE for a read, or None when there is no such parameter."""
        names = self.params.names()
        if index >= 0:
            return self.value_msg(names[index]) if index < len(names) else None
        name = param_name(name_raw)
        return self.value_msg(name) if name in self.params else None

    def set(self, name_raw: object, value: float) -> tuple[object | None, str]:
        """(PARAM_VALUE, refusal reason or ""); (None, reason) for an unknown name."""
        name = param_name(name_raw)
        p = self.params
        if name not in p:
            return None, f"PARAM_SET: unknown parameter {name!r}"
        v = from_wire(float(value))
        d = p.decl(name)
        for bound in (d.min, d.max):  # a bound sent as float32 is the bound
            if math.isfinite(v) and v != bound and f32(v) == f32(bound):
                v = bound
        r = p.set(name, v)
        if r.ok and self.journal is not None:
            self.journal(name, r.value)
        return self.value_msg(name), "" if r.ok else r.reason

    # ---- streaming -----------------------------------------------------------------------
    def pending(self) -> bool:
        return bool(self.queues)

    def pump(
        self, budget: int = 8, allow: Callable[[Hashable], bool] | None = None
    ) -> list[tuple[Hashable, object]]:
        """Up to ``budget`` PARAM_VALUEs of queued downloads, round-robin over requesters
        (those ``allow(key)`` lets have one now: the answer caps of the ground budget)."""
        out: list[tuple[Hashable, object]] = []
        names = self.params.names()
        while self.queues and len(out) < budget:
            before = len(out)
            for key in list(self.queues):
                q = self.queues[key]
                if q and (allow is None or allow(key)):
                    out.append((key, self.value_msg(names[q.pop()])))
                if not q:
                    del self.queues[key]
                if len(out) >= budget:
                    break
            if len(out) == before:  # every download waits for its cap
                break
        return out
