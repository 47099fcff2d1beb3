"""The ``quadpilot`` command line: its arguments, outputs and exit codes through ``main()`` in
this process (:func:`qp`: a real process costs ~1-2 s of Python start-up a call), and the
console script itself, the bench and the plot through real subprocesses (:func:`qp_process`,
``python -m quadpilot.cli``)."""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

from autopilot.params import make_registry, read_parm

ROOT = Path(__file__).resolve().parent.parent
SUBCOMMANDS = ("scenario", "bench", "params")
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@dataclass
class Ran:
    returncode: int
    stdout: str
    stderr: str


def qp(*args: str) -> Ran:
    """``quadpilot ARGS`` run by ``main()`` in this process, its output captured."""
    from quadpilot.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(list(args))
        except SystemExit as exc:  # argparse's errors and --help
            code = exc.code if isinstance(exc.code, int) else 0 if exc.code is None else 1
    return Ran(code, out.getvalue(), err.getvalue())


def qp_process(*args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess[str]:
    """``python -m quadpilot.cli ARGS`` as a real process."""
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONHASHSEED="0")
    return subprocess.run(
        [sys.executable, "-m", "quadpilot.cli", *args],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=cwd,
        env=env,
        check=False,
    )


def _number(x: object) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


# --- scenario ---------------------------------------------------------------------------------


def test_scenario_json_is_one_object() -> None:
    r = qp_process("scenario", "hover", "--json")
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)  # the whole of stdout is one JSON document
    assert isinstance(doc, dict)
    assert doc["scenario"] == "hover"
    assert doc["preset"] == "tuned"
    assert doc["seed"] == 0
    figures = doc["figures"]
    assert isinstance(figures, dict) and figures
    assert _number(figures["alt_rms_error_m"]) and figures["alt_rms_error_m"] >= 0.0
    assert all(v is None or _number(v) for v in figures.values()), figures


def test_scenario_json_echoes_preset_seed_and_params() -> None:
    r = qp(
        "scenario",
        "rate-step",
        "--json",
        "--seed",
        "3",
        "--preset",
        "paper-table6",
        "--param",
        "ACRO_RP_RATE=200",
    )
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert (doc["scenario"], doc["preset"], doc["seed"]) == ("rate-step", "paper-table6", 3)
    assert doc["params"] == {"ACRO_RP_RATE": 200.0}
    # a figure that is nan in Python is null in JSON (never the invalid token NaN)
    assert "NaN" not in r.stdout and "Infinity" not in r.stdout


def test_scenario_table_is_the_default_output() -> None:
    r = qp("scenario", "rate-step")
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("scenario rate-step")
    assert "rate_overshoot_pct" in r.stdout


def test_scenario_plot_writes_a_png(tmp_path: Path) -> None:
    out = tmp_path / "step.png"
    r = qp_process("scenario", "step-roll", "--plot", str(out))
    assert r.returncode == 0, r.stderr
    assert out.is_file() and out.stat().st_size > 1000
    assert out.read_bytes()[:8] == PNG_MAGIC
    assert str(out) in r.stdout


@pytest.mark.parametrize(
    ("param", "words"),
    [
        ("RAT_RLL_P=nan", ("RAT_RLL_P", "NaN")),
        ("RAT_RLL_P=inf", ("RAT_RLL_P", "infinite")),
        ("RAT_RLL_P=999", ("RAT_RLL_P", "out of range")),
        ("NO_SUCH=1", ("NO_SUCH", "unknown parameter")),
        ("RAT_RLL_P=abc", ("RAT_RLL_P", "not a number")),
        ("RAT_RLL_P", ("NAME=VALUE",)),
    ],
)
def test_scenario_bad_param_exits_2_with_a_clear_message(param: str, words: tuple) -> None:
    r = qp("scenario", "hover", "--param", param)
    assert r.returncode == 2, (r.stdout, r.stderr)
    assert r.stdout == "", "nothing is flown, nothing printed"
    for w in words:
        assert w in r.stderr, r.stderr
    assert "Traceback" not in r.stderr


def test_unknown_scenario_is_an_argparse_error() -> None:
    r = qp("scenario", "no-such-scenario")
    assert r.returncode == 2
    assert "usage:" in r.stderr and "invalid choice" in r.stderr
    assert "no-such-scenario" in r.stderr and "hover" in r.stderr  # names the known ones
    assert "Traceback" not in r.stderr


def test_unknown_preset_is_an_argparse_error() -> None:
    r = qp("scenario", "hover", "--preset", "no-such-preset")
    assert r.returncode == 2
    assert "invalid choice" in r.stderr and "Traceback" not in r.stderr


# --- bench ------------------------------------------------------------------------------------


def test_bench_quick_json() -> None:
    r = qp_process("bench", "--quick", "--json")
    assert r.returncode == 0, r.stderr
    figures = json.loads(r.stdout)
    for key in ("vehicle_step_us", "physics_step_us", "rtf_inprocess_400hz", "rtf_udp_400hz",
                "rtf_paced_1x", "armable_after_start_s", "param_download_ms",
                "rtf_udp_pair_400hz", "rtf_udp_1khz", "mission_100_up_down_ms"):  # fmt: skip
        assert _number(figures[key]) and figures[key] > 0.0, figures  # speed is not asserted
    for key in ("param_set_durable_ms", "param_journal_append_ms", "param_atomic_write_ms"):
        assert _number(figures[key]) and figures[key] > 0.0, figures
    for key in ("late_steps_paced_1x_pct", "max_lag_paced_1x_ms", "param_burst_late_steps_pct"):
        assert _number(figures[key]) and figures[key] >= 0.0, figures


