"""SITL speed figures for ``quadpilot bench``: real processes over loopback UDP.

* ``rtf_udp_pair_400hz`` / ``rtf_udp_pair_1khz``: lockstep real-time factor of ``quadpilot sim
  --speedup max`` against ``quadpilot autopilot`` (each on a core of its own, as
  ``quadpilot sitl`` runs them), from the sim's exit summary.
* ``rtf_paced_1x``, ``late_steps_paced_1x_pct``, ``max_lag_paced_1x_ms``: the same pair at
  ``--speedup 1`` (lockstep, real time): how well the wall clock is kept (:func:`paced_figures`).
* ``armable_after_start_s``: from starting both processes to an accepted arm command (sticks
  at idle first, as a GCS sends them).
* ``param_download_ms``: a full PARAM_REQUEST_LIST download by a pymavlink client.
* ``command_ack_rtt_ms``: COMMAND_LONG → COMMAND_ACK round trip (REQUEST_MESSAGE of
  AUTOPILOT_VERSION), median.
* ``mission_100_up_down_ms``: 100 waypoints uploaded and downloaded again by a pymavlink client
  (:mod:`protocol.mission_client`), median.
"""

from __future__ import annotations

import contextlib
import os
import re
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator

from protocol.link import open_link

MAV_CMD_REQUEST_MESSAGE = 512
MAV_CMD_COMPONENT_ARM_DISARM = 400
AUTOPILOT_VERSION_ID = 148


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _pin(core: int | None) -> list[str]:
    cores = sorted(os.sched_getaffinity(0))
    if core is None or len(cores) < 2:
        return []
    return ["taskset", "-c", str(cores[core])]


@contextlib.contextmanager
def _processes(rate_hz: float, speedup: str, duration_s: float | None) -> Iterator[tuple]:
    """autopilot (core 0) + sim (core 1) on free ports; both killed by PID on the way out."""
    sim_port, gcs_port = _free_udp_port(), _free_udp_port()
    py = sys.executable
    with tempfile.TemporaryDirectory() as state:
        ap = subprocess.Popen(
            [*_pin(0), py, "-m", "autopilot.service", "--sim", f"udpin:127.0.0.1:{sim_port}",
             "--out", f"udpin:127.0.0.1:{gcs_port}", "--state-dir", state],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        )  # fmt: skip
        sim_cmd = [*_pin(-1), py, "-m", "sim", "--out", f"udpout:127.0.0.1:{sim_port}",
                   "--speedup", speedup, "--rate-hz", f"{rate_hz:g}"]  # fmt: skip
        if duration_s is not None:
            sim_cmd += ["--duration", f"{duration_s:g}"]
        sim = subprocess.Popen(sim_cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        try:
            yield ap, sim, gcs_port
        finally:
            for p in (sim, ap):
                if p.poll() is None:
                    p.kill()
                p.wait(timeout=10)


def _sim_summary(rate_hz: float, speedup: str, sim_seconds: float) -> dict[str, float]:
    """The numeric ``key=value`` fields of the sim's exit summary after ``sim_seconds``."""
    with _processes(rate_hz, speedup, sim_seconds) as (_ap, sim, _port):
        out, _ = sim.communicate(timeout=sim_seconds * 10 + 60)
    return _sim_figures(out)


def _sim_figures(out: str) -> dict[str, float]:
    """The numeric fields of the last ``sim: t=…`` summary line in the sim's output."""
    lines = [ln for ln in out.splitlines() if ln.startswith("sim: t=")]
    if not lines:
        raise RuntimeError(f"sim printed no summary: {out[-400:]!r}")
    fields = dict(re.findall(r"(\w+)=([0-9.]+)", lines[-1]))
    return {k: float(v) for k, v in fields.items()}


def lockstep_rtf(rate_hz: float, sim_seconds: float) -> float:
    return _sim_summary(rate_hz, "max", sim_seconds)["rtf"]


def paced_figures(sim_seconds: float, repeats: int) -> dict[str, float]:
    """``quadpilot sim --speedup 1`` (lockstep, 400 Hz) against the autopilot: how close to real
    time it runs (``rtf_paced_1x``, 1.0 = kept up), the share of steps answered after their
    2.5 ms deadline (``late_steps_paced_1x_pct``) and the worst delay (``max_lag_paced_1x_ms``);
    medians of ``repeats`` runs. On a busy machine these move, the flight does not."""
    runs = [_sim_summary(400.0, "1", sim_seconds) for _ in range(repeats)]
    return {
        "rtf_paced_1x": round(statistics.median(r["t"] / r["wall_s"] for r in runs), 3),
        "late_steps_paced_1x_pct": round(
            statistics.median(100.0 * r["late_steps"] / max(r["steps"], 1.0) for r in runs), 3
        ),
        "max_lag_paced_1x_ms": round(statistics.median(r["max_lag_ms"] for r in runs), 3),
    }


def _connect(port: int, timeout_s: float = 20.0):  # type: ignore[no-untyped-def]
    link = open_link(f"udpout:127.0.0.1:{port}", 255, 190)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        link.mav.heartbeat_send(6, 8, 0, 0, 0)  # GCS heartbeat: the udpin endpoint learns us
        if link.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5):
            return link
    link.close()
    raise RuntimeError("no heartbeat from the autopilot")


