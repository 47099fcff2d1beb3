"""Command authority over real sockets (README "Command authority"): a second sender, system 77,
talks to a real ``python -m autopilot.service`` (the lockstep fake sim flies it) beside the
GCS in control (255); the vehicle names who set a parameter, changed the mode, armed and
force-disarmed it in flight. Every wait is bounded; the service is killed by PID."""

from __future__ import annotations

import socket
import time
from typing import Any

from pymavlink.dialects.v20 import all as mavall
from pymavlink.dialects.v20 import ardupilotmega as mavlink

import protocol.link  # noqa: F401
from autopilot.service.command_server import ACCEPTED
from tests.sitl.conftest import rig_fixture
from tests.sitl.test_service_messages import SYSID, Rig, rc

REAL32 = mavlink.MAV_PARAM_TYPE_REAL32
rig = rig_fixture(Rig)  # module-scoped: one service + fake sim for the module


class Foreign:
    """System 77 on a socket of its own, writing to the vehicle's ground port."""

    def __init__(self, vehicle_addr: Any) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.addr = vehicle_addr
        self.mav = mavall.MAVLink(self, 77, 190)

    def write(self, buf: bytes) -> None:
        self.sock.sendto(buf, self.addr)

    def close(self) -> None:
        self.sock.close()


def _text(rig: Rig, prefix: str, timeout_s: float = 10.0, rc_chans=None) -> Any:  # type: ignore[no-untyped-def]
    """The first STATUSTEXT starting with ``prefix``; every text before it in ``seen``."""
    msgs = rig.pump(timeout_s, rc_chans, lambda m: m.get_type() == "STATUSTEXT"
                    and m.text.startswith(prefix))  # fmt: skip
    return msgs[-1], [m.text for m in msgs if m.get_type() == "STATUSTEXT"]


def _texts(msgs: list[Any]) -> list[tuple[str, int]]:
    return [(m.text, m.severity) for m in msgs if m.get_type() == "STATUSTEXT"]


def test_a_foreign_sender_is_named_for_params_modes_and_a_disarm_in_flight(rig: Rig) -> None:
    foreign = Foreign(rig.gcs.peer)
    idle, hold = rc(1000), rc(1500)
    try:
        # a parameter set by the GCS in control says nothing; by system 77 it is named
        rig.gcs.mav.param_set_send(SYSID, 1, b"RAT_RLL_I", 0.5, REAL32)
        foreign.mav.param_set_send(SYSID, 1, b"RAT_RLL_P", 3.5, REAL32)
        m, seen = _text(rig, "Param RAT_RLL_P set by")
        assert m.text == "Param RAT_RLL_P set by 77/190" and m.severity == 4
        assert not any("RAT_RLL_I" in t for t in seen), seen
        # mode changes by command, named with their sender
        rig.collect_vehicle(0.3, rc=idle)  # ch5 → ALT_HOLD (the RC, not a command: no name)
        got = rig.exchange(176, 1, 0, rc=idle)  # STABILIZE, from us: named before the ACK
        assert got[-1].result == ACCEPTED
        assert ("Mode STABILIZE by 255/190", 6) in _texts(got)
        assert ("Mode STABILIZE", 6) not in _texts(got)  # one text, the core's, with the name
        foreign.mav.command_long_send(SYSID, 1, 176, 0, 1, 2, 0, 0, 0, 0, 0)  # ALT_HOLD, by 77
        m, _ = _text(rig, "Mode ", rc_chans=idle)
        assert (m.text, m.severity) == ("Mode ALT_HOLD by 77/190", 4)
        end = time.monotonic() + 30
        while (got := rig.exchange(400, 1, rc=idle))[-1].result != ACCEPTED:
            assert time.monotonic() < end, "could not arm"
            rig.collect(0.3, rc=idle)
        assert ("Arming motors by 255/190", 6) in _texts(got)
        rig.collect_vehicle(1.2, rc=idle)  # the arming delay
        rig.collect_vehicle(1.5, rc=rc(1850))  # climb
        rig.collect_vehicle(0.5, rc=hold)
        foreign.mav.command_long_send(SYSID, 1, 400, 0, 0, 21196, 0, 0, 0, 0, 0)
        m, _ = _text(rig, "Disarmed", rc_chans=hold)
        assert (m.text, m.severity) == ("Disarmed in flight by 77/190 (force)", 2)
    finally:
        foreign.close()
        rig.command(400, 0, 21196)
