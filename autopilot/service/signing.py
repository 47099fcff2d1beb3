"""MAVLink 2 signing, the vehicle's policy (README "Signing"; pymavlink signs and checks).

* The key: ``--signing-passphrase``/``--signing-key`` at start (stored), else the one stored in
  ``<state dir>/signing-<sysid>.json`` (:class:`protocol.signing.KeyStore`), else none: signing
  off. With a key every ground link signs all it sends (link id = its index) and refuses every
  message not signed with it, but HEARTBEAT and RADIO_STATUS (counted per link,
  ``LinkStats.signing_rejected``). The sim link is never signed (loopback, lockstep).
* ``SETUP_SIGNING`` is taken from a *trusted* sender: with signing on, one that signed it with
  the key; with signing off, one on a local link — a loopback address (UDP or TCP) or a serial
  cable. An all-zero key turns signing off. Anything else is refused with a STATUSTEXT.
* The timestamp: the host's clock (10 µs since 2015), pushed up to it every ``CLOCK_SYNC_S``, never
  below the stored reserve, which is kept ``RESERVE_TICKS`` ahead of every timestamp used
  (written atomically before it is reached), so a restart never signs with an older one.
* Refusals are reported: at most one STATUSTEXT every ``REPORT_S`` while the count grows.
"""

from __future__ import annotations

import ipaddress
import time
from typing import TYPE_CHECKING

from autopilot.types import SEVERITY_INFO, SEVERITY_WARNING
from protocol.signing import (
    TICKS_PER_S,
    KeyStore,
    StoredSigning,
    is_zero_key,
    signing_timestamp,
)

if TYPE_CHECKING:
    from autopilot.service.links import Endpoint

RESERVE_TICKS = 60 * TICKS_PER_S  # the stored timestamp runs 60 s of signing clock ahead
CLOCK_SYNC_S = 1.0  # wall seconds between pushes of the links' timestamps up to the clock
REPORT_S = 10.0  # at most one "messages refused" STATUSTEXT this often (wall time)


def is_local(link: Endpoint, addr: object) -> bool:
    """The sender is on this machine or at the end of a cable: a loopback UDP address, a TCP
    peer on loopback, or a serial link."""
    host = addr[0] if isinstance(addr, tuple) and addr else None
    if host is None and link.udp is None:
        sock = getattr(link.conn, "port", None)
        getpeer = getattr(sock, "getpeername", None)
        if getpeer is None:
            return True  # serial: a cable
        try:
            host = getpeer()[0]
        except OSError:
            return False
    try:
        return ipaddress.ip_address(str(host).split("%")[0]).is_loopback
    except ValueError:
        return False


class VehicleSigning:
    """The signing state of one vehicle's ground links."""

    def __init__(self, store: KeyStore, links: list[Endpoint], key: bytes | None = None) -> None:
        self.store = store
        self.links = links
        stored = store.load()
        self._reserve = stored.timestamp
        self.key = key if key is not None else stored.key
        self.timestamp = max(stored.timestamp, signing_timestamp())
        self._next_sync = 0.0
        self._reported = 0
        self._next_report = 0.0
        self._apply()
        if self.key is not None:  # a new key (a flag's) is written at once
            self._save(self.key != stored.key)

    @property
    def on(self) -> bool:
        return self.key is not None

    def rejected(self) -> int:
        return sum(link.stats.signing_rejected for link in self.links)

    def _apply(self) -> None:
        for i, link in enumerate(self.links):
            link.set_signing(self.key, self.timestamp, i)

    def _current(self) -> int:
        ts = self.timestamp
        for link in self.links:
            ts = max(ts, link.mav.signing.timestamp)
        return ts

    def _save(self, force: bool = False) -> None:
        """A new reserve ahead of the timestamp in use, once it comes within half of it."""
        self.timestamp = self._current()
        if force or self.timestamp + RESERVE_TICKS // 2 >= self._reserve:
            self._reserve = self.timestamp + RESERVE_TICKS
            self.store.save(StoredSigning(self.key, self._reserve))

    # ------------------------------------------------------------------ SETUP_SIGNING
    def setup(
        self, link: Endpoint, msg: object, addr: object, from_gcs: bool = True
    ) -> tuple[int, str]:
        """Act on a SETUP_SIGNING; (severity, text) to say what was done or why not. With
        signing off it is taken from the system in control (``from_gcs``: SYSID_MYGCS) on a
        local link only: any local process may claim a system id, but a stray or fuzzed
        frame from another system must not lock the GCS out with a key nobody holds."""
        who = f"{msg.get_srcSystem()}/{msg.get_srcComponent()}"  # type: ignore[attr-defined]
        signed = bool(getattr(msg, "get_signed", lambda: False)())
        if self.on and not signed:
            return SEVERITY_WARNING, f"Signing: SETUP_SIGNING from {who} refused, not signed"
        if not self.on and not is_local(link, addr):
            return SEVERITY_WARNING, (f"Signing: SETUP_SIGNING from {who} refused, "
                                      "not a local link")  # fmt: skip
        if not self.on and not from_gcs:
            return SEVERITY_WARNING, f"Signing: SETUP_SIGNING from {who} refused, not SYSID_MYGCS"
        key = bytes(msg.secret_key)  # type: ignore[attr-defined]
        initial = int(msg.initial_timestamp)  # type: ignore[attr-defined]
        self.timestamp = max(self._current(), initial)
        self.key = None if is_zero_key(key) else key
        self._apply()
        try:
            self._save(force=True)
        except OSError as exc:
            return SEVERITY_WARNING, f"Signing: key in use but not saved: {exc}"
        if self.key is None:
            return SEVERITY_INFO, f"Signing off by {who}"
        return SEVERITY_INFO, f"Signing on: key set by {who}"

    # ------------------------------------------------------------------ the loop
    def tick(self, now: float) -> list[tuple[int, str]]:
        """Called every loop iteration (``now``: time.monotonic()); what to say, if anything."""
        if now < self._next_sync or self.key is None:
            return []
        self._next_sync = now + CLOCK_SYNC_S
        clock = signing_timestamp(time.time())
        for link in self.links:
            sig = link.mav.signing
            sig.timestamp = max(sig.timestamp, clock)
        try:
            self._save()
        except OSError as exc:
            return [(SEVERITY_WARNING, f"Signing: cannot save the timestamp: {exc}")]
        total = self.rejected()
        if total > self._reported and now >= self._next_report:
            self._reported = total
            self._next_report = now + REPORT_S
            return [(SEVERITY_WARNING, f"Signing: {total} messages refused (unsigned or bad "
                                       "signature)")]  # fmt: skip
        return []

    def close(self) -> None:
        if self.key is not None:
            self._save()
