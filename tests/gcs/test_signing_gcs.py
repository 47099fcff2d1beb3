"""The ground station's ':signing' verbs and "who did it" on screen, against our real vehicle
process (``python -m autopilot.service`` without a sim: its ground links run on the wall clock),
driven with Textual's Pilot (README "Signing", "Command authority")."""

from __future__ import annotations

import re
import sys
from pathlib import Path
from typing import Any

from textual.widgets import RichLog

from gcs.app import build_app
from gcs.flight_screen import status_line
from gcs.widgets.panel import TextPanel
from protocol.ground.state import StatusLine
from protocol.signing import KeyStore, passphrase_to_key
from tests.gcs.pilot_helpers import run, wait_for
from tests.gcs.test_other_vehicles import type_command
from tests.sitl.conftest import free_udp_port


def test_a_change_by_this_gcs_says_by_you_others_keep_their_ids() -> None:
    mine = status_line(StatusLine(0.0, 6, "Mode LOITER by 255/190", 1), lambda t: "12:00:00")
    other = status_line(StatusLine(0.0, 4, "Mode LOITER by 77/190", 1), lambda t: "12:00:00")
    assert mine.plain == "12:00:00 Mode LOITER by you"
    assert other.plain == "12:00:00 Mode LOITER by 77/190"


def _log(app: Any) -> list[str]:
    return [strip.text for strip in app.screen.query_one(RichLog).lines]


def _link(app: Any) -> str:
    panel = app.screen.query_one("#link", TextPanel)
    return getattr(panel.text, "plain", str(panel.text))


def test_signing_setup_typed_in_the_gcs_then_a_wrong_key_counts(procs, tmp_path: Path) -> None:
    gcs_port = free_udp_port()
    state = tmp_path / "state"
    procs.start([sys.executable, "-m", "autopilot.service", "--sim",
                 f"udpin:127.0.0.1:{free_udp_port()}", "--out", f"udpout:127.0.0.1:{gcs_port}",
                 "--state-dir", str(state)], "autopilot")  # fmt: skip
    app = build_app(f"udpin:127.0.0.1:{gcs_port}", tmp_path)
    key_file = tmp_path / "wrong.key"
    key_file.write_text(passphrase_to_key("not-it").hex())

    async def body() -> None:
        async with app.run_test(size=(100, 30)) as pilot:
            await wait_for(pilot, lambda: app.link.state.vehicle is not None, 15, "a heartbeat")
            assert "signing" not in _link(app)
            await type_command(pilot, app, "signing setup s3cret", paste=True)
            await wait_for(pilot, lambda: any("Signing on: key set by you" in ln
                                              for ln in _log(app)), 15, "the vehicle's answer")  # fmt: skip
            assert KeyStore(state, 1).load().key == passphrase_to_key("s3cret")
            await wait_for(pilot, lambda: "signing: on" in _link(app), 5, "signing on the link")
            await type_command(pilot, app, "mode ACRO", paste=True)  # signed: obeyed, named
            await wait_for(pilot, lambda: any("Mode ACRO by you" in ln for ln in _log(app)),
                           15, "the mode change named")  # fmt: skip
            await type_command(pilot, app, f"signing key {key_file}", paste=True)
            await wait_for(pilot, lambda: app.link.state.link.signing_rejected > 0, 15,
                           "messages refused for their signature")  # fmt: skip
            await wait_for(pilot, lambda: "rejected" in _link(app), 5, "the count shown")
            assert re.search(r"signing: on, \d+ rejected", _link(app)), _link(app)
            await type_command(pilot, app, "signing", paste=True)
            assert app._message.plain.startswith("signing: on, ")
            await type_command(pilot, app, "signing passphrase s3cret", paste=True)  # here only
            await type_command(pilot, app, "signing remove", paste=True)  # a zero key: off
            await wait_for(pilot, lambda: any("Signing off by you" in ln for ln in _log(app)),
                           15, "signing off on the vehicle")  # fmt: skip
            assert KeyStore(state, 1).load().key is None
            await wait_for(pilot, lambda: "signing" not in _link(app), 5, "signing off here")

    try:
        run(body)
    finally:
        app.link.stop()
    (tlog,) = (tmp_path / "logs").glob("*/*.tlog")
    recorded = tlog.read_bytes()
    assert recorded and passphrase_to_key("s3cret") not in recorded  # SETUP_SIGNING not logged
