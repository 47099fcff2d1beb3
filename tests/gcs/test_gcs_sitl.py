"""The GCS flies our own vehicle: Textual Pilot against real sim + autopilot processes over
loopback (the ``sitl`` fixture of tests/gcs/conftest.py: free ports; every process killed by
PID at the end, whatever happens).

One flight, as an operator would: wait for the vehicle and its parameters, arm with the sticks
at idle, ALT_HOLD by its mode key, climb on the throttle key held and see the altitude rise,
hold (the key let go: mid-stick), change a gain and see it confirmed by the vehicle, come down
on the throttle key held, land and disarm.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from pathlib import Path

import pytest

from gcs.app import GcsApp, build_app
from protocol.ground.param_client import CONFIRMED
from tests.gcs import pilot_helpers


async def wait_for(pilot, cond: Callable[[], bool], what: str, timeout_s: float = 20.0) -> None:
    await pilot_helpers.wait_for(pilot, cond, timeout_s, what)  # 20 s unless told


def _vehicle(app: GcsApp):
    with app.link.lock:
        return app.link.state.vehicle


def test_fly_our_vehicle_from_the_keyboard(sitl: int, tmp_path: Path) -> None:
    app = build_app(f"udpin:127.0.0.1:{sitl}", tmp_path)

    async def flight() -> None:
        async with app.run_test(size=(80, 24)) as pilot:
            await wait_for(pilot, lambda: _vehicle(app) is not None, "a heartbeat")
            v = _vehicle(app)
            await wait_for(pilot, lambda: app.params.complete, "the parameter download")
            assert len(app.params) > 50
            assert app.params.get("ANG_RLL_P").default is not None  # ours: declarations known
            await wait_for(pilot, lambda: v.modes.complete, "AVAILABLE_MODES")
            names = [e.name for e in app.mode_entries()]
            assert names[:3] == ["STABILIZE", "ALT_HOLD", "ACRO"]

            # arm: sticks at idle first (the vehicle needs pilot input), then A
            await pilot.press("s")
            await wait_for(pilot, lambda: v.prearm_ok is True, "pre-arm checks")
            await pilot.press("A")
            await wait_for(pilot, lambda: v.armed, "armed")
            assert "ACCEPTED" in str(app._message)

            # ALT_HOLD on its key, then climb with the throttle key held (a climb rate there)
            await pilot.press("2")
            await wait_for(pilot, lambda: v.mode_name == "ALT_HOLD", "ALT_HOLD")
            await wait_for(pilot, lambda: app.sticks.climb_rate, "the climb-rate throttle")

            async def hold(key: str, done: Callable[[], bool], what: str) -> None:
                for _ in range(300):  # held as a key repeat holds it, however slow
                    if done():
                        return
                    await pilot.press(key)
                    await pilot.pause(0.1)
                raise AssertionError(f"never {what}")

            await hold("w", lambda: v.alt_m > 1.0, "climbed above 1 m")
            await wait_for(pilot, lambda: app.sticks.values(app.link.clock())[3] == 0.5,
                           "the throttle back at mid-stick: hold the height")  # fmt: skip
            await wait_for(pilot, lambda: v.in_air, "in the air (EXTENDED_SYS_STATE)")

            # a gain change, confirmed only by the vehicle's echo
            await pilot.press("colon")
            await pilot.press(*"param set ANG_RLL_P 5.5")
            await pilot.press("enter")
            await wait_for(
                pilot,
                lambda: (c := app.params.last_change()) is not None and c.state == CONFIRMED,
                "the gain change confirmed",
            )
            assert app.params.get("ANG_RLL_P").value == pytest.approx(5.5)

            # a roll on the arrow key tilts the vehicle, and springs back
            async def roll_right() -> bool:  # held as a key repeat holds it, however slow
                await pilot.press("right")
                return v.roll_deg > 5.0

            for _ in range(100):
                if await roll_right():
                    break
                await pilot.pause(0.1)
            assert v.roll_deg > 5.0, "never rolled right"
            await wait_for(pilot, lambda: abs(v.roll_deg) < 3.0, "back to level")

            # come down: s held until it lands, disarm (on the ground: no question asked)
            await hold("s", lambda: not v.in_air, "landed")
            if v.armed:
                await pilot.press("D")
                await wait_for(pilot, lambda: not v.armed, "disarmed")
            await pilot.press("x")  # hand the sticks back
            assert not app.sticks.active

    asyncio.run(flight())
    logs = list((tmp_path / "logs").rglob("*.tlog"))
    assert logs and logs[0].stat().st_size > 10_000  # the session was recorded
