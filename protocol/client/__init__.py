"""A small, typed, synchronous client for scripts (and the GCS): one vehicle over a pymavlink
link (MAVLink 2), a reader thread keeping a telemetry snapshot current, every wait bounded,
every refusal an exception with the vehicle's reason.

    from protocol.client import connect

    with connect("udpin:127.0.0.1:14540") as v:      # the SITL scripts port (README)
        v.wait_ready()
        v.set_mode("GUIDED"); v.arm(); v.takeoff(10)
        v.wait_until(lambda t: t.alt_rel_m > 9.5, timeout_s=60)
        v.rtl()
        v.wait_until(lambda t: not t.armed, timeout_s=120)
"""

import protocol.link  # noqa: F401  (MAVLink 2 before pymavlink loads)
from protocol.client.errors import (
    ClientTimeout,
    CommandError,
    CommandTimeout,
    ConnectTimeout,
    LinkLostError,
    MissionError,
    MissionTimeout,
    NotReadyError,
    ParamError,
    ParamTimeout,
)
from protocol.client.telemetry import Home, Telemetry
from protocol.client.vehicle import Vehicle, connect

__all__ = [
    "ClientTimeout", "CommandError", "CommandTimeout", "ConnectTimeout", "Home",
    "LinkLostError", "MissionError", "MissionTimeout", "NotReadyError", "ParamError",
    "ParamTimeout", "Telemetry", "Vehicle", "connect",
]  # fmt: skip
