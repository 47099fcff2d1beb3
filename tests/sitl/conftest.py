"""Helpers for tests over real processes and loopback sockets.

- :func:`free_udp_port`: a free UDP port on 127.0.0.1; :func:`alive`: a PID running (not a zombie);
  :func:`wait_until`: a bounded poll of a condition.
- ``procs`` fixture: ``procs.start(cmd, name)`` starts a command with :class:`subprocess.Popen`
  (stdout/stderr to files in ``tmp_path``); teardown ALWAYS kills every one still running by
  its PID (SIGKILL) and reaps it, whatever the test did.
- :class:`FakeAutopilot`: a minimal autopilot on the sim link (binds ``udpin``), answering each
  ``HIL_SENSOR`` with fixed controls (or controls computed from the sample) and keeping what it
  received; every wait has a timeout.
- ``cpu_hog`` fixture: one busy process per core for the length of a test (a loaded machine,
  made on purpose), each killed by PID at teardown.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import struct
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

from protocol.hil import ACTUATOR_FLAG_LOCKSTEP, MODE_FLAG_SAFETY_ARMED
from protocol.link import open_link
from quadpilot.sitl import API_PORT, GCS_PORT, SIM_PORT, ports_free

ROOT = Path(__file__).resolve().parents[2]
HOVER = 0.45  # motor command near hover for the F450 with a full pack (open loop)


def free_udp_port(host: str = "127.0.0.1") -> int:
    """A UDP port that was free a moment ago (prefer binding port 0 yourself: no race)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def free_tcp_port(host: str = "127.0.0.1") -> int:
    """A TCP port that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


SITL_BASES = (SIM_PORT, GCS_PORT, API_PORT)  # `quadpilot sitl -I N`: sim, GCS, API ports + 10·N
sitl_ports_free = ports_free  # every port of an instance can be bound right now


def wait_until(
    cond: Callable[[], object], what: str, timeout_s: float, poll_s: float = 0.05
) -> float:
    """Poll ``cond`` (another thread's or process's state: no event to wait on) until true;
    the time it took, or fail after ``timeout_s`` saying ``what``."""
    t0 = time.monotonic()
    deadline = t0 + timeout_s
    while not cond():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")
        time.sleep(poll_s)
    return time.monotonic() - t0


def poll_until(cond: Callable[[], object], timeout_s: float) -> bool:
    """Poll ``cond`` (a process table, a socket) until true or ``timeout_s``; its last value."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(0.05)  # bounded by the deadline
    return bool(cond())


def children(pid: int) -> list[int]:
    """The PIDs of a process's children (from /proc)."""
    kids: list[int] = []
    for task in Path(f"/proc/{pid}/task").glob("*/children"):
        kids += [int(x) for x in task.read_text().split()]
    return kids


@contextlib.contextmanager
def launch_sitl(state_dir: Path, *extra: str, instance: int | None = None):  # type: ignore[no-untyped-def]
    """``quadpilot sitl --no-gcs`` on a free instance (or ``instance``, e.g. the same vehicle
    again), with ``extra`` flags: yields (launcher process, instance, child PIDs); every one
    of them is killed by PID at the end."""
    from quadpilot.sitl import free_instance, ports_free

    if instance is None:
        try:
            instance = free_instance(seed=os.getpid())
        except RuntimeError:
            pytest.skip("no free SITL instance ports on loopback")
    elif not poll_until(lambda: ports_free(instance), 10.0):
        pytest.skip(f"SITL instance {instance}'s ports stayed busy")
    cmd = [sys.executable, "-m", "quadpilot.cli", "sitl", "--no-gcs", "-I", str(instance),
           "--state-dir", str(state_dir), *extra]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    kids: list[int] = []
    try:
        assert poll_until(lambda: len(children(proc.pid)) >= 2, 20.0), "children not started"
        kids = children(proc.pid)
        yield proc, instance, kids
    finally:
        if alive(proc.pid):  # children started so far, even when not both came up
            kids = [*kids, *(k for k in children(proc.pid) if k not in kids)]
        for pid in [proc.pid, *kids]:
            if alive(pid):
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGKILL)
        proc.wait(timeout=10)


@pytest.fixture
def sitl(tmp_path):  # type: ignore[no-untyped-def]
    with launch_sitl(tmp_path) as launched:
        yield launched


@pytest.fixture(scope="module")
def module_sitl(tmp_path_factory: pytest.TempPathFactory):  # type: ignore[no-untyped-def]
    """One ``quadpilot sitl --no-gcs --speedup max`` shared by a whole test module."""
    with launch_sitl(tmp_path_factory.mktemp("state"), "--speedup", "max") as launched:
        yield launched


