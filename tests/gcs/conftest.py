"""Fixtures for the GCS tests against test vehicles (:mod:`tests.gcs.vehicles`): a free UDP
port for the GCS, vehicles and ground stations that are always stopped, even on a failure; and
``sitl``, our own vehicle as real autopilot and sim processes."""

from __future__ import annotations

import contextlib
import socket
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from tests.gcs.vehicles import TestVehicle
from tests.sitl.conftest import (
    Procs,
    free_udp_port,
    procs,  # noqa: F401  (processes killed by PID at teardown)
)

SITL_SPEEDUP = "2"  # the vehicle clock runs twice as fast as the wall: shorter tests
PILOT_IDLE_MAX_S = 0.05  # the most a Pilot "wait for idle" waits (Textual's default: 1 s)


@pytest.fixture(autouse=True)
def pilot_keys_do_not_wait_on_cpu(monkeypatch: pytest.MonkeyPatch) -> None:
    """A Pilot key press waits (twice a key) for the *process* to look idle by its CPU time,
    sleeping 20 ms at a time, up to 1 s. The test vehicles and the link run as threads of the
    test's process and stream all the time, so it never looks idle: every key cost ~2 s (a
    typed command line 30-45 s). Capped at 50 ms, a key takes 40-120 ms, a typist's pace.
    Order does not need more: keys are queued in order and a press ends when the screen has
    processed every event queued (Pilot's ``_wait_for_screen``); a key meant for a screen or
    dialog that an earlier key opens is pressed once it is up, and the tests then wait on
    conditions."""
    import textual.app
    from textual._wait import wait_for_idle

    async def capped(min_sleep: float = 0.0, max_sleep: float = 1.0) -> None:
        await wait_for_idle(min_sleep, min(max_sleep, PILOT_IDLE_MAX_S))

    monkeypatch.setattr(textual.app, "wait_for_idle", capped)


@pytest.fixture
def gcs_port() -> int:
    """A UDP port on 127.0.0.1 that was free a moment ago (the GCS binds it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture
def make_vehicle(gcs_port: int) -> Iterator[Callable[..., TestVehicle]]:
    """``make_vehicle(identity, **kw)`` → a started :class:`TestVehicle` sending to the GCS."""
    started: list[TestVehicle] = []

    def make(identity: str, **kw: Any) -> TestVehicle:
        v = TestVehicle(identity, gcs_port, **kw)
        started.append(v)
        return v.start()

    yield make
    for v in started:
        v.stop()
    assert not [v for v in started if v.alive], "a vehicle thread did not stop"
    errors = [v.error for v in started if v.error is not None]
    assert not errors, f"vehicle thread failed: {errors!r}"


@pytest.fixture
def make_app(gcs_port: int, tmp_path: Path) -> Iterator[Callable[[], Any]]:
    """``make_app()`` → the GCS app on ``udpin:127.0.0.1:PORT`` logging under ``tmp_path``;
    its link is stopped at teardown even when the app never ran or a test failed."""
    from gcs.app import build_app

    apps: list[Any] = []

    def make() -> Any:
        app = build_app(f"udpin:127.0.0.1:{gcs_port}", tmp_path)
        apps.append(app)
        return app

    yield make
    for app in apps:
        with contextlib.suppress(RuntimeError):  # a link thread never started cannot be joined
            app.link.stop()
        if app.link.tlog is not None:
            app.link.tlog.close()


@pytest.fixture
def sitl(tmp_path: Path) -> Iterator[int]:
    """Our vehicle, real: the autopilot service and the sim as processes on free loopback
    ports (state dir ``tmp_path``); yields the GCS port the autopilot sends to. Every process
    is killed by PID at the end, whatever happens."""
    started = Procs(tmp_path)
    sim_port, gcs_port = free_udp_port(), free_udp_port()
    py = sys.executable
    try:
        started.start([py, "-m", "autopilot.service", "--sim", f"udpin:127.0.0.1:{sim_port}",
                     "--out", f"udpout:127.0.0.1:{gcs_port}", "--state-dir", str(tmp_path)],
                    "autopilot")  # fmt: skip
        started.start([py, "-m", "sim", "--out", f"udpout:127.0.0.1:{sim_port}",
                     "--speedup", SITL_SPEEDUP], "sim")  # fmt: skip
        yield gcs_port
    finally:
        started.kill_all()
