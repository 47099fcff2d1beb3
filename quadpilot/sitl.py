"""``quadpilot sitl``: sim + autopilot + the terminal GCS with matching ports, as one command.

The sim and the autopilot are child processes; the GCS runs in this process (it needs the
terminal) and watches them: if either dies it says so and quits; when it quits they are
stopped. ``--no-gcs`` runs only the two children and supervises them.

Each child is pinned to a core of its own by default (``--pin split``; the original design
pinned both to one core, see the README's "Departures"): measured here the lockstep runs 2.5× as fast split (400 Hz: 41.3× split vs
16.7× on one core — the context switches between the two processes cost more than the
cross-core round trip saves); ``--pin same`` puts both on one core (and turns the lockstep
polling off, see :func:`protocol.link.lockstep_spin_s`). Children
get the launcher's death as SIGTERM (Linux ``PR_SET_PDEATHSIG``) and are stopped by PID on
exit, Ctrl-C, SIGTERM or when either of them dies: no orphans. Instance ``-I N`` offsets the sysid by
N and every port by 10·N so several vehicles run side by side.
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import os
import random
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass

from protocol.link import SPIN_ENV, url_arg
from sim.server_cli import checked_text

SIM_PORT = 4560
GCS_PORT = 14550
API_PORT = 14540
PR_SET_PDEATHSIG = 1


@dataclass(frozen=True)
class Endpoints:
    """The ports of one SITL instance."""

    instance: int

    @property
    def sysid(self) -> int:
        return 1 + self.instance

    @property
    def sim_port(self) -> int:
        return SIM_PORT + 10 * self.instance

    @property
    def gcs_port(self) -> int:
        return GCS_PORT + 10 * self.instance

    @property
    def api_port(self) -> int:
        return API_PORT + 10 * self.instance


def ports_free(instance: int, host: str = "127.0.0.1") -> bool:
    """Every UDP port of SITL instance ``instance`` can be bound on ``host`` right now."""
    ep = Endpoints(instance)
    for port in (ep.sim_port, ep.gcs_port, ep.api_port):
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            try:
                s.bind((host, port))
            except OSError:
                return False
    return True


def ports_held(ep: Endpoints, gcs: bool, outs: list[str]) -> str:
    """Why this instance cannot start here (a port it would bind is held, an extra endpoint
    cannot be opened), or "": checked before any child starts. The ports it binds: the sim
    link's (the autopilot's) and, with the terminal GCS, the GCS port; the scripts port and,
    with ``--no-gcs``, the GCS port are for clients to listen on (they may already be)."""
    from protocol.ports import PortInUse, check_endpoint

    n = ep.instance
    mine = [(f"udpin:127.0.0.1:{ep.sim_port}", f"the sim link of instance {n} (another "
             f"quadpilot sitl -I {n}? try another -I)")]  # fmt: skip
    if gcs:
        mine.append((f"udpin:0.0.0.0:{ep.gcs_port}", f"the GCS port of instance {n} (another "
                     "GCS? try --no-gcs or another -I)"))  # fmt: skip
    for url, what in mine:
        try:
            check_endpoint(url)
        except PortInUse as exc:
            return f"{exc}: {what}"
        except ValueError as exc:
            return str(exc)
    for url in outs:
        try:
            check_endpoint(url)
        except (OSError, ValueError) as exc:
            return f"--out {exc}"
    return ""


def free_instance(lo: int = 20, hi: int = 200, seed: int | None = None) -> int:
    """An instance number in ``lo..hi`` whose ports are free now (tests, benchmarks)."""
    rng = random.Random(os.getpid() if seed is None else seed)
    for _ in range(100):
        n = rng.randint(lo, hi)
        if ports_free(n):
            return n
    raise RuntimeError(f"no SITL instance {lo}..{hi} with free loopback ports")


def child_setup(core: int | None) -> None:
    """In the child before exec: die with the launcher, and keep to its core."""
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
    except OSError:
        pass
    if core is not None:
        with contextlib.suppress(OSError):
            os.sched_setaffinity(0, {core})


def commands(args: argparse.Namespace, ep: Endpoints) -> dict[str, list[str]]:
    py = sys.executable
    sim = [
        py, "-m", "sim",
        "--out", f"udpout:127.0.0.1:{ep.sim_port}",
        "--sysid", str(ep.sysid),
        "--rate-hz", args.rate_hz,
        "--speedup", str(args.speedup),
        "--seed", str(args.seed),
        "--battery-mah", args.battery_mah,
    ]  # fmt: skip
    if args.free_run:
        sim.append("--free-run")
    sim += ["--rc", args.rc, "--rc-mode-slot", args.rc_mode_slot]
    if float(args.wind):
        sim += ["--wind", args.wind, "--wind-from", args.wind_from]
    if float(args.gust):
        sim += ["--gust", args.gust]
    if args.home:
        sim += ["--home", args.home]
    if args.no_gps_errors:
        sim.append("--no-gps-errors")
    for flag in ("gps_glitch", "gps_loss"):
        if getattr(args, flag):
            sim += ["--" + flag.replace("_", "-"), getattr(args, flag)]
    autopilot = [
        py, "-m", "autopilot.service",
        "--sim", f"udpin:127.0.0.1:{ep.sim_port}",
        "--out", f"udpout:127.0.0.1:{ep.gcs_port}",
        "--out", f"udpout:127.0.0.1:{ep.api_port}",
        "--sysid", str(ep.sysid),
    ]  # fmt: skip
    for url in args.out:
        autopilot += ["--out", url]
    if args.state_dir:
        autopilot += ["--state-dir", args.state_dir]
    if getattr(args, "signing_passphrase", None) is not None:
        autopilot += ["--signing-passphrase", args.signing_passphrase]
    elif getattr(args, "signing_key", None) is not None:
        autopilot += ["--signing-key", str(args.signing_key)]
    return {"autopilot": autopilot, "sim": sim}


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sitl",
        help="run the simulator, the autopilot and the terminal GCS (software in the loop)",
        description="Start sim + autopilot with matching ports, pinned to cores, and the "
        "terminal GCS in this terminal; quitting the GCS (q) stops them, and they are stopped on "
        "Ctrl-C or when either dies. With --no-gcs connect any GCS to udpin:0.0.0.0:14550+10·I.",
    )
    p.add_argument("--no-gcs", action="store_true", help="do not start the terminal GCS")
    p.add_argument(
        "-I", "--instance", type=int, default=0, help="instance N: sysid 1+N, ports +10·N"
    )
    p.add_argument("--speedup", default="1", type=checked_text("--speedup"), metavar="N|max",
                   help="sim speed: a factor (1 = real time) or 'max'; lockstep either way: "
                   "a busy machine slows the clock, never changes the flight")  # fmt: skip
    p.add_argument("--free-run", action="store_true",
                   help="real-time bench with --speedup N: the sim does not wait for a late "
                   "answer, it flies on the last command (load can change the flight)")  # fmt: skip
    p.add_argument("--rate-hz", type=checked_text("--rate-hz"), default="400",
                   help="control rate (400)")  # fmt: skip
    p.add_argument("--rc", choices=("neutral", "none"), default="neutral",
                   help="the sim's transmitter, the vehicle's radio: 'neutral' (sticks centred, "
                   "throttle low; any client can arm) or 'none' (no radio)")  # fmt: skip
    p.add_argument("--rc-mode-slot", type=checked_text("--rc-mode-slot"), default="1",
                   metavar="1..6",
                   help="the transmitter's mode switch: FLTMODE slot (1)")  # fmt: skip
    p.add_argument("--seed", type=checked_text("--seed"), default="0",
                   help="sim random seed (0)")  # fmt: skip
    p.add_argument("--battery-mah", type=checked_text("--battery-mah"), default="2200",
                   help="pack capacity (2200)")  # fmt: skip
    p.add_argument("--wind", type=checked_text("--wind"), default="0",
                   help="steady wind speed, m/s")  # fmt: skip
    p.add_argument("--wind-from", type=checked_text("--wind-from"), default="0",
                   help="wind direction (from), deg")  # fmt: skip
    p.add_argument("--gust", type=checked_text("--gust"), default="0",
                   help="gust amplitude, m/s")  # fmt: skip
    p.add_argument("--home", metavar="LAT,LON,ALT", type=checked_text("--home"),
                   help="the sim's home (see quadpilot sim)")  # fmt: skip
    p.add_argument("--no-gps-errors", action="store_true", help="the GPS reports the truth")
    p.add_argument("--gps-glitch", metavar="T,S,N,E", type=checked_text("--gps-glitch"),
                   help="a GPS glitch (see quadpilot sim)")  # fmt: skip
    p.add_argument("--gps-loss", metavar="T[,S]", type=checked_text("--gps-loss"),
                   help="GPS loss (see quadpilot sim)")  # fmt: skip
    p.add_argument("--out", action="append", default=[], metavar="URL", type=url_arg,
                   help="an extra ground endpoint for the autopilot (repeatable)")  # fmt: skip
    p.add_argument("--state-dir", help="where the vehicle keeps its parameters")
    from gcs.cli import add_signing_flags

    add_signing_flags(p)  # to the autopilot and the GCS (README "Signing")
    p.add_argument("--pin", choices=("split", "same", "none"), default="split",
                   help="CPU pinning: a core each (default), both on one core, or none")  # fmt: skip
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.instance < 0 or args.instance > 200:
        print("quadpilot sitl: --instance must be 0..200", file=sys.stderr)
        return 2
    if args.free_run and str(args.speedup).strip().lower() == "max":
        print("quadpilot sitl: --free-run needs --speedup N (it paces to the wall clock), "
              "not max", file=sys.stderr)  # fmt: skip
        return 2
    try:
        from gcs.cli import signing_key_of

        signing_key_of(args)
    except (OSError, ValueError) as exc:
        print(f"quadpilot sitl: {exc}", file=sys.stderr)
        return 2
    ep = Endpoints(args.instance)
    why = ports_held(ep, not args.no_gcs, args.out)
    if why:
        print(f"quadpilot sitl -I {ep.instance}: {why}", file=sys.stderr)
        return 2
    cores = sorted(os.sched_getaffinity(0))
    pins: dict[str, int | None] = {"autopilot": None, "sim": None}
    if args.pin == "same" or (args.pin == "split" and len(cores) == 1):
        pins = {"autopilot": cores[-1], "sim": cores[-1]}
    elif args.pin == "split":
        pins = {"autopilot": cores[0], "sim": cores[-1]}
    cmds = commands(args, ep)
    children: dict[str, subprocess.Popen[bytes]] = {}

    def stop(*_: object) -> None:
        raise KeyboardInterrupt

    # Ctrl-C and SIGTERM stop everything, also when started with SIGINT ignored (a background
    # job of a non-interactive shell inherits that, and Python then installs no handler)
    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    try:
        env = dict(os.environ)
        if pins["autopilot"] is not None and pins["autopilot"] == pins["sim"]:
            env.setdefault(SPIN_ENV, "0")  # one core: polling would starve the peer
        for name in ("autopilot", "sim"):
            core = pins[name]
            children[name] = subprocess.Popen(
                cmds[name], env=env, preexec_fn=lambda core=core: child_setup(core)
            )
        banner = (
            f"quadpilot sitl -I {ep.instance}: sysid {ep.sysid}, sim link 127.0.0.1:{ep.sim_port}\n"
            f"  GCS:     udpin:0.0.0.0:{ep.gcs_port}   (e.g. mavproxy.py --master "
            f"udpin:0.0.0.0:{ep.gcs_port})\n"
            f"  scripts: udpin:0.0.0.0:{ep.api_port}\n"
            f"  cores: autopilot {pins['autopilot']}, sim {pins['sim']}; Ctrl-C stops everything"
        )
        print(banner, flush=True)
        if not args.no_gcs:
            return _run_gcs(args, ep, children)
        while True:
            code = _dead_child(children)
            if code is not None:
                return code
            time.sleep(0.2)  # supervising children, not waiting on a condition
    except KeyboardInterrupt:
        return 0
    finally:
        stop_all(children)


def _dead_child(children: dict[str, subprocess.Popen[bytes]]) -> int | None:
    """The launcher's exit status if a child has exited (it says which), else None."""
    for name, proc in children.items():
        code = proc.poll()
        if code is not None:
            print(f"quadpilot sitl: {name} exited ({code}); stopping", file=sys.stderr)
            return 1 if code else 0
    return None