# --- params -----------------------------------------------------------------------------------


def test_params_markdown_lists_every_parameter() -> None:
    r = qp("params", "--markdown")
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[0].startswith("| name |") and lines[1].startswith("|---")
    rows = {line.split("|")[1].strip().strip("`"): line for line in lines[2:] if line}
    assert "RAT_RLL_P" in rows
    assert set(rows) == set(make_registry().names())


def test_params_markdown_rows_have_six_cells() -> None:
    r = qp("params", "--markdown")
    assert r.returncode == 0, r.stderr
    bad = [
        line
        for line in r.stdout.splitlines()[2:]
        if len(re.split(r"(?<!\\)\|", line)) != 8  # 6 cells between 7 unescaped pipes
    ]
    assert not bad, bad


def test_params_plain_listing() -> None:
    r = qp("params")
    assert r.returncode == 0, r.stderr
    assert any(line.startswith("RAT_RLL_P ") for line in r.stdout.splitlines())


@pytest.mark.parametrize("preset", ["tuned", "paper-table6"])
def test_params_save_reads_back_with_every_name(tmp_path: Path, preset: str) -> None:
    path = tmp_path / "sub" / f"{preset}.parm"
    r = qp("params", "--preset", preset, "--save", str(path))
    assert r.returncode == 0, r.stderr
    assert path.is_file()
    values, errors = read_parm(path)
    assert errors == []
    reg = make_registry(preset)
    assert set(values) == set(reg.names())
    for name in reg.names():
        assert values[name] == reg[name], name
    assert not list(path.parent.glob("*.tmp")), "the atomic write left its temp file"


def test_params_unknown_preset_exits_2() -> None:
    r = qp("params", "--preset", "no-such-preset")
    assert r.returncode == 2
    assert "no-such-preset" in r.stderr and "Traceback" not in r.stderr


# --- help -------------------------------------------------------------------------------------


def test_top_level_help_names_every_subcommand() -> None:
    r = qp_process("--help")
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("usage: quadpilot")
    for sub in SUBCOMMANDS:
        assert sub in r.stdout


@pytest.mark.parametrize("sub", SUBCOMMANDS)
def test_subcommand_help(sub: str) -> None:
    r = qp(sub, "--help")
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith(f"usage: quadpilot {sub}")
    assert "--json" in r.stdout or sub == "params"


def test_no_subcommand_is_an_error() -> None:
    r = qp()
    assert r.returncode == 2
    assert "usage:" in r.stderr


# --- sitl -------------------------------------------------------------------------------------


def test_sitl_free_run_needs_a_speedup_factor() -> None:
    r = qp("sitl", "--no-gcs", "--speedup", "max", "--free-run")
    assert r.returncode == 2 and "--free-run needs --speedup N" in r.stderr


def test_sitl_passes_the_pacing_to_the_sim() -> None:
    import argparse

    from quadpilot.cli import build_parser
    from quadpilot.sitl import Endpoints, commands

    def sim_flags(*argv: str) -> list[str]:
        args = build_parser().parse_args(["sitl", "--no-gcs", *argv])
        assert isinstance(args, argparse.Namespace)
        return commands(args, Endpoints(0))["sim"]

    lockstep = sim_flags("--speedup", "1")
    assert "--free-run" not in lockstep and lockstep[lockstep.index("--speedup") + 1] == "1"
    free = sim_flags("--speedup", "2", "--free-run")
    assert "--free-run" in free and free[free.index("--speedup") + 1] == "2"
    assert lockstep[lockstep.index("--rc") + 1] == "neutral"
    radio = sim_flags("--rc", "none", "--rc-mode-slot", "3")
    assert radio[radio.index("--rc") + 1] == "none" and radio[radio.index("--rc-mode-slot") + 1] == "3"
    gps = sim_flags("--home", "46.5,7.5,600", "--no-gps-errors", "--gps-loss", "30,5",
                    "--gps-glitch", "10,2,5,0")  # fmt: skip
    assert gps[gps.index("--home") + 1] == "46.5,7.5,600" and "--no-gps-errors" in gps
    assert gps[gps.index("--gps-loss") + 1] == "30,5"
    assert gps[gps.index("--gps-glitch") + 1] == "10,2,5,0"
    assert "--gps-loss" not in lockstep and "--no-gps-errors" not in lockstep


@pytest.mark.parametrize(
    ("flag", "value", "says"),
    [("--gps-glitch", "1,2", "T,S,N,E"), ("--gps-loss", "nan", "T >= 0"),
     ("--gps-loss", "1,2,3", "T >= 0"), ("--home", "95,0,0", "out of range")],
)  # fmt: skip
def test_sim_refuses_bad_gps_flags(flag: str, value: str, says: str) -> None:
    r = qp("sim", flag, value, "--duration", "0.1")
    assert r.returncode == 2 and says in r.stderr and "Traceback" not in r.stderr
