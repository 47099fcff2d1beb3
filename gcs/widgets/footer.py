"""The footer: the keys that fit, the most important first, ``q quit`` always (README "The
ground station"). Textual's footer shows every key in a row and lets the last ones slide under
its right-docked command-palette key (``q quit`` lost at 80 columns, a stray letter after
``^p palette``); this one picks the keys that fit the width and redraws when it changes.

Order: the screen's own keys (``esc back`` first), then the app's in ``FOOTER_PRIORITY``
order (a class attribute of the app: actions, most important first; others after, as bound),
then ``^p palette``; ``quit`` sits at the right end whatever the width."""

from __future__ import annotations

from textual.app import ComposeResult
from textual.binding import Binding
from textual.widgets import Footer
from textual.widgets._footer import FooterKey

QUIT_ACTION = "quit"
KEY_GAP = 1  # the compact footer's margin after each key


def key_cells(key_display: str, description: str) -> int:
    """Columns a compact footer key takes: ``A arm`` and its gap."""
    return len(key_display) + (1 + len(description) if description else 0) + KEY_GAP


def pick_keys(items: list[tuple[str, int]], width: int, pinned: int) -> list[str]:
    """The keys (name, cells), in priority order, that fit ``width`` beside ``pinned`` cells
    kept for the pinned key: stop at the first that does not fit (the order is the priority,
    so a smaller key further on is not worth more than a larger one before it)."""
    room = width - pinned
    shown = []
    for name, cells in items:
        if cells > room:
            break
        shown.append(name)
        room -= cells
    return shown


class KeyFooter(Footer):
    """See module."""

    DEFAULT_CSS = """
    KeyFooter FooterKey.-quit { dock: right; margin-right: 0; padding-right: 1; }
    """

    def __init__(self, show_command_palette: bool = True) -> None:
        super().__init__(compact=True, show_command_palette=show_command_palette)
        self._width = 0
        self.composed_width = -1  # the width the keys shown were picked for (-1: not yet)

    def compose(self) -> ComposeResult:
        if not self._bindings_ready:
            return
        app = self.app
        priority = list(getattr(app, "FOOTER_PRIORITY", ()))
        own: list[tuple[Binding, bool, str]] = []
        shared: list[tuple[Binding, bool, str]] = []
        seen: set[str] = set()
        quit_key = None
        for node, binding, enabled, tooltip in self.screen.active_bindings.values():
            if not binding.show or binding.action in seen:
                continue
            seen.add(binding.action)
            if binding.action == QUIT_ACTION:
                quit_key = (binding, enabled, tooltip)
            else:
                (shared if node is app else own).append((binding, enabled, tooltip))
        rank = {a: i for i, a in enumerate(priority)}
        shared.sort(key=lambda b: rank.get(b[0].action, len(rank)))
        ordered = own + shared
        if self.show_command_palette and app.ENABLE_COMMAND_PALETTE:
            palette = self.screen.active_bindings.get(app.COMMAND_PALETTE_BINDING)
            if palette is not None:
                ordered.append((palette.binding, palette.enabled, palette.tooltip))
        cells = [(str(i), key_cells(app.get_key_display(b), b.description))
                 for i, (b, _, _) in enumerate(ordered)]  # fmt: skip
        pinned = 0
        if quit_key is not None:  # its padding takes the place of the gap
            pinned = key_cells(app.get_key_display(quit_key[0]), quit_key[0].description)
        width = self.size.width or app.size.width
        self.composed_width = width
        shown = {int(i) for i in pick_keys(cells, width, pinned)}
        for i, (binding, enabled, tooltip) in enumerate(ordered):
            if i in shown:
                yield self._key(binding, enabled, tooltip)
        if quit_key is not None:
            yield self._key(*quit_key, classes="-quit")

    def _key(self, binding: Binding, enabled: bool, tooltip: str, classes: str = "") -> FooterKey:
        return FooterKey(binding.key, self.app.get_key_display(binding), binding.description,
                         binding.action, disabled=not enabled, tooltip=tooltip,
                         classes=classes).data_bind(compact=Footer.compact)  # fmt: skip

    @property
    def settled(self) -> bool:
        """The keys shown were picked for the width the footer has now."""
        return self.composed_width == (self.size.width or self.app.size.width)

    def on_resize(self) -> None:
        if self.size.width != self._width:
            self._width = self.size.width
            self.call_after_refresh(self.recompose)
