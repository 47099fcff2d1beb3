"""A one-line text field whose editing keys act in the order they were typed.

Textual's Input edits by bindings (backspace, C-u, C-w, enter, …), and a widget's bindings run
only once the key has bubbled back up to the app, while printable keys are inserted on arrival:
typed fast (one read of the terminal), ``C-u saved.parm`` lost ``sa`` (C-u ran after them) and
``Backspace Backspace 4 Enter`` sent ``''``. Here the field runs its own bindings as each key
arrives, so the text is exactly what was typed; and Enter hands the text over at once
(``submit_now(field, value)`` of its screen, else of the app, when they have one and it returns
True) rather than by a message that the keys typed after it would overtake (``:mode⏎:param
diff⏎`` typed in one go is two commands).
"""

from __future__ import annotations

from textual import events
from textual.widgets import Input


class TypedInput(Input):
    async def _on_key(self, event: events.Key) -> None:
        bindings = self._bindings.key_to_bindings.get(event.key, ())
        if bindings:
            event.stop()
            event.prevent_default()  # not again at the app
            await self.app.run_action(bindings[0].action, self)
            return
        await super()._on_key(event)

    async def action_submit(self) -> None:
        for owner in (self.screen, self.app):
            now = getattr(owner, "submit_now", None)
            if now is not None and now(self, self.value):
                return
        await super().action_submit()
