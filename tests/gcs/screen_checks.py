"""What a terminal shows, checked as text (for the layout tests and the snapshot tests: a
snapshot updated without looking still fails these). See README "The ground station" and
gcs/layout.py for what must stay on screen."""

from __future__ import annotations

import re
from typing import Any

from textual.screen import ModalScreen

from gcs.widgets.footer import KeyFooter

ALT = re.compile(r"alt\s+\d+\.\d+ m")
SIZES = [(60, 20), (80, 24), (160, 48)]  # the snapshot sizes (README "The ground station")


async def settled(pilot: Any, pause_s: float = 0.2) -> None:
    """Refresh the screens, then wait (bounded) until every footer has picked its keys for
    its width: a footer recomposes after a resize, later on a loaded machine."""
    app = pilot.app
    app.refresh_view()
    await pilot.pause(pause_s)
    shown = [app.screen]
    if isinstance(app.screen, ModalScreen) and len(app.screen_stack) > 1:
        shown.append(app.screen_stack[-2])  # a dialog: the footer is the screen's under it
    for _ in range(100):  # 100 × 50 ms at most
        footers = [f for s in shown for f in s.query(KeyFooter)]
        if all(f.settled for f in footers):  # (a screen without one: nothing to wait for)
            break
        await pilot.pause(0.05)
    for _ in range(100):  # and until the terminal shows it (drawn later on a loaded machine)
        app.refresh_view()
        await pilot.pause(0.05)
        if not footers or screen_lines(app)[-1].strip():
            break


def size_id(size: tuple[int, int]) -> str:
    return f"{size[0]}x{size[1]}"


def screen_lines(app: Any) -> list[str]:
    """The terminal's lines as shown (a dialog with its screen under it), not what the
    widgets hold: a panel hidden by a narrow layout or pushed off screen is not here."""
    return ["".join(seg.text for seg in strip).rstrip()
            for strip in app.screen._compositor.render_strips()]  # fmt: skip


def assert_essentials(text: str, last_message: str = "Battery low: 14.0") -> None:
    """Armed state, mode, altitude, battery, link and the last message (the fed vehicle's,
    tests/gcs/fed_app.py), all on screen."""
    assert "ARMED" in text and "ALT_HOLD" in text, text
    assert ALT.search(text), text
    assert "15.8 V" in text, text
    assert "hb 0.0 s" in text, text
    assert last_message in text, text


def assert_footer(lines: list[str], width: int) -> None:
    """``q quit`` ends the last line, nothing after it (no stray letter), nothing clipped."""
    footer = lines[-1]
    assert footer.endswith("q quit"), footer
    assert len(footer) <= width and "▏" not in footer, footer
