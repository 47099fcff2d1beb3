"""A hover under a ground-link flood, over real processes on loopback (issue 12 point 1).

``python -m sim --record`` + ``python -m autopilot.service -v`` (a core each, as ``quadpilot
sitl --no-gcs`` runs them) + a ground station here + the flooder ``python -m sim.flood`` on
the vehicle's ground port (at ``nice 19`` on the autopilot's core: on a 2-core machine the
flooder's own CPU has to be somewhere, and this is as if the traffic came from another
machine — measured, a flood of a port nobody reads then costs the paced lockstep nothing:
1.51 % late steps against 1.67 % quiet; without it, 4.99 % against 1.99 %). The vehicle is
armed in ALT_HOLD, climbs on the sim's transmitter
(MAV_CMD_USER_3 relayed through the autopilot, so nothing the ground sends is needed to keep it
there) to about 2 m and holds; then the flood; then 1 s more. The figures come from the sim's
recorded truth (height and tilt, never the vehicle's own estimate) over the flood and the
second after it, against the second before it; the late steps from the sim's exit summary;
what the flooder got back from its own count; the vehicle's ground counters from its ``-v``
exit stats.

:func:`hover_flood` is one run; :func:`flood_figures` the ``quadpilot bench`` fields:

* ``unflooded_late_steps_pct`` / ``flood_late_steps_pct``: ``--speedup 1`` (lockstep, real
  time) runs of the same script without and with a valid-request flood (HEARTBEAT +
  PARAM_REQUEST_LIST + REQUEST_MESSAGE at 5 000 msg/s for 20 s); medians.
* ``flood_param_values_to_flooder``: the PARAM_VALUEs the request flooder got;
  ``flood_max_height_err_m``, ``flood_max_tilt_deg``: the worst of the flooded runs.
* ``fuzz_frames_per_s_survived``: 100 000 fuzzed frames (:func:`sim.flood.fuzz_frames`) as fast
  as the kernel takes them, at ``--speedup 1``: the slowest rate achieved among the runs if the
  hover held within ±0.3 m and 5° in every one (0 when one did not); ``fuzz_late_steps_pct``,
  ``fuzz_max_height_err_m``, ``fuzz_max_tilt_deg`` beside it.
"""

from __future__ import annotations

import contextlib
import math
import os
import re
import shutil
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from protocol.link import open_link
from sim.flood import flood as sim_flood

ALT_HOLD = 2
CMD_ARM = 400
CMD_SET_MODE = 176
CMD_SIM_RC = 31012
CLIMB_US, HOLD_US = 1800, 1500
HOVER_M = 2.0
HEIGHT_LIMIT_M = 0.3
TILT_LIMIT_DEG = 5.0


@dataclass
class FloodResult:
    """One run. Heights and tilts from the sim's truth; ``late_steps_pct`` of the whole run."""

    max_height_err_m: float
    max_tilt_deg: float
    late_steps_pct: float
    steps: int
    flood: dict[str, float] = field(default_factory=dict)  # the flooder's line: sent, rate, …
    vehicle: dict[str, int] = field(default_factory=dict)  # the autopilot's ground counters
    window_s: float = 0.0

    @property
    def held(self) -> bool:
        return self.max_height_err_m <= HEIGHT_LIMIT_M and self.max_tilt_deg <= TILT_LIMIT_DEG


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _pin(core: int) -> list[str]:
    cores = sorted(os.sched_getaffinity(0))
    return ["taskset", "-c", str(cores[core])] if len(cores) >= 2 else []


def tilt_deg(qw: float, qx: float, qy: float, qz: float) -> float:
    """The angle between the body's down axis and the vertical."""
    c = 1.0 - 2.0 * (qx * qx + qy * qy)
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))


def truth_figures(path: Path, t0_us: int, t1_us: int) -> tuple[float, float]:
    """(max |height − the median height of the second before t0|, max tilt) over t0..t1+1 s
    from a ``--record`` CSV."""
    before: list[float] = []
    err_max, tilt_max = 0.0, 0.0
    during: list[tuple[float, float]] = []
    with open(path, encoding="ascii") as f:
        next(f)
        for line in f:
            v = line.split(",")
            t = int(v[0])
            if t0_us - 1_000_000 <= t < t0_us:
                before.append(-float(v[3]))
            elif t0_us <= t <= t1_us + 1_000_000:
                during.append((-float(v[3]), tilt_deg(*map(float, v[4:8]))))
    if not before or not during:
        raise RuntimeError(f"no truth around the flood ({len(before)}, {len(during)} rows)")
    ref = statistics.median(before)
    for h, tilt in during:
        err_max = max(err_max, abs(h - ref))
        tilt_max = max(tilt_max, tilt)
    return err_max, tilt_max


