"""The SITL speed users get, for ``quadpilot bench``: ``quadpilot sitl --no-gcs --speedup max``
as launched (its default telemetry to both ground ports, a core each), measured from outside
as a GCS sees it: the vehicle's ATTITUDE ``time_boot_ms`` against the wall clock.

* ``rtf_udp_400hz`` / ``rtf_udp_1khz`` — vehicle seconds per wall second over ``window_s``,
  after a warm-up, at 400 Hz / 1 kHz control (the bare sim–autopilot pair, with no ground
  listener, is ``rtf_udp_pair_*`` of :mod:`sim.bench_sitl`).

The GCS side reads raw datagrams (one MAVLink 2 frame each, as the autopilot sends them) and
decodes only ATTITUDE's first field, so the measuring costs as little as it can; the script
port has no listener, as when no script is connected.
"""

from __future__ import annotations

import select
import socket
import struct
import subprocess
import sys
import tempfile
import time

from quadpilot.sitl import GCS_PORT, free_instance, stop_all

ATTITUDE_ID = 30
_U32 = struct.Struct("<I")


def _attitude_ms(data: bytes) -> int | None:
    """``time_boot_ms`` of a datagram that is one MAVLink 2 ATTITUDE frame, else None."""
    if len(data) >= 14 and data[0] == 0xFD and data[7] == ATTITUDE_ID and not data[8] | data[9]:
        return _U32.unpack_from(data, 10)[0]
    return None


def launcher_rtf(rate_hz: float = 400.0, window_s: float = 5.0, warmup_s: float = 1.0) -> float:
    """Start the launcher, wait for the vehicle, then measure over ``window_s`` of wall time."""
    instance = free_instance()
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.bind(("127.0.0.1", GCS_PORT + 10 * instance))  # where the autopilot sends (udpout)
    gcs.setblocking(False)
    with tempfile.TemporaryDirectory() as state:
        proc = subprocess.Popen(
            [sys.executable, "-m", "quadpilot.cli", "sitl", "--no-gcs", "-I", str(instance),
             "--speedup", "max", "--rate-hz", f"{rate_hz:g}", "--state-dir", state],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        )  # fmt: skip
        try:
            if _read_until(gcs, time.monotonic() + 60.0, first_only=True) is None:
                raise RuntimeError("no ATTITUDE from the launched vehicle")
            _read_until(gcs, time.monotonic() + warmup_s)
            start = _read_until(gcs, time.monotonic() + 5.0, first_only=True)
            t0 = time.perf_counter()
            end = _read_until(gcs, time.monotonic() + window_s)
            t1 = time.perf_counter()
        finally:
            stop_all({"sitl": proc})
            gcs.close()
    if start is None or end is None or end <= start:
        raise RuntimeError("the vehicle clock did not advance")
    return (end - start) / 1e3 / (t1 - t0)


def _read_until(sock: socket.socket, deadline: float, first_only: bool = False) -> int | None:
    """Drain ``sock`` until ``deadline`` (monotonic); the newest ATTITUDE time seen (or the
    first one, with ``first_only``)."""
    last = None
    while (left := deadline - time.monotonic()) > 0:
        if not select.select([sock], [], [], min(left, 0.1))[0]:
            continue
        while True:
            try:
                data = sock.recv(2048)
            except (BlockingIOError, InterruptedError):
                break
            t = _attitude_ms(data)
            if t is not None:
                last = t
                if first_only:
                    return last
    return last


GOALS = {"rtf_udp_400hz": (">=", 40.0), "rtf_udp_1khz": (">=", 12.0)}


def launcher_figures(quick: bool = False) -> dict[str, float]:
    """Medians of 3 windows of 5 s each after 1 s of warm-up (``quick``, a smoke test: one of
    0.5 s after 0.3 s)."""
    import statistics

    n, window_s, warmup_s = (1, 0.5, 0.3) if quick else (3, 5.0, 1.0)
    return {
        f"rtf_udp_{name}": round(
            statistics.median(launcher_rtf(rate, window_s, warmup_s) for _ in range(n)), 3
        )
        for name, rate in (("400hz", 400.0), ("1khz", 1000.0))
    }
