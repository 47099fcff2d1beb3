"""MAVLink 2 signing, the parts without a process: the key (MAVProxy's derivation), key files,
the vehicle's key store and timestamp reserve, the SETUP_SIGNING policy, and pymavlink's check
with the stream-timestamp guard (README "Signing")."""

from __future__ import annotations

import hashlib
import json

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

import protocol.link  # noqa: F401
from autopilot.service.links import Endpoint
from autopilot.service.signing import RESERVE_TICKS, VehicleSigning, is_local
from protocol.signing import (
    KeyStore,
    StoredSigning,
    allow_unsigned,
    guard_stream_timestamps,
    load_key_file,
    passphrase_to_key,
    signing_timestamp,
)

KEY = passphrase_to_key("correct horse")
OTHER = passphrase_to_key("battery staple")


def test_the_key_is_mavproxys_sha256_of_the_passphrase() -> None:
    assert hashlib.sha256(b"correct horse").digest() == KEY and len(KEY) == 32
    signing = pytest.importorskip("MAVProxy.modules.mavproxy_signing")
    assert signing.SigningModule.passphrase_to_key(None, "correct horse") == KEY
    with pytest.raises(ValueError):
        passphrase_to_key("")


def test_key_files_raw_hex_or_a_vehicle_store(tmp_path) -> None:
    (tmp_path / "raw").write_bytes(KEY)
    (tmp_path / "hex").write_text(KEY.hex() + "\n")
    KeyStore(tmp_path, 3).save(StoredSigning(KEY, 123))
    for name in ("raw", "hex", "signing-3.json"):
        assert load_key_file(tmp_path / name) == KEY
    (tmp_path / "short").write_text("abcd")
    with pytest.raises(ValueError, match="not a signing key"):
        load_key_file(tmp_path / "short")


def test_key_store_round_trip_private_and_damage_refused(tmp_path) -> None:
    store = KeyStore(tmp_path, 1)
    assert store.load() == StoredSigning(None, 0)  # no file: signing off
    store.save(StoredSigning(KEY, 42))
    assert store.load() == StoredSigning(KEY, 42)
    assert store.path.stat().st_mode & 0o077 == 0  # the key is readable by its owner only
    assert not list(tmp_path.glob("*.tmp"))
    store.path.write_text('{"key": "zz"')
    with pytest.raises(ValueError, match="damaged"):
        store.load()


def _frames(key: bytes | None, *msgs: object, sysid: int = 255, ts: int | None = None) -> list:
    mav = mavlink.MAVLink(None, sysid, 190)
    if key is not None:
        mav.signing.secret_key = key
        mav.signing.sign_outgoing = True
        mav.signing.timestamp = signing_timestamp() if ts is None else ts
    return [m.pack(mav) for m in msgs]  # type: ignore[attr-defined]


def _receiver(key: bytes, guarded: bool = True) -> mavlink.MAVLink:
    mav = mavlink.MAVLink(None, 1, 1)
    mav.robust_parsing = True
    mav.signing.secret_key = key
    mav.signing.allow_unsigned_callback = allow_unsigned
    if guarded:
        guard_stream_timestamps(mav)
    return mav


def _accepted(mav: mavlink.MAVLink, frame: bytes) -> bool:
    msgs = mav.parse_buffer(frame) or []
    return bool(msgs) and msgs[0].get_type() != "BAD_DATA"


def test_unsigned_wrong_key_and_replayed_refused_heartbeat_taken() -> None:
    rx = _receiver(KEY)
    read = mavlink.MAVLink_param_request_read_message(1, 1, b"RAT_RLL_P", -1)
    hb = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)
    (good,) = _frames(KEY, read)
    assert _accepted(rx, good)
    assert not _accepted(rx, good)  # the same frame again: replayed
    assert not _accepted(rx, _frames(None, read)[0])  # unsigned
    assert not _accepted(rx, _frames(OTHER, read)[0])  # another key
    assert _accepted(rx, _frames(None, hb)[0])  # HEARTBEAT and RADIO_STATUS: unsigned is fine
    assert rx.signing.reject_count == 3


def test_a_forged_frame_far_ahead_does_not_lock_the_stream_out() -> None:
    """pymavlink records a stream's timestamp before checking the signature: without the
    guard, one forged frame with a timestamp far ahead makes the genuine sender 'replayed'."""
    read = mavlink.MAVLink_param_request_read_message(1, 1, b"RAT_RLL_P", -1)
    now = signing_timestamp()
    for guarded in (True, False):
        rx = _receiver(KEY, guarded)
        assert _accepted(rx, _frames(KEY, read, ts=now)[0])
        forged = _frames(OTHER, read, ts=now + 10**9)[0]  # same stream (link 0, 255/190)
        assert not _accepted(rx, forged)
        assert _accepted(rx, _frames(KEY, read, ts=now + 100)[0]) is guarded


def _setup_msg(key: bytes, ts: int, sysid: int = 255) -> object:
    mav = mavlink.MAVLink(None, sysid, 190)
    msg = mavlink.MAVLink_setup_signing_message(1, 1, list(key), ts)
    msg.pack(mav)  # the header: who sent it
    return msg


