"""Can a connection string be opened here — before anything starts? One line that says why not.

:func:`check_endpoint` resolves the host, checks that a serial device exists, and that a port to
listen on (``udpin:``, ``udp:``, ``tcpin:``) is free. The last needs a probe: pymavlink sets
``SO_REUSEADDR`` on the UDP sockets it binds, and on Linux a second UDP bind with that option to
a port already bound the same way *succeeds* — the newcomer then silently takes the datagrams
(two ``quadpilot autopilot`` on one sim port, the second stealing the sim). A bind without the
option fails while anything holds the port, so the probe binds that way first, then closes.
(TCP needs no such care: ``SO_REUSEADDR`` never lets two sockets listen on one port; the probe
only turns the refusal into the same one-line message.)

:func:`port_holder` names the process holding a port (``/proc/net``, then the processes' open
sockets; Linux, best effort: a process of another user may not be found).
"""

from __future__ import annotations

import contextlib
import errno
import os
import socket
from pathlib import Path

LISTEN_SCHEMES = {"udpin": socket.SOCK_DGRAM, "udp": socket.SOCK_DGRAM, "tcpin": socket.SOCK_STREAM}
NETWORK_SCHEMES = ("udpin", "udp", "udpout", "udpbcast", "tcp", "tcpin")
CMDLINE_CHARS = 72  # of the holder's command line, in the message


class PortInUse(OSError):
    """A port to listen on is held by another socket (another process, or this one)."""


def check_endpoint(url: str) -> None:
    """Raise ``ValueError`` (bad host, no such device, address not of this machine) or
    :class:`PortInUse`, each with a one-line message naming ``url``, if ``url`` (already
    checked by :func:`protocol.link.check_url`) cannot be opened now."""
    scheme, sep, rest = url.partition(":")
    if sep and scheme in NETWORK_SCHEMES:
        host, _, port_text = rest.rpartition(":")
        port = int(port_text)
        try:  # IPv4, as pymavlink's sockets
            socket.getaddrinfo(host, port, socket.AF_INET, socket.SOCK_DGRAM)
        except (socket.gaierror, UnicodeError) as exc:
            reason = getattr(exc, "strerror", None) or str(exc)
            raise ValueError(f"{url}: unknown host {host!r} ({reason})") from None
        kind = LISTEN_SCHEMES.get(scheme)
        if kind is not None and port != 0:
            probe_port(url, host, port, kind)
        return
    device = url.partition(",")[0]
    if device.startswith("/dev/") and not os.path.exists(device):
        raise ValueError(f"{url}: no such serial device {device}")


def probe_port(url: str, host: str, port: int, kind: int = socket.SOCK_DGRAM) -> None:
    """Bind ``host:port`` and let go: :class:`PortInUse` if held. UDP without ``SO_REUSEADDR``
    (with it a second bind would share the port); TCP with it, as pymavlink binds (it allows
    binding over a closed connection's TIME_WAIT, never a second listener)."""
    proto = "UDP" if kind == socket.SOCK_DGRAM else "TCP"
    with socket.socket(socket.AF_INET, kind) as s:
        if kind == socket.SOCK_STREAM:  # as pymavlink: past TIME_WAIT, never a 2nd listener
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError as exc:
            if exc.errno == errno.EADDRINUSE:
                holder = port_holder(port, kind)
                held = f" by {holder}" if holder else ""
                raise PortInUse(f"{url}: {proto} port {port} is already in use{held}") from None
            if exc.errno == errno.EADDRNOTAVAIL:
                raise ValueError(f"{url}: {host} is not an address of this machine") from None
            if exc.errno == errno.EACCES:
                raise ValueError(f"{url}: no permission to listen on port {port}") from None
            raise ValueError(f"{url}: cannot listen on {host}:{port}: {exc.strerror}") from None


def port_holder(port: int, kind: int = socket.SOCK_DGRAM) -> str:
    """``pid N (command line)`` of a process with a socket bound to local ``port``, or ``""``."""
    names = ("udp", "udp6") if kind == socket.SOCK_DGRAM else ("tcp", "tcp6")
    inodes: set[str] = set()
    for name in names:
        with contextlib.suppress(OSError):
            for line in Path(f"/proc/net/{name}").read_text().splitlines()[1:]:
                fields = line.split()
                if len(fields) > 9 and int(fields[1].rpartition(":")[2], 16) == port:
                    if kind == socket.SOCK_STREAM and fields[3] != "0A":  # TCP: LISTEN only
                        continue
                    inodes.add(f"socket:[{fields[9]}]")
    if not inodes:
        return ""
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            fds = list((proc / "fd").iterdir())
        except OSError:
            continue
        for fd in fds:
            try:
                target = os.readlink(fd)
            except OSError:
                continue
            if target in inodes:
                return f"pid {proc.name} ({_cmdline(proc)})"
    return ""


def _cmdline(proc: Path) -> str:
    try:
        words = (proc / "cmdline").read_bytes().split(b"\0")
    except OSError:
        return "?"
    words = [w.decode(errors="replace") for w in words if w]
    if words:
        words[0] = os.path.basename(words[0])  # python3, not /path/to/.venv/bin/python3
    text = " ".join(" ".join(words).split())  # one line, whatever the arguments hold
    return text if len(text) <= CMDLINE_CHARS else text[: CMDLINE_CHARS - 1] + "…"
