"""Helpers shared by the GCS tests that drive the app with Textual's Pilot: every wait is a
bounded poll of a condition; :func:`settle` is for a *duration* (what must not happen meanwhile,
a rate measured over a window), never for waiting on something."""

from __future__ import annotations

import asyncio
import time
from collections.abc import Awaitable, Callable
from typing import Any

from textual.pilot import Pilot

POLL_S = 0.05
MIN_WAIT_S = 15.0  # the least a wait_for waits before it fails


def run(body: Callable[[], Awaitable[None]]) -> None:
    asyncio.run(body())  # type: ignore[arg-type]


async def wait_for(
    pilot: Pilot[Any], cond: Callable[[], object], timeout_s: float = 5.0, what: str = ""
) -> None:
    """Let the app run until ``cond()`` is true; fail after ``timeout_s`` (at least
    ``MIN_WAIT_S``: a loaded machine is slow, and a wait that succeeds costs nothing more)
    saying ``what``."""
    timeout_s = max(timeout_s, MIN_WAIT_S)
    deadline = time.monotonic() + timeout_s
    while not cond():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what or cond}")
        await pilot.pause(POLL_S)


async def poll(pilot: Pilot[Any], cond: Callable[[], object], timeout_s: float) -> None:
    """Let the app run until ``cond()`` is true or ``timeout_s`` (at least ``MIN_WAIT_S``, as
    :func:`wait_for`) has passed, without failing: the caller asserts the condition itself
    afterwards (with its own message)."""
    deadline = time.monotonic() + max(timeout_s, MIN_WAIT_S)
    while not cond() and time.monotonic() < deadline:
        await pilot.pause(POLL_S)


async def settle(pilot: Pilot[Any], seconds: float) -> None:
    """Let the app run for ``seconds`` (a duration, not a condition)."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        await pilot.pause(POLL_S)


def list_drawn(app: Any) -> bool:
    """A pick list is the screen and has been drawn (keys typed before that are dropped by
    design, :mod:`gcs.picker`, an operator's and a Pilot's alike)."""
    from gcs.picker import PickList, SeenOptionList

    screen = app.screen
    lists = screen.query(SeenOptionList) if isinstance(screen, PickList) else ()
    return bool(lists) and lists.first().drawn_s is not None


async def open_list(pilot: Pilot[Any], key: str) -> None:
    """Press ``key``, which opens a pick list, and wait until the list is drawn."""
    await pilot.press(key)
    await wait_for(pilot, lambda: list_drawn(pilot.app), 2.0, f"the list {key!r} opens, drawn")
