"""Open a connection string → a MAVLink 2 link (pymavlink, ArduPilot dialect, fastcrc).

Accepts every pymavlink connection syntax: ``udpin:HOST:PORT``, ``udpout:HOST:PORT``,
``tcp:HOST:PORT``, ``tcpin:HOST:PORT`` and a serial device ``DEVICE,BAUD`` (pyserial).
:func:`check_url` is the one validator of these strings (every ``--connect``/``--sim``/``--out``
flag of the CLI uses it through :func:`url_arg`, and :func:`open_link` calls it first), so a bad
one is refused with what a good one looks like, before anything starts. :func:`open_link` then
checks what the string names (:func:`protocol.ports.check_endpoint`: the host resolves, the
serial device exists, a port to listen on is not held by anyone — pymavlink's ``SO_REUSEADDR``
would otherwise let a second process share it and steal its datagrams).
"""

from __future__ import annotations

import argparse
import os
from typing import NoReturn

os.environ.setdefault("MAVLINK20", "1")
os.environ.setdefault("MAVLINK_DIALECT", "ardupilotmega")

from pymavlink import mavutil  # after the environment above: pymavlink reads it on import

from protocol.ports import check_endpoint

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


NETWORK_SCHEMES = {  # scheme → an example
    "udpin": "udpin:0.0.0.0:14550", "udp": "udp:0.0.0.0:14550",
    "udpout": "udpout:127.0.0.1:14550", "udpbcast": "udpbcast:192.168.1.255:14550",
    "tcp": "tcp:127.0.0.1:5760", "tcpin": "tcpin:0.0.0.0:5760",
}  # fmt: skip
LISTEN_SCHEMES = frozenset({"udpin", "udp", "tcpin"})  # port 0 = any free port
SERIAL_PREFIXES = ("/dev/", "COM")
URL_FORMS = (
    "udpin:HOST:PORT (listen, e.g. udpin:0.0.0.0:14550), udpout:HOST:PORT (send to, e.g. "
    "udpout:127.0.0.1:14550), tcp:HOST:PORT (connect, e.g. tcp:127.0.0.1:5760), "
    "tcpin:HOST:PORT (listen), or a serial port DEVICE,BAUD (e.g. /dev/ttyUSB0,57600)"
)


def check_url(url: str, any_port: bool = True) -> str:
    """``url`` stripped if it is a connection string :func:`open_link` can open, else a
    ``ValueError`` that names the bad string and says what a valid one looks like.
    ``any_port``: port 0 (any free port) is allowed to listen on; a flag of the command line
    refuses it (the peer would not know where to send)."""
    u = url.strip()
    bad = f"not a connection string: {url!r}; expected {URL_FORMS}"
    if not u:
        raise ValueError(f"empty connection string; expected {URL_FORMS}")
    scheme, sep, rest = u.partition(":")
    if sep and scheme in NETWORK_SCHEMES:
        host, sep2, port = rest.rpartition(":")
        lowest = 0 if scheme in LISTEN_SCHEMES and any_port else 1
        if not sep2 or not host or "/" in host or not port.isdigit() \
                or not lowest <= int(port) <= 65535:  # fmt: skip
            raise ValueError(f"{scheme}: expected {scheme}:HOST:PORT (PORT {lowest}..65535), "
                             f"got {url!r}; e.g. {NETWORK_SCHEMES[scheme]}")  # fmt: skip
        return u
    device, comma, baud = u.partition(",")
    if comma:
        if not device or not baud.isdigit() or int(baud) <= 0:
            raise ValueError(f"serial connection {url!r}: expected DEVICE,BAUD "
                             "(e.g. /dev/ttyUSB0,57600)")  # fmt: skip
        return u
    if u.startswith(SERIAL_PREFIXES) and ":" not in u:
        return u  # a serial device at pymavlink's default baud
    raise ValueError(bad)


def url_arg(text: str) -> str:
    """:func:`check_url` as an argparse ``type=`` (an ArgumentTypeError; with
    :class:`ArgumentParser` the error is one line)."""
    try:
        return check_url(text, any_port=False)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


class ArgumentParser(argparse.ArgumentParser):
    """argparse, but a bad connection string (a :func:`url_arg` flag) is one line on stderr,
    ``PROG: error: argument --FLAG: why``, without the usage block: the reason already says what
    a good one looks like. Other errors keep argparse's usage. Subcommands inherit the class."""

    def error(self, message: str) -> NoReturn:
        named = message.removeprefix("argument ").partition(": ")[0].split("/")
        for action in self._actions:
            if action.type is url_arg and set(named) & set(action.option_strings):
                self.exit(2, f"{self.prog}: error: {message}\n")
        super().error(message)


def open_link(
    url: str,
    source_system: int = 1,
    source_component: int = 1,
    dialect: str = "ardupilotmega",
    **kwargs: object,
) -> mavutil.mavfile:
    """Open ``url`` speaking MAVLink 2; raises ``ValueError`` with the URL on a bad string, host
    or device, :class:`~protocol.ports.PortInUse` (an ``OSError``) for a port already bound.

    ``dialect``: pymavlink's ArduPilot dialect by default; ``"all"`` also decodes the newer
    common messages it lacks (AVAILABLE_MODES, CURRENT_MODE …), as a ground station wants."""
    url = check_url(url)
    check_endpoint(url)
    if "," in url and not url.startswith(("udp", "tcp")):
        device, _, baud = url.partition(",")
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