@dataclass
class VehicleWindow:
    """A window of ``seconds`` on the vehicle's clock, read off the ``time_boot_ms`` of the
    messages received (in order, on one link): :meth:`done` is true at the first message
    stamped ``seconds`` after the first stamped one. Counts taken inside it do not depend on how
    fast the machine runs the lockstep."""

    seconds: float
    start_ms: int | None = None
    last_ms: int | None = None

    def done(self, m: Any) -> bool:
        t = getattr(m, "time_boot_ms", None)
        if t is None:
            return False
        self.last_ms = t
        if self.start_ms is None:
            self.start_ms = t
        return t - self.start_ms >= self.seconds * 1e3


@dataclass
class Nth:
    """A stop rule for a receive loop: true at the ``n``-th message of type ``kind``."""

    kind: str
    n: int
    seen: int = 0

    def __call__(self, m: Any) -> bool:
        self.seen += m.get_type() == self.kind
        return self.seen >= self.n


def alive(pid: int) -> bool:
    """``pid`` exists and is not a zombie (an exited child not reaped yet is not alive)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def sim_command(port: int, *args: str) -> list[str]:
    return [sys.executable, "-m", "sim", "--out", f"udpout:127.0.0.1:{port}", *args]


@dataclass
class Proc:
    popen: subprocess.Popen
    out_path: Path
    err_path: Path

    @property
    def pid(self) -> int:
        return self.popen.pid

    def wait(self, timeout: float) -> int:
        return self.popen.wait(timeout=timeout)

    def stdout(self) -> str:
        return self.out_path.read_text()

    def stderr(self) -> str:
        return self.err_path.read_text()

    def summary(self) -> dict[str, str]:
        """The ``key=value`` fields of the sim's last ``sim: t=…`` line."""
        lines = [ln for ln in self.stdout().splitlines() if ln.startswith("sim: t=")]
        assert lines, f"no summary line; stdout={self.stdout()!r} stderr={self.stderr()!r}"
        return dict(w.split("=", 1) for w in lines[-1].split()[1:] if "=" in w)


class Procs:
    def __init__(self, tmp: Path) -> None:
        self.tmp = tmp
        self.started: list[Proc] = []

    def start(self, cmd: Sequence[str], name: str = "proc", **kw: Any) -> Proc:
        out, err = self.tmp / f"{name}.out", self.tmp / f"{name}.err"
        with open(out, "wb") as fo, open(err, "wb") as fe:
            env = {**os.environ, "PYTHONPATH": str(ROOT)}
            p = subprocess.Popen(list(cmd), stdout=fo, stderr=fe, cwd=ROOT, env=env, **kw)
        proc = Proc(p, out, err)
        self.started.append(proc)
        return proc

    def kill_all(self) -> None:
        for proc in self.started:
            p = proc.popen
            if p.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(p.pid, signal.SIGKILL)
            with contextlib.suppress(subprocess.TimeoutExpired):  # SIGKILL'd: cannot hang
                p.wait(timeout=10)


@pytest.fixture
def procs(tmp_path: Path):
    ps = Procs(tmp_path)
    try:
        yield ps
    finally:
        ps.kill_all()


@pytest.fixture(scope="module")
def state_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A state directory shared by a module's tests (and its ``rig``)."""
    return tmp_path_factory.mktemp("state")


def rig_fixture(rig_cls: Callable[[Path, Path], Any]) -> Any:
    """A module-scoped ``rig`` fixture: ``rig_cls(state_dir, logdir)``, closed at teardown."""

    @pytest.fixture(scope="module")
    def rig(state_dir: Path, tmp_path_factory: pytest.TempPathFactory):
        r = rig_cls(state_dir, tmp_path_factory.mktemp("logs"))
        try:
            yield r
        finally:
            r.close()

    return rig


