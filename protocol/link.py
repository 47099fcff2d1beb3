"""Open a connection string → a MAVLink 2 link (pymavlink, ArduPilot dialect, fastcrc).

Accepts every pymavlink connection syntax: ``udpin:HOST:PORT``, ``udpout:HOST:PORT``,
``tcp:HOST:PORT``, ``tcpin:HOST:PORT`` and a serial device ``DEVICE,BAUD`` (pyserial).
"""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")
os.environ.setdefault("MAVLINK_DIALECT", "ardupilotmega")

from pymavlink import mavutil  # after the environment above: pymavlink reads it on import

SPIN_ENV = "QUADPILOT_SPIN_US"


def lockstep_spin_s() -> float:
    """How long a lockstep peer polls for the next message before sleeping (s).

    ``$QUADPILOT_SPIN_US`` (µs) if set, else 200 µs on a machine with more than one CPU and 0
    on one. Waking a sleeping process costs about as much as a loopback round trip, so when sim
    and autopilot run on cores of their own, polling for the answer is faster; on one shared
    core it would only steal the time the peer needs (``quadpilot sitl --pin same`` sets 0)."""
    raw = os.environ.get(SPIN_ENV)
    if raw is not None:
        try:
            return max(0.0, float(raw)) * 1e-6
        except ValueError:
            return 0.0
    return 200e-6 if (os.cpu_count() or 1) > 1 else 0.0


def open_link(
    url: str,
    source_system: int = 1,
    source_component: int = 1,
    dialect: str = "ardupilotmega",
    **kwargs: object,
) -> mavutil.mavfile:
    """Open ``url`` speaking MAVLink 2; raises ``ValueError`` with the URL on a bad string.

    ``dialect``: pymavlink's ArduPilot dialect by default; ``"all"`` also decodes the newer
    common messages it lacks (AVAILABLE_MODES, CURRENT_MODE …), as a ground station wants."""
    url = url.strip()
    if not url:
        raise ValueError("empty connection string")
    if "," in url and not url.startswith(("udp", "tcp")):
        device, _, baud = url.partition(",")
        if not baud.isdigit():
            raise ValueError(f"serial connection {url!r}: expected DEVICE,BAUD")
        kwargs.setdefault("baud", int(baud))
        url = device
    link = mavutil.mavlink_connection(
        url,
        source_system=source_system,
        source_component=source_component,
        dialect=dialect,
        autoreconnect=True,
        **kwargs,  # type: ignore[arg-type]
    )
    link.mav.WIRE_PROTOCOL_VERSION = "2.0"
    return link
