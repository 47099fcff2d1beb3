"""Durability figures for ``quadpilot bench``: what an acknowledged PARAM_SET costs, and whether
it survives a SIGKILL (README "Parameters", docs/architecture.md §"Parameters and missions on
disk").

* ``param_set_durable_ms``: PARAM_SET sent → its PARAM_VALUE echo received, over loopback UDP to a
  real ``quadpilot autopilot`` flying lockstep with a paced sim (the echo waits for the fsync of
  the set's journal line), median.
* ``param_journal_append_ms`` / ``param_atomic_write_ms``: the durable write alone, in this
  process on the state dir's file system: one journal line appended + fsync, against the
  atomic rewrite of the whole .parm (temp, fsync, rename, fsync of the directory), medians.
* ``param_burst_late_steps_pct``: the paced run's late steps (``late_steps_paced_1x_pct`` of
  :mod:`sim.bench_sitl`) while a ground script sends a burst of 100 PARAM_SETs every second;
  ``param_burst_loop_ms``: the loop time (main thread) such a burst takes, in process.
* :func:`sigkill_trials` (``quadpilot bench --sigkill-trials N``): N times, a preloaded
  autopilot (:class:`~autopilot.service.service.Service`, forked from this process, real UDP
  sockets) takes PARAM_SET bursts and is SIGKILLed at a seeded random moment (a quarter of the
  trials during its start: replay and compaction); the state dir is then read with the real
  loader. ``sigkill_corrupt``: files that do not parse (a torn journal tail is expected, not
  corrupt); ``sigkill_acked_lost``: values whose echo was received but that did not come back;
  ``sigkill_temps_left``: temp files present once the next start is up.
"""

from __future__ import annotations

import contextlib
import os
import random
import select
import signal
import socket
import statistics
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from protocol.params import f32

