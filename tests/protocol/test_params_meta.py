"""The parameter declarations as data (protocol/param_meta.json) are the vehicle's own, and the
ground station reads them instead of importing the flight core."""

from __future__ import annotations

import subprocess
import sys

from autopilot.params import all_declarations
from protocol.params import META_PATH, declarations, meta_json


def test_param_meta_json_is_generated_from_the_declarations() -> None:
    assert META_PATH.read_text(encoding="utf-8") == meta_json(all_declarations()), (
        "protocol/param_meta.json is stale: regenerate it with "
        "`quadpilot params --meta-json > protocol/param_meta.json`"
    )
    assert declarations() == all_declarations()


def test_the_gcs_imports_no_part_of_the_flight_core() -> None:
    code = (
        "import sys, gcs.app, gcs.cli, protocol.ground.param_client, gcs.commands; "
        "print(sorted(m for m in sys.modules if m == 'autopilot' or m.startswith('autopilot.')))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]", out.stdout
