"""A column of one-line rows that keeps the most important ones when it is short.

Each row has a priority (0 first); when the column has fewer lines than rows, the rows of the
lowest priority go first (the last of them first) and the rest keep their order. A new line on
the flight screen (a GPS fix, a countdown) is one more :class:`Row` with its priority."""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

from rich.text import Text
from textual.widget import Widget

MUST, HIGH, LOW = 0, 1, 2  # priorities: on screen at 60×20 / while there is room / extra


class Row(NamedTuple):
    priority: int
    text: Text


def fit_rows(rows: Sequence[Row], lines: int) -> list[Row]:
    """The rows shown in ``lines`` lines: by priority, then first come; in their order."""
    if len(rows) <= lines:
        return list(rows)
    ranked = sorted(range(len(rows)), key=lambda i: (rows[i].priority, i))
    keep = set(ranked[: max(0, lines)])
    return [r for i, r in enumerate(rows) if i in keep]


def join_rows(rows: Sequence[Row]) -> Text:
    return Text("\n").join(r.text for r in rows)


class StatusColumn(Widget):
    """Shows the :meth:`update` rows that fit its height (see module)."""

    # one row, one line (a wrapped row would push the last ones out): long rows end in "…"
    DEFAULT_CSS = "StatusColumn { height: auto; text-wrap: nowrap; text-overflow: ellipsis; }"

    def __init__(self, *, id: str | None = None) -> None:
        super().__init__(id=id)
        self.rows: tuple[Row, ...] = ()
        self._look: tuple = ()

    def update(self, rows: Sequence[Row]) -> None:
        look = tuple((r.priority, r.text.plain, tuple(r.text.spans), str(r.text.style))
                     for r in rows)  # fmt: skip
        if look != self._look:
            relayout = len(look) != len(self._look)  # height: auto follows the row count
            self.rows, self._look = tuple(rows), look
            self.refresh(layout=relayout)

    def render(self) -> Text:
        return join_rows(fit_rows(self.rows, self.content_size.height))

    def get_content_height(self, container, viewport, width: int) -> int:  # type: ignore[no-untyped-def]
        return len(self.rows)
