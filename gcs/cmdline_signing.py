"""The ':signing' verb (parsed here, run by :mod:`gcs.signing_commands`), as MAVProxy's signing
module offers it (README "Signing"):

* ``signing`` — is the link signed, and how many messages it refused
* ``signing setup PASSPHRASE`` — send SETUP_SIGNING (the key SHA-256(PASSPHRASE)) to the vehicle,
  then sign with it
* ``signing key FILE`` — sign with the key in FILE (32 bytes or 64 hex digits), nothing sent
* ``signing passphrase PASSPHRASE`` — sign with SHA-256(PASSPHRASE), nothing sent (MAVProxy's
  ``signing key``)
* ``signing off`` — stop signing here (MAVProxy's ``signing disable``)
* ``signing remove`` — send SETUP_SIGNING with a zero key (the vehicle stops signing), then stop
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from gcs.cmdline_args import _args, _Bad


@dataclass(frozen=True)
class SigningStatus:
    pass


@dataclass(frozen=True)
class SigningSetup:
    passphrase: str


@dataclass(frozen=True)
class SigningKey:
    path: str


@dataclass(frozen=True)
class SigningPassphrase:
    passphrase: str


@dataclass(frozen=True)
class SigningOff:
    pass


@dataclass(frozen=True)
class SigningRemove:
    pass


SigningAction = (
    SigningStatus | SigningSetup | SigningKey | SigningPassphrase | SigningOff | SigningRemove
)
SIGNING_SUBVERBS: tuple[str, ...] = ("setup", "key", "passphrase", "off", "remove")
SIGNING_HELP: dict[str, str] = {
    "signing": "signing [setup PASSPHRASE | key FILE | passphrase PASSPHRASE | off | remove] — "
    "MAVLink 2 signing (setup: send the key to the vehicle, then sign)",
}
SIGNING_SUBWORDS: dict[str, tuple[str, ...]] = {"signing": SIGNING_SUBVERBS}


def _signing(args: list[str]) -> Any:
    if not args:
        return SigningStatus()
    sub, rest = args[0].lower(), args[1:]
    if sub in ("setup", "passphrase"):
        (text,) = _args(f"signing {sub} PASSPHRASE", rest, 1, 1)
        return SigningSetup(text) if sub == "setup" else SigningPassphrase(text)
    if sub == "key":
        (path,) = _args("signing key FILE", rest, 1, 1)
        return SigningKey(path)
    if sub in ("off", "remove"):
        _args(f"signing {sub}", rest, 0, 0)
        return SigningOff() if sub == "off" else SigningRemove()
    raise _Bad(f"signing: unknown sub-command {args[0]!r}; expected {'|'.join(SIGNING_SUBVERBS)}")


SIGNING_PARSERS: dict[str, Callable[[list[str]], Any]] = {"signing": _signing}