@dataclass
class FakeAutopilot:
    """Plays the autopilot: binds ``url`` (default a free port, see :attr:`port`), answers
    samples."""

    url: str = "udpin:127.0.0.1:0"
    controls: Sequence[float] = (HOVER, HOVER, HOVER, HOVER)
    answer: Callable[[Any], bool] = lambda msg: True  # answer this HIL_SENSOR?
    control_law: Callable[[Any], Sequence[float]] | None = None  # HIL_SENSOR -> controls
    link: Any = None
    sensor_times: list[int] = field(default_factory=list)
    received: dict[str, list] = field(default_factory=dict)
    answers: int = 0

    def __post_init__(self) -> None:
        self.link = open_link(self.url, 1, 1)
        self.sock: socket.socket = self.link.port
        self.sock.setblocking(False)
        self.peer: tuple | None = None

    @property
    def port(self) -> int:
        return self.sock.getsockname()[1]

    def close(self) -> None:
        self.link.close()

    def send(self, msg: Any) -> None:
        assert self.peer is not None, "no sim heard yet"
        self.sock.sendto(msg.pack(self.link.mav), self.peer)

    def reply(
        self, time_usec: int, flags: int = ACTUATOR_FLAG_LOCKSTEP, controls: Sequence[float] = ()
    ) -> None:
        controls = controls or self.controls
        c = [*controls, *([0.0] * (16 - len(controls)))]
        m = self.link.mav.hil_actuator_controls_encode(time_usec, c, MODE_FLAG_SAFETY_ARMED, flags)
        self.send(m)
        self.answers += 1

    def pump(self, until: Callable[[], bool], timeout: float) -> None:
        """Receive (and answer samples) until ``until()`` or ``timeout`` s; fail on timeout."""
        import select

        end = time.monotonic() + timeout
        mav = self.link.mav
        while not until():
            left = end - time.monotonic()
            if left <= 0:
                raise AssertionError(f"timed out after {timeout} s (got {self.counts()})")
            if not select.select((self.sock,), (), (), min(left, 0.1))[0]:
                continue
            try:
                data, self.peer = self.sock.recvfrom(4096)
            except BlockingIOError:
                continue
            for m in mav.parse_buffer(data) or ():
                kind = m.get_type()
                self.received.setdefault(kind, []).append(m)
                if kind == "HIL_SENSOR":
                    self.sensor_times.append(m.time_usec)
                    if self.answer(m):
                        law = self.control_law
                        self.reply(m.time_usec, controls=law(m) if law else ())

    def counts(self) -> dict[str, int]:
        return {k: len(v) for k, v in self.received.items()}


HOG_S = 300.0  # a hog stops by itself after this long, whatever happens to the test
_HOG_CODE = (
    "import time\n"
    f"end = time.monotonic() + {HOG_S}\n"
    "while time.monotonic() < end:\n"
    "    sum(i * i for i in range(10_000))\n"
)


@pytest.fixture
def cpu_hog(procs: Procs) -> list[Proc]:
    """Every core kept busy by another process while the test runs (killed by PID after it)."""
    hogs = [
        procs.start([sys.executable, "-c", _HOG_CODE], name=f"hog{i}")
        for i in range(len(os.sched_getaffinity(0)))
    ]
    wait_until(lambda: all(_running(h.pid) for h in hogs), "the CPU hogs running", 30.0)
    return hogs


def _running(pid: int) -> bool:
    """``pid`` has used CPU time (past its start-up, on the CPU)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return False
    return fields[0] in ("R", "S") and int(fields[11]) > 5  # utime > 5 clock ticks


@pytest.fixture
def autopilot():
    ap = FakeAutopilot()
    try:
        yield ap
    finally:
        ap.close()


_HIL_SENSOR_ID = 107


def fast_responder(port: int, stop_after_s: float, controls: Sequence[float] = (HOVER,) * 4):
    """The fast responder for speed measurements: raw socket, no pymavlink on the hot path
    (reads ``time_usec`` straight from a ``HIL_SENSOR`` datagram, frames the answer with
    :class:`protocol.fastframe.Framer`). Returns the number of answers once the sim is silent for
    ``stop_after_s``."""
    import select

    from protocol.fastframe import Framer
    from protocol.link import mavutil

    link = open_link(f"udpin:127.0.0.1:{port}", 1, 1)
    sock = link.port
    sock.setblocking(False)
    framer = Framer(link.mav, mavutil.mavlink.MAVLink_hil_actuator_controls_message)
    c = [*controls, *([0.0] * (16 - len(controls)))]
    q = struct.Struct("<Q")
    pad = bytes(8)
    n = 0
    poll = select.poll()
    poll.register(sock.fileno(), select.POLLIN)
    try:
        while poll.poll(stop_after_s * 1000):
            while True:
                try:
                    data, peer = sock.recvfrom(4096)
                except BlockingIOError:
                    break
                if data[7] == _HIL_SENSOR_ID and data[8] == 0 and data[9] == 0:
                    t = q.unpack((data[10:18] + pad)[:8])[0]
                    sock.sendto(framer.frame(t, ACTUATOR_FLAG_LOCKSTEP, *c, 128), peer)
                    n += 1
    finally:
        link.close()
    return n
