"""The flight core compiled with mypyc behaves exactly like its pure Python source, and an
edited source file is never shadowed by a stale compiled module."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import autopilot

ROOT = Path(__file__).resolve().parents[1]
needs_compiled = pytest.mark.skipif(not autopilot.COMPILED, reason="core not compiled here")


def _scenario_json(pure: bool) -> dict:
    env = dict(os.environ, QUADPILOT_PURE="1" if pure else "0")
    r = subprocess.run(
        [sys.executable, "-m", "quadpilot.cli", "scenario", "push", "--json"],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
        check=True,
    )
    return json.loads(r.stdout)


@needs_compiled
def test_compiled_and_pure_fly_the_same_flight_exactly():
    assert _scenario_json(pure=False)["figures"] == _scenario_json(pure=True)["figures"]


def _which_core(package_root: Path, env_extra: dict[str, str]) -> tuple[bool, str, str]:
    code = "import autopilot, autopilot.pid as p; print(autopilot.COMPILED, p.__file__)"
    env = dict(os.environ, PYTHONPATH=str(package_root))
    env.pop("QUADPILOT_PURE", None)
    env.update(env_extra)
    r = subprocess.run(
        [sys.executable, "-W", "always", "-c", code],
        capture_output=True,
        text=True,
        env=env,
        cwd=package_root,
        timeout=120,
        check=True,
    )
    compiled, path = r.stdout.split()
    return compiled == "True", path, r.stderr


@needs_compiled
def test_pure_switch_and_stale_guard(tmp_path):
    # A copy of the package with its compiled modules (and the group library beside it).
    shutil.copytree(ROOT / "autopilot", tmp_path / "autopilot")
    shutil.copytree(ROOT / "protocol", tmp_path / "protocol")
    for lib in ROOT.glob("quadpilot_core__mypyc*"):
        shutil.copy2(lib, tmp_path / lib.name)
    compiled, path, _ = _which_core(tmp_path, {})
    assert compiled and not path.endswith(".py")
    compiled, path, _ = _which_core(tmp_path, {"QUADPILOT_PURE": "1"})
    assert not compiled and path.endswith("pid.py")
    # Edit a source after compiling: the whole core falls back to the source, with a warning.
    src = tmp_path / "autopilot" / "mixer.py"
    newer = max(p.stat().st_mtime for p in (tmp_path / "autopilot").iterdir()) + 10
    os.utime(src, (newer, newer))
    compiled, path, err = _which_core(tmp_path, {})
    assert not compiled and path.endswith("pid.py")
    assert "mixer edited since compiled" in err
