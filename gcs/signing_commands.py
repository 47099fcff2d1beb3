"""What the ':signing' verbs do (parsed by :mod:`gcs.cmdline_signing`): the key goes to the
app's link (:meth:`protocol.ground.link.GcsLink.set_signing` / ``setup_signing``)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from gcs.cmdline_signing import (
    SigningAction,
    SigningKey,
    SigningOff,
    SigningPassphrase,
    SigningRemove,
    SigningSetup,
)
from protocol.signing import KEY_BYTES, load_key_file, passphrase_to_key

if TYPE_CHECKING:
    from gcs.app import GcsApp


def signing_status(app: GcsApp) -> str:
    lk = app.link.state.link
    if not lk.signing:
        return "signing: off (anyone who reaches the vehicle's port can command it)"
    return f"signing: on, {lk.signing_rejected} rejected"


def run_signing(app: GcsApp, a: SigningAction) -> None:
    link = app.link
    if isinstance(a, SigningSetup | SigningRemove):
        key = passphrase_to_key(a.passphrase) if isinstance(a, SigningSetup) else bytes(KEY_BYTES)
        if not link.setup_signing(key):
            app.say("signing: no vehicle", ok=False)
            return
        app.say("signing: key sent to the vehicle; signing on" if isinstance(a, SigningSetup)
                else "signing: zero key sent to the vehicle; signing off", ok=True)  # fmt: skip
        return
    if isinstance(a, SigningKey | SigningPassphrase):
        try:
            key = load_key_file(a.path) if isinstance(a, SigningKey) else \
                passphrase_to_key(a.passphrase)  # fmt: skip
        except (OSError, ValueError) as exc:
            app.say(f"signing: {exc}", ok=False)
            return
        link.set_signing(key)
        app.say("signing: on (key set here only)", ok=True)
        return
    if isinstance(a, SigningOff):
        link.set_signing(None)
        app.say("signing: off here (the vehicle still signs)", ok=True)
        return
    app.say(signing_status(app))
