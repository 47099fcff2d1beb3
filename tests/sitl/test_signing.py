"""MAVLink 2 signing over real processes on loopback (README "Signing"): MAVProxy (from PyPI)
and our ground station against ``python -m autopilot.service`` (no sim: the ground links are
served on the wall clock), both directions, plus a raw probe that sends unsigned, wrongly
signed and replayed frames. Every wait is bounded; every process is killed by PID."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

import protocol.link  # noqa: F401
from gcs.flight_screen import link_line
from protocol.client import connect
from protocol.ground.link import GcsLink
from protocol.signing import passphrase_to_key, signing_timestamp
from tests.sitl.clients import MAVPROXY, mavproxy
from tests.sitl.conftest import free_udp_port, wait_until

PASS1, PASS2 = "first-passphrase", "second-passphrase"  # MAVProxy splits at spaces
SIGNED_FLAG = 0x01  # MAVLINK_IFLAG_SIGNED
REQUEST_MESSAGE = 512
AUTOPILOT_VERSION = 148

pytestmark = pytest.mark.skipif(not MAVPROXY.exists(),
                                reason="MAVProxy not installed (.ci/run installs it)")  # fmt: skip


class Probe:
    """A raw UDP sender as system 77 (the vehicle's third ground link sends to it)."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.port: int = self.sock.getsockname()[1]
        self.peer: Any = None
        self.parser = mavlink.MAVLink(None, 77, 190)
        self.parser.robust_parsing = True
        self.max_ts = 0  # the newest signature timestamp the vehicle sent us
        self.unsigned_seen = 0
        self.signed = False  # the last datagram was signed
        self.last_ts = 0  # and its signature timestamp

    def frame(self, msg: Any, key: bytes | None, ts: int = 0) -> bytes:
        mav = mavlink.MAVLink(None, 77, 190)
        if key is not None:
            mav.signing.secret_key, mav.signing.sign_outgoing, mav.signing.timestamp = key, True, ts
        return msg.pack(mav)

    def send(self, frame: bytes) -> None:
        self.sock.sendto(frame, self.peer)

    def recv(self, until, timeout_s: float) -> list[Any]:  # type: ignore[no-untyped-def]
        """Messages until ``until(m)`` (inclusive) or fail after ``timeout_s``."""
        import select

        out: list[Any] = []
        end = time.monotonic() + timeout_s
        while (left := end - time.monotonic()) > 0:
            if not select.select((self.sock,), (), (), min(left, 0.1))[0]:
                continue
            data, self.peer = self.sock.recvfrom(65536)
            self.signed = data[0] == 0xFD and bool(data[2] & SIGNED_FLAG)
            if self.signed:
                self.last_ts = int.from_bytes(data[-12:-6], "little")
                self.max_ts = max(self.max_ts, self.last_ts)
            elif data[0] == 0xFD:
                self.unsigned_seen += 1
            for m in self.parser.parse_buffer(data) or ():
                out.append(m)
                if until(m):
                    return out
        raise AssertionError(f"timed out after {timeout_s} s; got {[m.get_type() for m in out]}")

    def drain(self) -> None:
        """Read what is queued now (bounded: the sender is dead or silent)."""
        with contextlib.suppress(AssertionError):
            self.recv(lambda m: False, 0.3)

    def close(self) -> None:
        self.sock.close()


def _read(name: str) -> Any:
    return mavlink.MAVLink_param_request_read_message(1, 1, name.encode(), -1)


def _autopilot(procs, state: Path, ports: list[int], *extra: str):  # type: ignore[no-untyped-def]
    cmd = [sys.executable, "-m", "autopilot.service", "--sim",
           f"udpin:127.0.0.1:{free_udp_port()}", "--state-dir", str(state), "-v", *extra]  # fmt: skip
    for p in ports:
        cmd += ["--out", f"udpout:127.0.0.1:{p}"]
    return procs.start(cmd, name=f"autopilot{len(procs.started)}")


def _texts(link: GcsLink) -> list[str]:
    with link.lock:
        return [line.text for line in link.state.log]


def _ask(link: GcsLink, label: str) -> str:
    """REQUEST_MESSAGE AUTOPILOT_VERSION through our GCS: its result's text."""
    link.command(REQUEST_MESSAGE, AUTOPILOT_VERSION, label=label)
    wait_until(lambda: any(r.label == label for r in link.results), f"an answer to {label}", 10)
    return next(r.text for r in link.results if r.label == label)


def test_mavproxy_and_our_gcs_sign_with_each_other_and_the_rest_is_refused(procs, tmp_path):
    state = tmp_path / "state"
    mp_port, gcs_port, probe = free_udp_port(), free_udp_port(), Probe()
    ap = _autopilot(procs, state, [mp_port, gcs_port, probe.port])
    link = GcsLink(f"udpin:127.0.0.1:{gcs_port}", request_streams=False,
                   signing_key=passphrase_to_key(PASS1))  # fmt: skip
    try:
        with mavproxy(mp_port, tmp_path) as con:
            con.expect(r"Detected vehicle 1:1", 20)
            # 1. MAVProxy sets the key up on our vehicle (signing off, loopback: trusted)
            con.send(f"signing setup {PASS1}")
            con.expect(r"Signing on: key set by 255/", 15)  # signed with it: MAVProxy checked
            assert (state / "signing-1.json").exists()
            con.send("param fetch RAT_RLL_P")  # MAVProxy's signed request, our signed answer
            con.expect(r"RAT_RLL_P = ", 15)
            # 2. our GCS, given the passphrase, on the link MAVProxy signed
            link.start()
            wait_until(lambda: link.state.vehicle is not None, "our GCS hears the vehicle", 15)
            assert _ask(link, "pass1") == "pass1: ACCEPTED"
            assert link.state.link.signing_rejected == 0
            # 3. the probe: unsigned, another key, a replay, SETUP_SIGNING unsigned → refused;
            # HEARTBEAT unsigned is taken; a frame signed with the key is answered
            probe.recv(lambda m: m.get_type() == "HEARTBEAT" and probe.signed, 10)
            probe.unsigned_seen = 0  # from here on, everything the vehicle sends is signed
            ts = signing_timestamp()
            key, other = passphrase_to_key(PASS1), passphrase_to_key("not the key")
            genuine = probe.frame(_read("RAT_RLL_D"), key, ts)
            for f in (
                probe.frame(_read("RAT_RLL_P"), None),
                probe.frame(_read("RAT_RLL_I"), other, ts + 10**9),  # a forged one far ahead
                genuine,
                genuine,  # replayed
                probe.frame(mavlink.MAVLink_setup_signing_message(1, 1, list(other), ts), None),
                probe.frame(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3), None),
                probe.frame(_read("RAT_PIT_P"), key, ts + 1),
            ):
                probe.send(f)
            got = probe.recv(lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == "RAT_PIT_P",
                             10)  # fmt: skip
            answered = [m.param_id for m in got if m.get_type() == "PARAM_VALUE"]
            assert answered == ["RAT_RLL_D", "RAT_PIT_P"], answered  # the key is still KEY 1
            assert probe.unsigned_seen == 0
            # 4. the other direction: our GCS sets a new key; MAVProxy follows with it
            assert link.setup_signing(passphrase_to_key(PASS2))
            wait_until(lambda: "Signing on: key set by 255/190" in _texts(link),
                       "the vehicle's answer to our SETUP_SIGNING", 10)  # fmt: skip
            assert _ask(link, "pass2") == "pass2: ACCEPTED"
            con.send(f"signing key {PASS2}")
            con.expect(r"Setup signing key", 10)
            con.send("param fetch RAT_YAW_P")
            con.expect(r"RAT_YAW_P = ", 15)
            # 5. the refusals are reported and a GCS with the wrong key counts what it refuses
            wait_until(lambda: any(t.startswith("Signing: ") and "messages refused" in t
                                   for t in _texts(link)), "the refusals reported", 15)  # fmt: skip
            link.set_signing(passphrase_to_key("wrong"))
            wait_until(lambda: link.state.link.signing_rejected >= 1, "GCS refusals", 10)
            with link.lock:
                line = link_line(link.state, link.url, link.status, link.clock()).plain
            assert f"signing: on, {link.state.link.signing_rejected} rejected" in line, line
    finally:
        link.stop()
        probe.close()
    ap.popen.send_signal(signal.SIGTERM)
    assert ap.wait(15) == 0
    stats = next(ln for ln in ap.stderr().splitlines() if f":{probe.port}: LinkStats" in ln)
    assert "signing_rejected=4," in stats, stats  # unsigned, other key, replay, SETUP_SIGNING