def _run_gcs(args: argparse.Namespace, ep: Endpoints, children: dict) -> int:
    """The terminal GCS in this process (it needs the terminal); the children are watched
    from its timer: if one dies, the GCS says so and quits."""
    from pathlib import Path

    from gcs.app import build_app
    from gcs.cli import signing_key_of, state_dir_or_default
    from protocol.signing import KeyStore

    state = state_dir_or_default(Path(args.state_dir) if args.state_dir else None)
    key = signing_key_of(args)
    if key is None:  # the vehicle signs with a stored key: so does its GCS, on this machine
        with contextlib.suppress(OSError, ValueError):
            key = KeyStore(state, ep.sysid).load().key
    app = build_app(f"udpin:0.0.0.0:{ep.gcs_port}", state, signing_key=key)
    app.note(f"SITL -I {ep.instance}: sysid {ep.sysid}; scripts (pymavlink, MAVSDK) on "
             f"udpin:0.0.0.0:{ep.api_port}; q quits and stops the sim and the autopilot")  # fmt: skip

    def watch() -> None:
        for name, proc in children.items():
            if proc.poll() is not None:
                app.exit(message=f"quadpilot sitl: {name} exited ({proc.returncode}); stopping")

    app.watchers.append(watch)
    app.stick_control.stops_vehicle_on_quit = True  # q in the air says so before it quits
    app.run()
    return 1 if any(p.poll() is not None for p in children.values()) else 0


def stop_all(children: dict[str, subprocess.Popen[bytes]]) -> None:
    for proc in children.values():
        if proc.poll() is None:
            proc.terminate()
    deadline = time.monotonic() + 5.0
    for proc in children.values():
        try:
            proc.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5.0)
