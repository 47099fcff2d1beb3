"""The command line checks what it is given before it starts anything (in-process: argparse and
the subcommands' own checks, no child process): connection strings (one validator,
protocol.link.check_url, behind every --connect/--sim/--out flag), the sim flags `quadpilot
sitl` forwards, and `scenario --plot` without matplotlib; and the plots are readable alone."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from protocol.link import URL_FORMS, check_url, open_link
from quadpilot import cli

URL_FLAGS = [  # every URL flag of the CLI
    ("gcs", "--connect"), ("autopilot", "--sim"), ("autopilot", "--out"), ("sim", "--out"),
    ("sitl", "--out"), ("mission upload x.plan", "--connect"), ("mission clear", "--connect"),
]  # fmt: skip


@pytest.mark.parametrize("url", ["udpin:0.0.0.0:14550", "udpout:127.0.0.1:14550",
                                 "tcp:localhost:5760", "tcpin:0.0.0.0:5760", "udp:127.0.0.1:0",
                                 "/dev/ttyUSB0,57600", "/dev/ttyACM0", " udpin:127.0.0.1:0 "])  # fmt: skip
def test_good_connection_strings_pass(url: str) -> None:
    assert check_url(url) == url.strip()


@pytest.mark.parametrize(("url", "says"), [
    ("nonsense://x", "not a connection string"), ("udpin:0.0.0.0:x", "udpin:HOST:PORT"),
    ("tcp:127.0.0.1", "tcp:HOST:PORT"), ("udpout:127.0.0.1:0", "PORT 1..65535"),
    ("udpout::14550", "udpout:HOST:PORT"), ("/dev/ttyUSB0,fast", "DEVICE,BAUD"),
    ("", "empty"), ("14550", "not a connection string"),
])  # fmt: skip
def test_bad_connection_strings_say_what_a_good_one_looks_like(url: str, says: str) -> None:
    with pytest.raises(ValueError) as err:
        check_url(url)
    text = str(err.value)
    assert says in text and "e.g." in text
    assert "invalid literal" not in text
    with pytest.raises(ValueError):
        open_link(url)  # the same check where links are opened


@pytest.mark.parametrize(("command", "flag"), URL_FLAGS)
def test_every_url_flag_refuses_a_bad_url_before_starting(
    command: str, flag: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as done:
        cli.build_parser().parse_args([*command.split(), flag, "nonsense://x"])
    assert done.value.code == 2
    err = capsys.readouterr().err
    assert f"argument {flag}: not a connection string: 'nonsense://x'" in err
    assert URL_FORMS in err and "Traceback" not in err


class Started(Exception):
    """A child process would have been started."""


@pytest.mark.parametrize(("flag", "value", "says"), [
    ("--speedup", "-3", "speedup must be > 0"), ("--speedup", "fast", "not a number"),
    ("--rate-hz", "5", "10..10000 Hz"), ("--seed", "-1", "seed must be >= 0"),
    ("--battery-mah", "0", "must be > 0"), ("--home", "95,0,0", "out of range"),
    ("--gps-loss", "nan", "T >= 0"), ("--wind", "-2", "must be >= 0"),
    ("--rc-mode-slot", "7", "1..6"),
])  # fmt: skip
def test_sitl_checks_the_sim_flags_before_starting_anything(
    flag: str, value: str, says: str, capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:  # fmt: skip
    def no_start(*args: object, **kw: object) -> None:
        raise Started(args)

    monkeypatch.setattr(subprocess, "Popen", no_start)
    with pytest.raises(SystemExit) as done:
        cli.main(["sitl", "--no-gcs", flag, value])
    assert done.value.code == 2
    out, err = capsys.readouterr()
    assert out == "", "no banner"
    assert f"argument {flag}" in err and says in err, err


def test_sitl_forwards_the_checked_flags_as_given() -> None:
    from quadpilot.sitl import Endpoints, commands

    args = cli.build_parser().parse_args(["sitl", "--no-gcs", "--rate-hz", "250", "--seed", "7",
                                          "--wind", "3", "--wind-from", "90", "--battery-mah",
                                          "4000"])  # fmt: skip
    sim = commands(args, Endpoints(0))["sim"]
    for flag, value in (("--rate-hz", "250"), ("--seed", "7"), ("--wind", "3"),
                        ("--wind-from", "90"), ("--battery-mah", "4000")):  # fmt: skip
        assert sim[sim.index(flag) + 1] == value
    plain = commands(cli.build_parser().parse_args(["sitl"]), Endpoints(0))["sim"]
    assert "--wind" not in plain and "--gust" not in plain


def test_scenario_plot_without_matplotlib_fails_before_flying(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import sim.scenarios.catalog as catalog

    def flown(*args: object) -> None:
        raise AssertionError("the scenario was flown")

    monkeypatch.setattr(catalog, "run", flown)
    with monkeypatch.context() as m:
        m.setitem(sys.modules, "matplotlib", None)  # `import matplotlib` → ImportError
        assert cli.main(["scenario", "push", "--plot", str(tmp_path / "push.png")]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert "matplotlib" in err and "pip install 'quadpilot[plot]'" in err
    assert "nothing was flown" in err
    assert cli.main(["scenario", "push", "--plot", str(tmp_path / "no" / "push.png")]) == 2
    assert "no such directory" in capsys.readouterr().err


def _texts(fig: object) -> tuple[list[str], list[str], list[str]]:
    """(axis labels, legend entries, titles) of a matplotlib figure."""
    labels, legend, titles = [], [], []
    for ax in fig.axes:  # type: ignore[attr-defined]
        labels += [ax.get_xlabel(), ax.get_ylabel()]
        titles.append(ax.get_title())
        if ax.get_legend() is not None:
            legend += [t.get_text() for t in ax.get_legend().get_texts()]
    return labels, legend, titles


@pytest.mark.parametrize("name", ["push", "step-roll"])
def test_scenario_plots_are_readable_alone(name: str, tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    from sim.scenarios.catalog import run
    from sim.scenarios.report import plot_figure, save_plot
    from sim.scenarios.runner import ScenarioConfig

    cfg = ScenarioConfig(preset="tuned", seed=0)
    result = run(name, cfg)
    fig = plot_figure(result, cfg)
    labels, legend, titles = _texts(fig)
    assert fig._suptitle is not None  # type: ignore[attr-defined]
    title = fig._suptitle.get_text()  # type: ignore[attr-defined]
    assert name in title and "preset tuned" in title and "seed 0" in title
    assert "sim time (s)" in labels and "angle (°)" in labels
    if name == "push":
        rec = result.figures["recovery_time_s"]
        assert "±0.5° of level" in legend and any(e.startswith("push ") for e in legend)
        assert f"recovered {rec:.2f} s" in legend
        assert any("recovered" in t for t in titles)  # the zoomed panel
    else:
        settle = result.figures["step10_settling_time_s"]
        assert "2 % band" in legend and "step +10°" in legend
        assert f"settled {settle:.2f} s" in legend
        assert legend.count("2 % band") == 1  # one entry per kind of mark
        assert len(fig.axes) == 3  # the record and a zoom on each step
    out = tmp_path / f"{name}.png"
    save_plot(result, str(out), cfg)
    assert out.read_bytes()[:4] == b"\x89PNG"