class _Gcs:
    """A pymavlink ground station on the vehicle's udpin ground port."""

    def __init__(self, port: int) -> None:
        self.link = open_link(f"udpout:127.0.0.1:{port}", 255, 190)
        self.t_ms = 0
        self.alt_m = math.nan

    def close(self) -> None:
        self.link.close()

    def _note(self, m: object) -> None:
        """Keep the vehicle clock and altitude from any message that carries them."""
        t = getattr(m, "time_boot_ms", None)
        if t is not None:
            self.t_ms = max(self.t_ms, t)
        if m.get_type() == "VFR_HUD":  # type: ignore[attr-defined]
            self.alt_m = m.alt  # type: ignore[attr-defined]

    def pump(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while (left := end - time.monotonic()) > 0:
            m = self.link.recv_match(blocking=True, timeout=min(left, 0.05))
            if m is not None:
                self._note(m)

    def command(self, cmd: int, *p: float, timeout_s: float = 20.0) -> int:
        """Send until ACKed; the result."""
        deadline = time.monotonic() + timeout_s
        params = [*p, *([0.0] * (7 - len(p)))]
        while time.monotonic() < deadline:
            self.link.mav.command_long_send(1, 1, cmd, 0, *params)
            end = time.monotonic() + 0.3
            while (left := end - time.monotonic()) > 0:
                m = self.link.recv_match(blocking=True, timeout=min(left, 0.05))
                if m is None:
                    continue
                self._note(m)
                if m.get_type() == "COMMAND_ACK" and m.command == cmd:
                    return m.result
        raise RuntimeError(f"no COMMAND_ACK for {cmd}")

    def streams(self) -> None:
        """Ask for the two streams read here (a flood may have set any interval: a GCS asks
        again, as it does on connecting)."""
        for msgid, hz in ((30, 20.0), (74, 10.0)):  # ATTITUDE, VFR_HUD
            self.command(511, msgid, 1e6 / hz)

    def wait_vehicle_s(self, seconds: float, timeout_s: float) -> None:
        """``seconds`` of the vehicle's clock (bounded by ``timeout_s`` of wall time)."""
        self.pump(0.05)
        start = self.t_ms
        deadline = time.monotonic() + timeout_s
        while self.t_ms - start < seconds * 1e3:
            if time.monotonic() > deadline:
                raise RuntimeError(f"the vehicle clock stalled ({seconds} s not reached)")
            self.pump(0.05)


def _fields(text: str, prefix: str) -> dict[str, float]:
    lines = [ln for ln in text.splitlines() if ln.startswith(prefix)]
    if not lines:
        return {}
    return {k: float(v) for k, v in re.findall(r"(\w+)=(-?[0-9.]+)", lines[-1])}


@dataclass
class Window:
    """One flood (or quiet spell) on the vehicle clock, and what the flooder reported."""

    t0_us: int
    t1_us: int
    flood: dict[str, float]


BATTERY_MAH = 20_000  # a pack no window drains to its failsafe (a faster sim flies longer)


class HoverRig:
    """sim + autopilot + this ground station, the vehicle hovering in ALT_HOLD at ~2 m; floods
    with :meth:`flood`; :meth:`finish` stops the processes and gives each window's figures.
    Every process is killed by PID in :meth:`close` (also on failure)."""

    def __init__(self, speedup: str = "1", seed: int = 0) -> None:
        self._tmp = tempfile.TemporaryDirectory()
        d = self.dir = Path(self._tmp.name)
        self.rec = d / "truth.csv"
        sim_port, self.gcs_port = _free_udp_port(), _free_udp_port()
        py = sys.executable
        self._ap_err = open(d / "ap.err", "w+b")  # noqa: SIM115 - closed in close()
        self.procs: list[subprocess.Popen] = []
        self.gcs: _Gcs | None = None
        self.windows: list[Window] = []
        try:
            self.ap = subprocess.Popen(
                [*_pin(0), py, "-m", "autopilot.service", "-v", "--sim",
                 f"udpin:127.0.0.1:{sim_port}", "--out", f"udpin:127.0.0.1:{self.gcs_port}",
                 "--state-dir", str(d)],
                stdout=subprocess.DEVNULL, stderr=self._ap_err,
            )  # fmt: skip
            self.procs.append(self.ap)
            self.sim = subprocess.Popen(
                [*_pin(-1), py, "-m", "sim", "--out", f"udpout:127.0.0.1:{sim_port}",
                 "--speedup", speedup, "--seed", str(seed), "--record", str(self.rec),
                 "--rc-mode-slot", "2", "--battery-mah", str(BATTERY_MAH)],
                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            )  # fmt: skip
            self.procs.append(self.sim)
            self.gcs = gcs = _Gcs(self.gcs_port)
            gcs.streams()
            deadline = time.monotonic() + 60.0
            while gcs.command(CMD_ARM, 1) != 0:
                if time.monotonic() > deadline:
                    raise RuntimeError("the vehicle never armed")
                gcs.pump(0.05)
            gcs.command(CMD_SIM_RC, 0, 0, CLIMB_US)
            deadline = time.monotonic() + 60.0
            while not gcs.alt_m >= HOVER_M:
                if time.monotonic() > deadline:
                    raise RuntimeError(f"no climb to {HOVER_M} m (at {gcs.alt_m} m)")
                gcs.pump(0.02)
            gcs.command(CMD_SIM_RC, 0, 0, HOLD_US)
            gcs.wait_vehicle_s(3.0, 60.0)  # settled, and the reference second before a flood
        except BaseException:
            self.close()
            raise

    def flood(
        self, flood_args: list[str] | None, quiet_s: float = 5.0, in_process: bool = False
    ) -> Window:
        """``python -m sim.flood --to <ground port> *flood_args`` (None: ``quiet_s`` of wall
        time without one; ``in_process``: the flooder runs here, no process to start), then
        1.2 s of vehicle time (the second after it)."""
        gcs = self.gcs
        assert gcs is not None
        gcs.pump(0.05)
        t0_us = gcs.t_ms * 1000
        flood: dict[str, float] = {}
        if flood_args is None:
            gcs.pump(quiet_s)
        elif in_process:
            flood = _fields(sim_flood(["--to", f"127.0.0.1:{self.gcs_port}", *flood_args]),
                            "flood: sent=")  # fmt: skip
        else:
            fl = subprocess.run(  # niced, on the autopilot's core: see the module docstring
                ["nice", "-n", "19", *_pin(0), sys.executable, "-m", "sim.flood", "--to",
                 f"127.0.0.1:{self.gcs_port}", *flood_args],
                capture_output=True, text=True, timeout=600,
            )  # fmt: skip
            flood = _fields(fl.stdout, "flood: sent=")
            if not flood:
                raise RuntimeError(f"the flooder failed: {fl.stdout[-300:]} {fl.stderr[-300:]}")
        gcs.streams()
        w = Window(t0_us, gcs.t_ms * 1000, flood)
        self.windows.append(w)
        gcs.wait_vehicle_s(1.2, 60.0)
        return w

    def finish(self) -> list[FloodResult]:
        """Stop the sim and the autopilot; one result per window (the late steps, the steps
        and the vehicle's counters are the whole run's)."""
        self.sim.send_signal(signal.SIGTERM)
        self.ap.send_signal(signal.SIGTERM)  # it prints its counters on the way out
        out, _ = self.sim.communicate(timeout=30)
        summary = _fields(out, "sim: t=")
        self.ap.wait(timeout=30)
        self._ap_err.seek(0)
        text = self._ap_err.read().decode(errors="replace")
        vehicle = {k: int(v) for k, v in re.findall(r"(\w+)=(\d+)", text)}
        steps = int(summary.get("steps", 0))
        late = 100.0 * summary.get("late_steps", 0.0) / max(steps, 1)
        keep = os.environ.get("QUADPILOT_FLOOD_KEEP")  # a directory to keep the run's files in
        if keep:
            shutil.copytree(self.dir, keep, dirs_exist_ok=True)
        results = []
        for w in self.windows:
            err, tilt = truth_figures(self.rec, w.t0_us, w.t1_us)
            results.append(FloodResult(err, tilt, late, steps, w.flood, vehicle,
                                       (w.t1_us - w.t0_us) / 1e6))  # fmt: skip
        return results

    def close(self) -> None:
        if self.gcs is not None:
            self.gcs.close()
            self.gcs = None
        for p in self.procs:
            if p.poll() is None:
                p.kill()
            with contextlib.suppress(subprocess.TimeoutExpired):
                p.wait(timeout=10)
        self._ap_err.close()
        self._tmp.cleanup()

    def __enter__(self) -> HoverRig:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def hover_flood(
    flood_args: list[str] | None, speedup: str = "1", seed: int = 0, quiet_s: float = 5.0,
) -> FloodResult:  # fmt: skip
    """Hover in ALT_HOLD, then ``python -m sim.flood --to <ground port> *flood_args`` (None:
    ``quiet_s`` of wall time with no flood, the baseline); figures as the module says."""
    with HoverRig(speedup, seed) as rig:
        rig.flood(flood_args, quiet_s)
        return rig.finish()[0]


def request_flood_args(rate_hz: float = 5000.0, duration_s: float = 20.0) -> list[str]:
    return ["--kind", "requests", "--rate", f"{rate_hz:g}", "--duration", f"{duration_s:g}"]


def fuzz_args(count: int = 100_000, seed: int = 1, rate_hz: float = 0.0) -> list[str]:
    return ["--kind", "fuzz", "--count", str(count), "--seed", str(seed), "--rate", f"{rate_hz:g}"]


def flood_figures(quick: bool = False, repeats: int = 3) -> dict[str, float]:
    """The ``quadpilot bench`` flood fields (module docstring): medians of ``repeats`` runs of
    each, interleaved (the machine's load drifts alike for all three). ``quick``: one vehicle,
    lockstep as fast as it goes, 5 000 fuzzed frames then 0.5 s of requests (a smoke test:
    late steps mean nothing there, and are reported as measured)."""
    base: list[FloodResult] = []
    flooded: list[FloodResult] = []
    fuzzed: list[FloodResult] = []
    if quick:
        with HoverRig(speedup="max") as rig:
            rig.flood([*fuzz_args(5_000), "--settle", "0.1"], in_process=True)
            rig.flood([*request_flood_args(5000.0, 0.3), "--settle", "0.1"], in_process=True)
            fuzz, req = rig.finish()
        base, flooded, fuzzed = [req], [req], [fuzz]
    else:
        for k in range(repeats):
            base.append(hover_flood(None, quiet_s=20.0))
            flooded.append(hover_flood(request_flood_args()))
            fuzzed.append(hover_flood(fuzz_args(seed=k + 1)))
    survived = [f.flood.get("rate", 0.0) if f.held else 0.0 for f in fuzzed]
    med = statistics.median
    return {
        "unflooded_late_steps_pct": round(med(f.late_steps_pct for f in base), 3),
        "flood_late_steps_pct": round(med(f.late_steps_pct for f in flooded), 3),
        "flood_param_values_to_flooder": med(f.flood.get("PARAM_VALUE", 0.0) for f in flooded),
        "flood_max_height_err_m": round(max(f.max_height_err_m for f in flooded), 3),
        "flood_max_tilt_deg": round(max(f.max_tilt_deg for f in flooded), 3),
        "fuzz_frames_per_s_survived": round(min(survived), 0),
        "fuzz_late_steps_pct": round(med(f.late_steps_pct for f in fuzzed), 3),
        "fuzz_max_height_err_m": round(max(f.max_height_err_m for f in fuzzed), 3),
        "fuzz_max_tilt_deg": round(max(f.max_tilt_deg for f in fuzzed), 3),
    }


if __name__ == "__main__":  # a quick look: python -m sim.bench_flood [fuzz|requests|none] [speedup]
    kind = sys.argv[1] if len(sys.argv) > 1 else "fuzz"
    speed = sys.argv[2] if len(sys.argv) > 2 else "1"
    args = {"fuzz": fuzz_args(), "requests": request_flood_args(), "none": None}[kind]
    print(hover_flood(args, speedup=speed, quiet_s=20.0))