def ground_figures(repeats: int) -> dict[str, float]:
    """Time from start to armable, param download time and COMMAND_ACK round trip against a
    vehicle in real time."""
    t0 = time.perf_counter()
    with _processes(400.0, "1", None) as (_ap, _sim, gcs_port):
        link = _connect(gcs_port)
        try:
            armable_s = _arm(link, 60.0) - t0
            downloads = [_download_ms(link) for _ in range(repeats)]
            rtts = [_ack_rtt_ms(link) for _ in range(20 * repeats)]
            missions = [_mission_roundtrip_ms(link, 100) for _ in range(repeats)]
        finally:
            link.close()
    return {
        "armable_after_start_s": round(armable_s, 3),
        "param_download_ms": round(statistics.median(downloads), 3),
        "command_ack_rtt_ms": round(statistics.median(rtts), 3),
        "mission_100_up_down_ms": round(statistics.median(missions), 3),
    }


def _arm(link, timeout_s: float) -> float:  # type: ignore[no-untyped-def]
    """Arm as a GCS does (sticks at idle, then the command, again until accepted); then
    disarm. The ``perf_counter`` time it was accepted."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        link.mav.rc_channels_override_send(1, 1, 1500, 1500, 1000, 1500, 0, 0, 0, 0)
        link.mav.command_long_send(1, 1, MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        ack = link.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.1)
        if ack is not None and ack.command == MAV_CMD_COMPONENT_ARM_DISARM and ack.result == 0:
            t = time.perf_counter()
            link.mav.command_long_send(1, 1, MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 21196, 0, 0,
                                       0, 0, 0)  # fmt: skip
            return t
    raise RuntimeError("the vehicle never armed")


def _download_ms(link) -> float:  # type: ignore[no-untyped-def]
    t0 = time.perf_counter()
    link.mav.param_request_list_send(1, 1)
    seen: set[int] = set()
    count = None
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline and (count is None or len(seen) < count):
        m = link.recv_match(type="PARAM_VALUE", blocking=True, timeout=1.0)
        if m is not None:
            count = m.param_count
            seen.add(m.param_index)
    if count is None or len(seen) < count:
        raise RuntimeError(f"param download incomplete: {len(seen)}/{count}")
    return (time.perf_counter() - t0) * 1e3


def _mission_roundtrip_ms(link, n: int) -> float:  # type: ignore[no-untyped-def]
    """Upload ``n`` waypoints and download them again (protocol.mission_client)."""
    from protocol import mission as pm
    from protocol import mission_client as mc

    items = [
        pm.MissionItem(k, 6, 16, 0, 1, 0.0, 0.0, 0.0, 0.0, 473977420 + 90 * k, 85455940, 10.0)
        for k in range(n)
    ]
    t0 = time.perf_counter()
    result = mc.upload(link, (1, 1), items)
    got = mc.download(link, (1, 1))
    if result != 0 or len(got) != n:
        raise RuntimeError(f"mission round trip failed: result {result}, {len(got)}/{n} back")
    return (time.perf_counter() - t0) * 1e3


def _ack_rtt_ms(link) -> float:  # type: ignore[no-untyped-def]
    t0 = time.perf_counter()
    link.mav.command_long_send(1, 1, MAV_CMD_REQUEST_MESSAGE, 0, AUTOPILOT_VERSION_ID,
                               0, 0, 0, 0, 0, 0)  # fmt: skip
    deadline = time.monotonic() + 10.0  # a bound for a stalled machine, not a goal
    while time.monotonic() < deadline:
        m = link.recv_match(type="COMMAND_ACK", blocking=True, timeout=1.0)
        if m is not None and m.command == MAV_CMD_REQUEST_MESSAGE:
            return (time.perf_counter() - t0) * 1e3
    raise RuntimeError("no COMMAND_ACK")