def test_the_key_and_timestamp_survive_a_kill(procs, tmp_path):
    state = tmp_path / "state"
    script_port, probe = free_udp_port(), Probe()
    key = passphrase_to_key(PASS1)
    try:
        first = _autopilot(procs, state, [probe.port], "--signing-passphrase", PASS1)
        probe.recv(lambda m: m.get_type() == "SYS_STATUS" and probe.signed, 15)
        # A peer whose clock is 2 min ahead pulls the vehicle's timestamp up with it (MAVLink:
        # the next timestamp is the max of its own and those received): a restart must start
        # above that, not at the host's clock.
        probe.send(probe.frame(_read("RAT_RLL_P"), key, signing_timestamp() + 120 * 100_000))
        probe.recv(lambda m: m.get_type() == "PARAM_VALUE", 10)
        ahead = probe.last_ts
        assert ahead > signing_timestamp() + 100 * 100_000
        store = state / "signing-1.json"
        wait_until(lambda: json.loads(store.read_text())["timestamp"] > ahead,
                   "a reserve above it on file", 10)  # fmt: skip
        os.kill(first.pid, signal.SIGKILL)  # no goodbye: the reserve on file is what counts
        first.wait(10)
        probe.drain()
        before = probe.max_ts  # the newest timestamp the first run signed with
        probe.unsigned_seen = 0
        _autopilot(procs, state, [probe.port, script_port])  # no flag: the stored key
        probe.recv(lambda m: True, 15)  # the restarted vehicle's first message
        assert probe.signed and probe.unsigned_seen == 0, "the first message is signed"
        assert probe.last_ts > before, (probe.last_ts, before)
        with connect(f"udpin:127.0.0.1:{script_port}", signing_key=key) as script:  # a script
            assert script.param_set("RAT_YAW_I", 0.05) == pytest.approx(0.05)
    finally:
        probe.close()