def test_setup_signing_only_from_a_local_link_then_only_signed(tmp_path) -> None:
    links = [Endpoint("udpin:127.0.0.1:0", 1), Endpoint("udpin:127.0.0.1:0", 1)]
    try:
        assert is_local(links[0], ("127.0.0.1", 5000)) and is_local(links[0], ("::1", 5000, 0, 0))
        assert not is_local(links[0], ("192.0.2.7", 14550))
        vs = VehicleSigning(KeyStore(tmp_path, 1), links)
        assert not vs.on and not (tmp_path / "signing-1.json").exists()
        sev, text = vs.setup(links[0], _setup_msg(KEY, 0, 77), ("192.0.2.7", 14550))
        assert (sev, text) == (4, "Signing: SETUP_SIGNING from 77/190 refused, not a local link")
        assert not vs.on
        sev, text = vs.setup(links[0], _setup_msg(KEY, 0, 77), ("127.0.0.1", 5000), False)
        assert text == "Signing: SETUP_SIGNING from 77/190 refused, not SYSID_MYGCS"
        assert not vs.on  # local, but not the system in control (a fuzzed frame, say)
        sev, text = vs.setup(links[0], _setup_msg(KEY, 0), ("127.0.0.1", 5000))
        assert text == "Signing on: key set by 255/190" and vs.on
        assert all(link.signing for link in links)
        # on: an unsigned SETUP_SIGNING (it can only reach here unsigned if parsed elsewhere)
        sev, text = vs.setup(links[0], _setup_msg(OTHER, 0), ("127.0.0.1", 5000))
        assert "refused, not signed" in text and vs.key == KEY
        assert KeyStore(tmp_path, 1).load().key == KEY
    finally:
        for link in links:
            link.close()


def test_timestamp_never_goes_back_across_a_kill(tmp_path) -> None:
    """The store holds a reserve ahead of every timestamp used: a vehicle killed without
    closing starts again at or above the last timestamp it signed with."""
    links = [Endpoint("udpin:127.0.0.1:0", 1)]
    try:
        vs = VehicleSigning(KeyStore(tmp_path, 1), links, KEY)
        sig = links[0].mav.signing
        sig.timestamp += 3 * RESERVE_TICKS  # a peer's clock far ahead pulled it up
        assert vs.tick(1e9) == []  # saves a new reserve
        used = sig.timestamp
        links[0].pack(mavlink.MAVLink_heartbeat_message(2, 3, 0, 0, 3, 3))
        used = max(used, sig.timestamp)
    finally:
        links[0].close()
    links = [Endpoint("udpin:127.0.0.1:0", 1)]  # "restarted", the first one never closed
    try:
        again = VehicleSigning(KeyStore(tmp_path, 1), links)
        assert again.key == KEY and links[0].mav.signing.timestamp >= used
        data = json.loads((tmp_path / "signing-1.json").read_text())
        assert data["timestamp"] >= used
    finally:
        links[0].close()


def test_sitl_forwards_the_signing_flags_and_refuses_a_bad_key(tmp_path, capsys) -> None:
    from quadpilot import cli
    from quadpilot.sitl import Endpoints, commands

    parse = cli.build_parser().parse_args
    ap = commands(parse(["sitl", "--signing-passphrase", "pw"]), Endpoints(0))["autopilot"]
    assert ap[ap.index("--signing-passphrase") + 1] == "pw"
    (tmp_path / "k").write_text(KEY.hex())
    ap = commands(parse(["sitl", "--signing-key", str(tmp_path / "k")]), Endpoints(0))["autopilot"]
    assert ap[ap.index("--signing-key") + 1] == str(tmp_path / "k")
    assert "--signing-key" not in commands(parse(["sitl"]), Endpoints(0))["autopilot"]
    (tmp_path / "bad").write_text("nope")
    for argv in (["sitl", "--no-gcs", "--signing-key", str(tmp_path / "bad")],
                 ["autopilot", "--signing-key", str(tmp_path / "bad")],
                 ["gcs", "--signing-key", str(tmp_path / "bad")]):  # fmt: skip
        args = parse(argv)
        assert args.func(args) == 2
        err = capsys.readouterr().err
        assert "not a signing key" in err and "Traceback" not in err and err.count("\n") == 1


def test_with_signing_on_only_a_signed_heartbeat_keeps_the_gcs_alive(tmp_path) -> None:
    """HEARTBEAT is taken unsigned (the spec), but the GCS failsafe's clock is fed only by a
    signed one: anybody's unsigned heartbeat must not hold the failsafe off."""
    from autopilot.service.service import Service
    from tests.sitl.conftest import free_udp_port

    svc = Service(f"udpin:127.0.0.1:{free_udp_port()}", [f"udpin:127.0.0.1:{free_udp_port()}"],
                  1, tmp_path, signing_key=KEY)  # fmt: skip
    try:
        link, fs = svc.ground[0], svc.vehicle.failsafe
        hb = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)
        svc.last_t_us = 1_000_000
        (unsigned,) = _frames(None, hb)  # from system 255, SYSID_MYGCS
        taken = link.parse_datagram(unsigned)
        assert [m.get_type() for m in taken] == ["HEARTBEAT"]  # taken, as the spec says
        for msg in taken:
            svc.handler.handle(link, msg, None)
        assert fs.gcs_heartbeats == 0
        svc.last_t_us = 2_000_000
        (signed,) = _frames(KEY, hb)
        for msg in link.parse_datagram(signed):
            svc.handler.handle(link, msg, None)
        assert fs.gcs_heartbeats == 1 and fs.gcs_time_us == 2_000_000
    finally:
        svc.close()