SYSID = 1
REAL32 = mavlink.MAV_PARAM_TYPE_REAL32
LIVE = {"MOT_THST_HOVER"}  # reported from the core, not the registry: not a set's echo


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Gcs:
    """A bare ground script: raw PARAM_SETs out, PARAM_VALUEs in, on one UDP socket."""

    def __init__(self, port: int) -> None:
        self.dest = ("127.0.0.1", port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.mav = mavlink.MAVLink(None, 255, 190)
        self.mav.robust_parsing = True

    def send(self, msg: object) -> None:
        with contextlib.suppress(OSError):
            self.sock.sendto(msg.pack(self.mav), self.dest)  # type: ignore[attr-defined]

    def param_set(self, name: str, value: float) -> None:
        self.send(mavlink.MAVLink_param_set_message(SYSID, 1, name.encode(), value, REAL32))

    def recv(self, timeout_s: float) -> list[object]:
        """Every message waiting (after waiting up to ``timeout_s`` for the first)."""
        if timeout_s > 0 and not select.select([self.sock], [], [], timeout_s)[0]:
            return []
        out: list[object] = []
        while True:
            try:
                data = self.sock.recv(65535)
            except (BlockingIOError, InterruptedError, ConnectionRefusedError):
                return out
            out += self.mav.parse_buffer(data) or []

    def close(self) -> None:
        self.sock.close()


def _settable(reg) -> list[tuple[str, float, float, bool]]:  # type: ignore[no-untyped-def]
    return [
        (n, d.min, d.max, d.integer)
        for n in reg.names()
        if n not in LIVE and math_finite((d := reg.decl(n)).min, d.max) and d.max > d.min
    ]


def math_finite(*xs: float) -> bool:
    return all(abs(x) < 1e30 for x in xs)


def _random_value(rng: random.Random, lo: float, hi: float, integer: bool) -> float:
    from protocol.params import from_wire

    if integer:
        return float(rng.randint(int(lo), int(min(hi, lo + 1000))))
    v = from_wire(f32(rng.uniform(lo, min(hi, lo + 1e4))))
    return v if lo <= v <= hi else lo


# ---------------------------------------------------------------------- the SIGKILL trials
@dataclass
class TrialResults:
    trials: int = 0
    corrupt: int = 0
    acked: int = 0  # echoes received (of sets accepted: the values to keep)
    acked_lost: int = 0
    temps_seen: int = 0  # stale temp files found before a start (what the start must remove)
    temps_left: int = 0
    torn_tails: int = 0
    killed_at_start: int = 0
    problems: list[str] = field(default_factory=list)

    def figures(self) -> dict[str, float]:
        return {
            "sigkill_trials": self.trials,
            "sigkill_corrupt": self.corrupt,
            "sigkill_acked": self.acked,
            "sigkill_acked_lost": self.acked_lost,
            "sigkill_temps_left": self.temps_left,
            "sigkill_temps_seen": self.temps_seen,
            "sigkill_torn_tails": self.torn_tails,
        }


def _fork_autopilot(state_dir: Path, sim_port: int, gcs_port: int, compact_lines: int) -> int:
    """A child running the real Service on real sockets; never returns in the child."""
    pid = os.fork()
    if pid:
        return pid
    code = 1
    try:
        from autopilot.service.service import Service

        svc = Service(f"udpin:127.0.0.1:{sim_port}", [f"udpin:127.0.0.1:{gcs_port}"], SYSID,
                      state_dir)  # fmt: skip
        svc.param_store.compact_lines = compact_lines
        svc.run(duration_s=30.0)  # a bound: the parent kills it long before
        code = 0
    finally:
        os._exit(code)


def _check_files(parm: Path, res: TrialResults) -> None:
    from autopilot.service.param_store import journal_path, read_journal
    from protocol.params import read_parm

    if parm.exists():
        try:
            _values, errors = read_parm(parm)
        except (OSError, UnicodeDecodeError) as exc:
            errors = [str(exc)]
        if errors:
            res.corrupt += 1
            res.problems.append(f"{parm.name}: {errors[0]}")
    _sets, jerrors, torn = read_journal(journal_path(parm))
    res.torn_tails += torn
    damaged = [e for e in jerrors if "torn" not in e]
    if damaged:
        res.corrupt += 1
        res.problems.append(damaged[0])


def _wait_up(gcs: Gcs, pid: int, timeout_s: float) -> bool:
    """The child answers a PARAM_REQUEST_READ: its start (temp removal, replay) is done."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        gcs.send(mavlink.MAVLink_param_request_read_message(SYSID, 1, b"", 0))
        for m in gcs.recv(0.02):
            if m.get_type() == "PARAM_VALUE":
                return True
        if os.waitpid(pid, os.WNOHANG)[0]:
            return False
    return False


def sigkill_trials(
    n: int, seed: int = 12, state_dir: Path | None = None, max_kill_s: float = 0.25
) -> TrialResults:
    """``n`` SIGKILL trials on one state dir (each start inherits the previous crash); the
    kill comes 2 ms … ``max_kill_s`` into the burst."""
    import autopilot.service.service  # noqa: F401  (preloaded: every fork starts at once)
    from autopilot.params import make_registry
    from autopilot.service.param_store import stale_temps

    rng = random.Random(seed)
    settable = _settable(make_registry())
    res = TrialResults()
    with contextlib.ExitStack() as stack:
        if state_dir is None:
            state_dir = Path(stack.enter_context(tempfile.TemporaryDirectory()))
        parm = Path(state_dir) / f"params-{SYSID}.parm"
        sim_port, gcs_port = _free_udp_port(), _free_udp_port()
        start_s = 0.05  # how long a start takes, measured on the first trials
        for k in range(n + 1):  # the last start only checks what the n-th crash left
            res.temps_seen += len(stale_temps(parm))
            plan = random.Random(seed * 100_003 + k)  # this trial's plan, whatever the timing
            at_start = 0 < k < n and plan.random() < 0.25
            compact_lines = plan.choice((8, 32, 512))
            kill_s = plan.uniform(0.0, 1.0)
            gcs = Gcs(gcs_port)
            t_fork = time.monotonic()
            pid = _fork_autopilot(Path(state_dir), sim_port, gcs_port, compact_lines)
            try:
                if at_start:
                    time.sleep(kill_s * start_s)  # a kill mid-start, on purpose
                    res.killed_at_start += 1
                    continue
                if not _wait_up(gcs, pid, 20.0):
                    res.problems.append(f"trial {k}: the autopilot did not come up")
                    res.corrupt += 1
                    continue
                start_s = 0.8 * start_s + 0.2 * (time.monotonic() - t_fork)
                left = stale_temps(parm)
                res.temps_left += len(left)
                if left:
                    res.problems.append(f"trial {k}: left after start: {left[0].name}")
                if k == n:
                    break
                kill_after_s = 0.002 + kill_s * (max_kill_s - 0.002)
                _burst_and_kill(rng, gcs, pid, settable, parm, res, kill_after_s)
            finally:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGKILL)
                with contextlib.suppress(ChildProcessError):
                    os.waitpid(pid, 0)
                gcs.close()
            res.trials += 1
            _check_files(parm, res)
        res.trials = n
    return res


def _burst_and_kill(rng, gcs, pid, settable, parm, res, kill_after_s) -> None:  # type: ignore[no-untyped-def]
    from autopilot.params import make_registry
    from autopilot.service.param_store import load_state

    sent: dict[str, list[float]] = {}  # name → values sent, in order
    acked: dict[str, int] = {}  # name → index (in sent[name]) of the last echo received
    t0 = time.monotonic()

    def take(msgs: list[object]) -> None:
        for m in msgs:
            if m.get_type() != "PARAM_VALUE":  # type: ignore[attr-defined]
                continue
            vals = sent.get(m.param_id)  # type: ignore[attr-defined]
            if not vals:
                continue
            for i in range(len(vals)):
                if f32(vals[i]) == f32(m.param_value):  # type: ignore[attr-defined]
                    acked[m.param_id] = max(acked.get(m.param_id, -1), i)  # type: ignore[attr-defined]
                    res.acked += 1
                    break

    while time.monotonic() - t0 < kill_after_s:
        for _ in range(rng.randint(1, 20)):  # a burst of sets, then a short pause
            name, lo, hi, integer = rng.choice(settable)
            v = _random_value(rng, lo, hi, integer)
            vals = sent.setdefault(name, [])
            if f32(v) in {f32(x) for x in vals}:
                continue  # each value once a trial: an echo names the set it answers
            vals.append(v)
            gcs.param_set(name, v)
        take(gcs.recv(rng.uniform(0.0, 0.004)))
    os.kill(pid, signal.SIGKILL)
    os.waitpid(pid, 0)
    take(gcs.recv(0.0))  # echoes sent before the kill, still in the socket
    reg = make_registry()
    load_state(parm, reg)  # the real loader (read only: the next start removes the temps)
    for name, i in acked.items():
        if f32(reg[name]) not in {f32(v) for v in sent[name][i:]}:
            res.acked_lost += 1
            res.problems.append(f"{name}: acked {sent[name][i]}, reloaded {reg[name]}")


# ---------------------------------------------------------------------- costs
def durable_write_ms(repeats: int = 200) -> dict[str, float]:
    """One journal append + fsync against one atomic .parm rewrite, on the temp dir's disk."""
    from autopilot.params import make_registry
    from autopilot.service.param_store import journal_line
    from protocol.params import write_parm

    reg = make_registry()
    values = reg.as_dict()
    appends, rewrites = [], []
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "params-1.parm"
        fd = os.open(path.with_suffix(".journal"), os.O_WRONLY | os.O_CREAT | os.O_APPEND)
        try:
            for _ in range(repeats):
                t0 = time.perf_counter()
                os.write(fd, journal_line("ANGLE_MAX", 35.0))
                os.fsync(fd)
                appends.append(time.perf_counter() - t0)
                t0 = time.perf_counter()
                write_parm(path, values)
                rewrites.append(time.perf_counter() - t0)
        finally:
            os.close(fd)
    return {
        "param_journal_append_ms": round(statistics.median(appends) * 1e3, 3),
        "param_atomic_write_ms": round(statistics.median(rewrites) * 1e3, 3),
    }


def burst_loop_ms(burst: int = 100, repeats: int = 5) -> float:
    """The main thread's time for a burst of ``burst`` PARAM_SETs in a real Service (in this
    process, real UDP): reading, checking and recording them, then sending their echoes —
    the loop time a burst takes from the lockstep (the fsyncs run on the writer thread, and
    the waits for them are not counted). Median of ``repeats`` bursts."""
    from autopilot.params import make_registry
    from autopilot.service.service import Service

    rng = random.Random(7)
    settable = _settable(make_registry())
    times: list[float] = []
    gcs_port = _free_udp_port()
    with tempfile.TemporaryDirectory() as d:
        svc = Service(f"udpin:127.0.0.1:{_free_udp_port()}", [f"udpin:127.0.0.1:{gcs_port}"],
                      SYSID, Path(d))  # fmt: skip
        gcs = Gcs(gcs_port)
        try:
            for _ in range(repeats):
                for _ in range(burst):
                    name, lo, hi, integer = rng.choice(settable)
                    gcs.param_set(name, _random_value(rng, lo, hi, integer))
                busy_s, echoes = 0.0, 0
                deadline = time.monotonic() + 10.0
                while echoes < burst and time.monotonic() < deadline:
                    t0 = time.perf_counter()
                    svc.serve_ground()
                    svc.send_param_echoes(time.monotonic())
                    busy_s += time.perf_counter() - t0
                    echoes += sum(m.get_type() == "PARAM_VALUE" for m in gcs.recv(0.001))  # type: ignore[attr-defined]
                times.append(busy_s * 1e3)
        finally:
            gcs.close()
            svc.close()
    return round(statistics.median(times), 3)


def set_figures(
    sim_seconds: float = 5.0, burst: int = 100, loop_repeats: int = 5
) -> dict[str, float]:
    """``param_set_durable_ms`` (single sets, one at a time) and ``param_burst_late_steps_pct``
    (``burst`` sets at once every second) against a paced SITL pair."""
    from autopilot.params import make_registry
    from sim.bench_sitl import _processes, _sim_figures

    rng = random.Random(6)
    settable = _settable(make_registry())
    rtts: list[float] = []
    with _processes(400.0, "1", sim_seconds) as (_ap, sim, gcs_port):
        gcs = Gcs(gcs_port)
        try:
            deadline = time.monotonic() + 20.0
            while time.monotonic() < deadline:  # up, and its sim attached
                gcs.send(mavlink.MAVLink_param_request_read_message(SYSID, 1, b"", 0))
                if any(m.get_type() == "PARAM_VALUE" for m in gcs.recv(0.05)):
                    break
            end = time.monotonic() + sim_seconds - 0.5
            next_burst = time.monotonic() + 0.5
            while time.monotonic() < end and sim.poll() is None:
                if time.monotonic() >= next_burst:
                    next_burst += 1.0
                    for _ in range(burst):
                        name, lo, hi, integer = rng.choice(settable)
                        gcs.param_set(name, _random_value(rng, lo, hi, integer))
                    gcs.recv(0.2)  # the echoes
                    continue
                name, lo, hi, integer = rng.choice(settable)
                v = _random_value(rng, lo, hi, integer)
                t0 = time.perf_counter()
                gcs.param_set(name, v)
                got = False
                t_end = time.monotonic() + 1.0
                while not got and time.monotonic() < t_end:
                    got = any(m.get_type() == "PARAM_VALUE" and m.param_id == name
                              for m in gcs.recv(0.1))  # fmt: skip
                if got:
                    rtts.append((time.perf_counter() - t0) * 1e3)
                time.sleep(0.02)
        finally:
            gcs.close()
        out, _ = sim.communicate(timeout=sim_seconds * 10 + 60)
    run = _sim_figures(out)
    return {
        "param_burst_loop_ms": burst_loop_ms(burst, loop_repeats),
        "param_set_durable_ms": round(statistics.median(rtts), 3) if rtts else float("nan"),
        "param_burst_late_steps_pct": round(100.0 * run["late_steps"] / max(run["steps"], 1), 3),
    }
