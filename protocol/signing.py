"""MAVLink 2 signing, what the vehicle and the ground station share: the secret key (from a
passphrase or a key file), the signing clock, the messages taken unsigned, and the vehicle's
key store. The signature itself is pymavlink's (``mavfile.setup_signing``); nothing here signs.

* **Key from a passphrase**: SHA-256 of the passphrase, as MAVProxy's ``signing setup`` derives
  it (MAVProxy encodes the passphrase as ASCII; for ASCII passphrases UTF-8 is the same bytes).
* **Key file**: 32 raw bytes, or a text file with the key as 64 hex digits, or a vehicle's key
  store (``signing-<sysid>.json``, below).
* **Timestamps**: units of 10 µs since 2015-01-01 00:00:00 UTC (the MAVLink spec's signing
  clock; MAVProxy's ``get_signing_timestamp``).
* **Unsigned messages accepted while signing is on**: HEARTBEAT, RADIO_STATUS and RADIO (a
  telemetry radio inserts the last two itself), README "Signing".
* **Key store** (:class:`KeyStore`): ``<state dir>/signing-<sysid>.json`` — the key (hex) and a
  timestamp that is never less than any the vehicle signed with, written atomically.
"""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import dataclass
from pathlib import Path

from protocol.params import write_atomic

KEY_BYTES = 32
EPOCH_2015_S = 1420070400  # the signing clock's epoch (MAVLink spec)
TICKS_PER_S = 100_000  # one tick = 10 µs
MSG_HEARTBEAT = 0
MSG_RADIO_STATUS = 109
MSG_RADIO = 166
UNSIGNED_OK = frozenset({MSG_HEARTBEAT, MSG_RADIO_STATUS, MSG_RADIO})


def passphrase_to_key(passphrase: str) -> bytes:
    """The 32-byte secret key of a passphrase: SHA-256, as MAVProxy's ``signing setup``."""
    if not passphrase:
        raise ValueError("the signing passphrase is empty")
    return hashlib.sha256(passphrase.encode("utf-8")).digest()


def load_key_file(path: str | Path) -> bytes:
    """A key file (32 raw bytes, 64 hex digits, or a vehicle's ``signing-N.json``) → the key;
    ``ValueError`` saying what is wrong (``OSError`` when it cannot be read)."""
    raw = Path(path).read_bytes()
    if len(raw) == KEY_BYTES:
        return raw
    text = raw.decode("utf-8", "replace").strip()
    if text.startswith("{"):
        try:
            key_hex = json.loads(text).get("key")
        except (ValueError, AttributeError):
            key_hex = None
        if isinstance(key_hex, str):
            text = key_hex
    try:
        key = bytes.fromhex(text)
    except ValueError:
        key = b""
    if len(key) != KEY_BYTES:
        raise ValueError(f"{path}: not a signing key (expected 32 bytes, or 64 hex digits)")
    return key


def key_from_flags(passphrase: str | None, key_file: str | Path | None) -> bytes | None:
    """The key of ``--signing-passphrase TEXT`` / ``--signing-key FILE`` (None: neither
    given); ``ValueError``/``OSError`` for a bad one."""
    if passphrase is not None:
        return passphrase_to_key(passphrase)
    if key_file is not None:
        return load_key_file(key_file)
    return None


def signing_timestamp(now_s: float | None = None) -> int:
    """The signing clock now (10 µs ticks since 2015), from the host's clock."""
    now = time.time() if now_s is None else now_s
    return int((max(now, EPOCH_2015_S) - EPOCH_2015_S) * TICKS_PER_S)


def allow_unsigned(mav: object, msg_id: int) -> bool:
    """pymavlink's ``allow_unsigned_callback``: the few messages taken unsigned."""
    return msg_id in UNSIGNED_OK


def is_zero_key(key: bytes | list[int]) -> bool:
    """SETUP_SIGNING with an all-zero key turns signing off (MAVLink spec)."""
    return not any(key)


@dataclass
class StoredSigning:
    key: bytes | None  # None: signing off
    timestamp: int  # never less than a timestamp the vehicle signed with


class KeyStore:
    """``<state dir>/signing-<sysid>.json``: the vehicle's key and its timestamp reserve.

    The file holds a timestamp *ahead* of every one used (:meth:`reserve`): the vehicle signs
    with timestamps below it and writes a new reserve before it reaches it, so a restart (even
    after SIGKILL) starts at or above every timestamp it ever sent (MAVLink spec: a timestamp
    never goes backwards)."""

    def __init__(self, state_dir: str | Path, sysid: int) -> None:
        self.path = Path(state_dir) / f"signing-{sysid}.json"

    def load(self) -> StoredSigning:
        """What is stored; no file: signing off at timestamp 0. A damaged file raises
        ``ValueError`` (the vehicle refuses to start rather than fly unsigned)."""
        if not self.path.exists():
            return StoredSigning(None, 0)
        try:
            data = json.loads(self.path.read_text(encoding="utf-8"))
            key_hex = data.get("key")
            key = bytes.fromhex(key_hex) if key_hex else None
            ts = int(data.get("timestamp", 0))
        except (ValueError, TypeError, AttributeError) as exc:
            raise ValueError(f"{self.path}: damaged signing key store ({exc})") from None
        if key is not None and len(key) != KEY_BYTES:
            raise ValueError(f"{self.path}: the stored key is not 32 bytes")
        return StoredSigning(key, max(ts, 0))

    def save(self, stored: StoredSigning) -> None:
        data = {"key": stored.key.hex() if stored.key else None, "timestamp": stored.timestamp}
        write_atomic(self.path, json.dumps(data) + "\n")  # mkstemp: the file is mode 0600


def guard_stream_timestamps(mav: object) -> None:
    """pymavlink's ``check_signature`` records a stream's timestamp before it checks the
    signature, so one forged frame with a timestamp far ahead would make every genuine frame of
    that stream look replayed (a denial of service). Wrapped here: a frame whose signature fails
    leaves the stream's timestamp as it was. The check itself stays pymavlink's."""
    if getattr(mav, "_quadpilot_guarded", False):
        return
    check = mav.check_signature  # type: ignore[attr-defined]

    def guarded(msgbuf: bytearray, src_system: int, src_component: int) -> bool:
        streams = mav.signing.stream_timestamps  # type: ignore[attr-defined]
        key = (msgbuf[-13], src_system, src_component)
        before = streams.get(key)
        if check(msgbuf, src_system, src_component):
            return True
        if before is None:
            streams.pop(key, None)
        else:
            streams[key] = before
        return False

    mav.check_signature = guarded  # type: ignore[attr-defined]
    mav._quadpilot_guarded = True  # type: ignore[attr-defined]
