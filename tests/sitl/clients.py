"""Real ground clients the SITL tests drive: MAVProxy (from PyPI) as a console, and the MAVSDK
server that MAVSDK-Python starts; each stopped by PID whatever the test did."""

from __future__ import annotations

import contextlib
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

MAVPROXY = Path(sys.executable).parent / "mavproxy.py"


class Console:
    """A subprocess's stdout read by a thread into a queue; ``expect`` waits for a pattern."""

    def __init__(self, proc: subprocess.Popen) -> None:
        import queue
        import threading

        self.proc = proc
        self.lines: queue.Queue[str] = queue.Queue()
        self.seen: list[str] = []
        self.thread = threading.Thread(target=self._read, daemon=True)
        self.thread.start()  # ends at EOF, once MAVProxy has gone: joined in the test's finally

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.put(line)

    def send(self, text: str) -> None:
        self.proc.stdin.write(text + "\n")
        self.proc.stdin.flush()

    def expect(self, pattern: str, timeout_s: float) -> str:
        import queue
        import re

        rx = re.compile(pattern)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            try:
                line = self.lines.get(timeout=max(0.01, deadline - time.monotonic()))
            except queue.Empty:
                break
            self.seen.append(line)
            if rx.search(line):
                return line
        raise AssertionError(f"no {pattern!r} within {timeout_s} s; MAVProxy said:\n"
                             + "".join(self.seen[-40:]))  # fmt: skip


@contextlib.contextmanager
def mavproxy(port: int, cwd: Path) -> Iterator[Console]:
    """MAVProxy on ``udpin:127.0.0.1:PORT``, its console read by a thread; killed at the end."""
    cmd = [sys.executable, str(MAVPROXY), "--master", f"udpin:127.0.0.1:{port}", "--nodtr"]
    mp = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                          stderr=subprocess.STDOUT, text=True, cwd=cwd, bufsize=1)  # fmt: skip
    con = Console(mp)
    try:
        yield con
    finally:
        if mp.poll() is None:
            mp.kill()
        mp.wait(timeout=10)
        con.thread.join(timeout=10)


def stop_mavsdk_server(drone: object) -> None:
    """Kill the mavsdk_server a MAVSDK ``System.connect()`` started (if it did)."""
    server = getattr(drone, "_server_process", None)
    if server is not None and server.poll() is None:
        server.kill()
        server.wait(timeout=10)


async def until(stream, cond, timeout_s: float):  # type: ignore[no-untyped-def]
    """The first item of a MAVSDK telemetry stream ``cond`` accepts, within ``timeout_s``."""
    import asyncio

    async def scan():  # type: ignore[no-untyped-def]
        async for item in stream:
            if cond(item):
                return item
        return None

    return await asyncio.wait_for(scan(), timeout_s)


async def arm_with_retries(drone, action_error: type[Exception], attempts: int = 60) -> None:  # type: ignore[no-untyped-def]
    """MAVSDK ``action.arm()`` until the vehicle accepts (its pre-arm checks pass once the
    estimate settles), bounded in count."""
    import asyncio

    for _attempt in range(attempts):
        try:
            await drone.action.arm()
            return
        except action_error:
            await asyncio.sleep(0.5)  # a retry interval
    await drone.action.arm()  # the last try raises with the vehicle's reason
