"""The flight screen's panels at 80×24 (the app fed by hand, no network)."""

from __future__ import annotations

import asyncio

from textual.widgets import RichLog

from tests.gcs.fed_app import fed_app


def test_long_messages_wrap_inside_the_log_at_80_columns() -> None:
    """A message longer than the log's width wraps onto more lines: no word is lost off the
    right edge (RichLog's default minimum width is 78 columns, wider than this panel)."""
    app = fed_app()
    words = [f"word{i}" for i in range(30)]

    async def body() -> None:
        async with app.run_test(size=(80, 24)) as pilot:
            app.note(" ".join(words))
            app.refresh_view()
            await pilot.pause(0.2)
            log = app.screen.query_one(RichLog)
            width = log.scrollable_content_region.width
            lines = [strip.text for strip in log.lines]
            assert all(len(line.rstrip()) <= width for line in lines), (width, lines)
            shown = " ".join(lines)
            assert all(w in shown for w in words), shown

    asyncio.run(body())


def test_link_line_names_the_vehicle_at_80_columns() -> None:
    app = fed_app()

    async def body() -> None:
        async with app.run_test(size=(80, 24)) as pilot:
            app.refresh_view()
            await pilot.pause(0.1)
            text = str(app.screen.query_one("#link").text)
            assert "#1 quad ArduPilot" in text and "msg/s" in text and "loss" in text
            assert len(text) <= 80

    asyncio.run(body())


def test_a_panel_repaints_when_only_the_style_changes() -> None:
    """The same words turning from green (accepted) to red (refused) must be shown: rich's
    Text == ignores the base style."""
    from rich.text import Text
    from textual.app import App, ComposeResult

    from gcs.widgets.panel import TextPanel

    class One(App):
        def compose(self) -> ComposeResult:
            yield TextPanel(id="p")

    app = One()

    async def body() -> None:
        async with app.run_test(size=(40, 3)) as pilot:
            panel = app.query_one(TextPanel)
            panel.update(Text("arm: done", style="green"))
            await pilot.pause(0.05)
            panel.update(Text("arm: done", style="bold red"))
            assert str(panel.render().style) == "bold red"

    asyncio.run(body())
