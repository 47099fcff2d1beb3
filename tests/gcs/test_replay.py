"""``quadpilot gcs --replay FILE``: a recorded session played back into the same screens."""

from __future__ import annotations

import asyncio
import subprocess
import sys
import time
from pathlib import Path

from gcs.app import build_app
from protocol.ground.tlog import TlogWriter
from tests.gcs.fed_app import MAV, vehicle_messages

ROOT = Path(__file__).resolve().parents[2]


def _record(path_dir: Path, repeats: int = 20) -> Path:
    with TlogWriter.open(path_dir, prefix="") as w:
        t_us = 1_700_000_000_000_000
        for _ in range(repeats):
            for msg in vehicle_messages():
                w.write(bytes(msg.pack(MAV)), t_us)
                t_us += 5_000
        return w.path


def test_replay_shows_the_recorded_vehicle(tmp_path: Path) -> None:
    log = _record(tmp_path / "logs")
    app = build_app("", tmp_path, replay=log, speed=0.0)

    async def body() -> None:
        async with app.run_test(size=(80, 24)) as pilot:
            deadline = time.monotonic() + 10.0
            while app.link.status != "replay finished" and time.monotonic() < deadline:
                await pilot.pause(0.05)
            app.refresh_view()
            await pilot.pause(0.1)
            v = app.link.state.vehicle
            assert v is not None and v.mode_name == "ALT_HOLD" and v.armed
            assert abs(v.roll_deg - 12.03) < 0.1
            assert app.link.read_only
            assert not app.link.send(lambda mav: None)  # nothing is ever sent in a replay
            await pilot.press("A")  # arming in a replay: nothing to send to
            await pilot.pause(0.2)
            assert app.link.state.link.received == 20 * len(vehicle_messages())

    asyncio.run(body())
    assert list((tmp_path / "logs").glob("*.tlog")) == [log]  # a replay records nothing new


def test_replay_of_a_missing_file_is_a_clear_error(tmp_path: Path) -> None:
    r = subprocess.run(
        [sys.executable, "-m", "quadpilot.cli", "gcs", "--replay", str(tmp_path / "no.tlog")],
        capture_output=True, text=True, timeout=60, cwd=ROOT, check=False,
    )  # fmt: skip
    assert r.returncode == 2
    assert "no such log file" in r.stderr and "Traceback" not in r.stderr
