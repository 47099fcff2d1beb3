"""The command line checks what it is given before it starts anything (in-process: argparse and
the subcommands' own checks, no child process): connection strings (one validator,
protocol.link.check_url, behind every --connect/--sim/--out flag), the sim flags `quadpilot
sitl` forwards, and `scenario --plot` without matplotlib; and the plots are readable alone.
Then what a string names (protocol.ports): a host that does not resolve, a missing device, a
port already held — one line and exit 2 on every command, checked over real processes once."""

from __future__ import annotations

import argparse
import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from protocol.link import URL_FORMS, check_url, open_link, url_arg
from protocol.ports import PortInUse, check_endpoint, port_holder
from quadpilot import cli

ROOT = Path(__file__).resolve().parents[1]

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


# ------------------------------------------------------------------ ports held, bad endpoints
@pytest.mark.parametrize(("url", "says"), [
    ("udpout:no.such.host.invalid:14550", "unknown host 'no.such.host.invalid'"),
    ("tcp:no.such.host.invalid:5760", "unknown host"),
    ("udpin:192.0.2.1:14550", "192.0.2.1 is not an address of this machine"),
    ("/dev/no-such-tty,57600", "no such serial device /dev/no-such-tty"),
])  # fmt: skip
def test_an_endpoint_that_cannot_be_opened_says_why_in_one_line(url: str, says: str) -> None:
    with pytest.raises(ValueError) as err:
        check_endpoint(url)
    assert says in str(err.value) and url in str(err.value) and "\n" not in str(err.value)


def test_a_held_port_is_refused_naming_the_holder() -> None:
    """pymavlink binds udpin with SO_REUSEADDR, so a second bind the same way would succeed and
    share the port: the probe binds without it. TCP: a second listener, refused too."""
    held = open_link("udpin:127.0.0.1:0")  # as a quadpilot process holds one
    tcp = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    try:
        port = held.port.getsockname()[1]
        for url in (f"udpin:127.0.0.1:{port}", f"udp:0.0.0.0:{port}"):
            with pytest.raises(PortInUse) as err:
                open_link(url)
            assert str(err.value) == (f"{url}: UDP port {port} is already in use by pid "
                                      f"{os.getpid()} ({port_holder(port).split('(', 1)[1]}")  # fmt: skip
        tcp.bind(("127.0.0.1", 0))
        tcp.listen()
        tport = tcp.getsockname()[1]
        with pytest.raises(PortInUse, match=f"TCP port {tport} is already in use by pid "):
            check_endpoint(f"tcpin:127.0.0.1:{tport}")
        check_endpoint("udpin:127.0.0.1:0")  # any free port: nothing to probe
    finally:
        held.close()
        tcp.close()
    open_link(f"udpin:127.0.0.1:{port}").close()  # let go: free again


def test_port_0_is_refused_on_the_command_line() -> None:
    """A listening flag on port 0 would take any free port: no peer could find it."""
    with pytest.raises(argparse.ArgumentTypeError, match=r"PORT 1\.\.65535"):
        url_arg("udpin:0.0.0.0:0")
    assert check_url("udpin:0.0.0.0:0") == "udpin:0.0.0.0:0"  # the library may


@pytest.fixture
def held_ports():  # type: ignore[no-untyped-def]
    """(UDP port, TCP port, SITL instance whose sim port is held): held by this process, the
    UDP ones with pymavlink's socket options (as a quadpilot process holds them)."""
    from quadpilot.sitl import Endpoints, free_instance

    held = open_link("udpin:127.0.0.1:0")
    instance = free_instance(seed=os.getpid())
    sitl_held = open_link(f"udpin:127.0.0.1:{Endpoints(instance).sim_port}")
    tcp = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    try:
        tcp.bind(("127.0.0.1", 0))
        tcp.listen()
        yield held.port.getsockname()[1], tcp.getsockname()[1], instance
    finally:
        held.close()
        sitl_held.close()
        tcp.close()


def _bad_runs(port: int, tport: int, instance: int) -> dict[str, str]:
    """Command line → what its one line of stderr says."""
    return {
        "autopilot --sim udpin:127.0.0.1:99999": "argument --sim: udpin: expected",  # the issue's
        "autopilot --out udpout:127.0.0.1:99999": "argument --out: udpout: expected",
        f"sim --out udpin:127.0.0.1:{port}": f"UDP port {port} is already in use by pid",
        f"gcs --connect udpin:0.0.0.0:{port}": f"UDP port {port} is already in use by pid",
        f"sitl --no-gcs -I {instance}": f"the sim link of instance {instance}",
        f"autopilot --sim tcpin:127.0.0.1:{tport}": f"TCP port {tport} is already in use",
        "autopilot --sim foo:127.0.0.1:4560": "not a connection string: 'foo:127.0.0.1:4560'",
        "gcs --connect udpout:no.such.host.invalid:14550": "unknown host",
        "sim --out udpin:192.0.2.1:4560": "not an address of this machine",
        "mission clear --connect /dev/no-such-tty,57600": "no such serial device",
        "sitl --no-gcs --out udpin:0.0.0.0:0": "argument --out: udpin: expected",
    }


SUBPROCESS_RUNS = ("autopilot --sim udpin", "sitl --no-gcs -I")  # the two


def test_bad_urls_and_held_ports_are_one_line_and_exit_2_on_every_command(
    held_ports: tuple[int, int, int], capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:  # fmt: skip
    """Each in this process (nothing may start: whatever would is replaced by a failure), and
    the issue's two as real processes started together (each costs a Python start-up): the
    traceback, and a second `sitl -I N`, which starts no child (no banner)."""
    import gcs.app
    from autopilot.service.service import Service

    def started(*args: object, **kw: object) -> None:
        raise Started(args)

    for target, name in ((subprocess, "Popen"), (gcs.app, "run_app"), (Service, "run")):
        monkeypatch.setattr(target, name, started)
    runs = _bad_runs(*held_ports)
    for args, says in runs.items():
        try:
            code = cli.main(args.split())
        except SystemExit as done:
            code = done.code
        out, err = capsys.readouterr()
        assert code == 2 and says in err and err.count("\n") == 1, (args, out, err)
    monkeypatch.undo()
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    real = [args for args in runs if args.startswith(SUBPROCESS_RUNS)]
    assert len(real) == 2
    procs: dict[str, subprocess.Popen[str]] = {}
    try:
        for args in real:
            procs[args] = subprocess.Popen(
                [sys.executable, "-m", "quadpilot.cli", *args.split()], stdin=subprocess.DEVNULL,
                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT, env=env,
            )  # fmt: skip
        for args, p in procs.items():
            out, err = p.communicate(timeout=120)
            assert p.returncode == 2, (args, out, err)
            assert runs[args] in err and "Traceback" not in err, (args, err)
            assert err.count("\n") == 1, (args, err)  # one line
            if args.startswith("sitl"):
                assert out == "", "sitl started something"
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
                p.wait(timeout=10)
