"""The ``sim`` command line (``quadpilot sim`` and ``python -m sim``): flag parsing and
validation, and :func:`run`, which opens the link and runs :class:`sim.server.SimServer`
until the duration, SIGINT or SIGTERM, then prints its one-line summary."""

from __future__ import annotations

import argparse
import math
import os
import signal
import sys
from collections.abc import Callable, Sequence
from typing import Any

from protocol import hil
from protocol.link import ArgumentParser, url_arg
from protocol.ports import PortInUse, check_endpoint
from sim.gps import DEFAULT_HOME, GpsSpec
from sim.server import SIM_COMPONENT_ID, SimServer
from sim.transmitter import Transmitter
from sim.transport import transport_for

DEFAULT_URL = "udpout:127.0.0.1:4560"


def _speedup(text: str) -> float | None:
    if text.strip().lower() == "max":
        return None
    return _check(_finite(text), lambda v: v > 0.0, f"speedup must be > 0 or 'max', got {text!r}")


def _check(v: Any, ok: Callable[[Any], bool], message: str) -> Any:
    """``v`` if ``ok(v)``, else an argparse error with ``message`` (the flags' range checks)."""
    if not ok(v):
        raise argparse.ArgumentTypeError(message)
    return v


def _finite(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be finite: {text!r}")
    return v


def _positive(text: str) -> float:
    return _check(_finite(text), lambda v: v > 0.0, f"must be > 0, got {text!r}")


def _non_negative(text: str) -> float:
    return _check(_finite(text), lambda v: not v < 0.0, f"must be >= 0, got {text!r}")


def _rate(text: str) -> float:
    msg = f"control rate must be 10..10000 Hz, got {text!r}"
    return _check(_positive(text), lambda v: 10.0 <= v <= 10_000.0, msg)


def _integer(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None


def _sysid(text: str) -> int:
    v = _integer(text)
    return _check(v, lambda v: 1 <= v <= 255, f"sysid must be 1..255, got {v}")


def _seed(text: str) -> int:
    v = _integer(text)
    return _check(v, lambda v: v >= 0, f"seed must be >= 0, got {v}")


def _triple(text: str) -> tuple[float, float, float]:
    parts = text.split(",")
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"expected three comma-separated numbers, got {text!r}")
    a, b, c = (_finite(p) for p in parts)
    return a, b, c


def _rc_rate(text: str) -> float:
    msg = f"RC rate must be 1..500 Hz, got {text!r}"
    return _check(_positive(text), lambda v: 1.0 <= v <= 500.0, msg)


def _mode_slot(text: str) -> int:
    v = _integer(text)
    return _check(v, lambda v: 1 <= v <= 6, f"FLTMODE slot must be 1..6, got {v}")


def _home(text: str) -> tuple[float, float, float]:
    lat, lon, alt = _triple(text)
    if not (-90.0 < lat < 90.0 and -180.0 <= lon <= 180.0):
        raise argparse.ArgumentTypeError(f"home LAT,LON out of range: {text!r}")
    return lat, lon, alt


def _glitch(text: str) -> tuple[float, float, float, float]:
    try:
        t, dur, n, e = (float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"GPS glitch needs T,S,N,E numbers: {text!r}") from None
    if not all(math.isfinite(x) for x in (t, dur, n, e)) or t < 0.0 or dur < 0.0:
        raise argparse.ArgumentTypeError(f"GPS glitch needs finite T, S >= 0: {text!r}")
    return t, dur, n, e


def _loss(text: str) -> tuple[float, float]:
    parts = text.split(",")
    try:
        t = float(parts[0])
        dur = float(parts[1]) if len(parts) == 2 else math.inf
    except (ValueError, IndexError):
        raise argparse.ArgumentTypeError(f"GPS loss needs T[,S] numbers: {text!r}") from None
    if len(parts) > 2 or not math.isfinite(t) or t < 0.0 or not dur >= 0.0:
        raise argparse.ArgumentTypeError(f"GPS loss needs T >= 0 and S >= 0: {text!r}")
    return t, dur


def gps_spec_from_args(args: argparse.Namespace) -> GpsSpec:
    """The receiver the ``--gps-*`` flags describe."""
    spec = GpsSpec(lag_ms=args.gps_lag_ms)
    if args.gps_glitch is not None:
        spec.glitch_at_s, spec.glitch_s, n, e = args.gps_glitch
        spec.glitch_offset_ne_m = (n, e)
    if args.gps_loss is not None:
        spec.loss_at_s, spec.loss_s = args.gps_loss
    return spec


def _start_ned(text: str) -> tuple[float, float, float]:
    n, e, d = _triple(text)
    if d > 0.0:
        raise argparse.ArgumentTypeError(f"start D must be <= 0 (the ground is D = 0): {text!r}")
    return n, e, d


FLAG_CHECKS: dict[str, Callable[[str], Any]] = {
    "--speedup": _speedup, "--rate-hz": _rate, "--seed": _seed, "--battery-mah": _positive,
    "--wind": _non_negative, "--wind-from": _finite, "--gust": _non_negative, "--home": _home,
    "--gps-glitch": _glitch, "--gps-loss": _loss, "--rc-mode-slot": _mode_slot,
}  # fmt: skip


def checked_text(flag: str) -> Callable[[str], str]:
    """An argparse ``type=`` for a launcher that forwards ``flag`` to the sim as text (``quadpilot
    sitl``): the sim's own check of ``flag``, run before anything starts; the text is kept."""
    check = FLAG_CHECKS[flag]

    def parse(text: str) -> str:
        check(text)
        return text.strip()

    parse.__name__ = flag.lstrip("-").replace("-", "_")  # argparse names it in its errors
    return parse


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The ``sim`` flags (shared by ``quadpilot sim`` and ``python -m sim``)."""
    p.add_argument(
        "--out",
        type=url_arg,
        default=DEFAULT_URL,
        metavar="URL",
        help=f"sim link, pymavlink syntax (default {DEFAULT_URL}; the autopilot binds udpin on it)",
    )
    p.add_argument(
        "--sysid",
        type=_sysid,
        default=1,
        metavar="N",
        help=f"system id of the vehicle (default 1); the sim is component {SIM_COMPONENT_ID}",
    )
    p.add_argument(
        "--rate-hz",
        type=_rate,
        default=400.0,
        metavar="HZ",
        help="control rate: one HIL_SENSOR ↔ HIL_ACTUATOR_CONTROLS exchange per "
        "period (default 400; physics runs at >= 1 kHz)",
    )
    p.add_argument(
        "--speedup",
        type=_speedup,
        default=1.0,
        metavar="N|max",
        help="N > 0 paces to the wall clock (1 = real time), 'max' runs as fast as the "
        "answers come (default 1). Both are lockstep: the physics waits for the answer to "
        "each sample, so a seed flies the same at any speed; a paced answer later than its "
        "deadline delays the wall clock and is counted (late_steps, max_lag_ms)",
    )
    p.add_argument(
        "--free-run",
        action="store_true",
        help="with --speedup N: a real-time bench, not lockstep: the sim never waits; an "
        "answer not in by its deadline is a late step that flies on the last command (the "
        "only mode where the machine's load can change a flight)",
    )
    p.add_argument("--seed", type=_seed, default=0, help="random seed (default 0)")
    p.add_argument(
        "--rc",
        choices=("neutral", "none"),
        default="neutral",
        help="the pilot's transmitter: 'neutral' (default) sends HIL_RC_INPUTS_RAW with the "
        "sticks centred, throttle low and ch5 at --rc-mode-slot, so any client can arm the "
        "vehicle; 'none' is no radio at all (RC-loss tests)",
    )
    p.add_argument(
        "--rc-hz",
        type=_rc_rate,
        default=50.0,
        metavar="HZ",
        help="transmitter frames per second of sim time (default 50)",
    )
    p.add_argument(
        "--rc-mode-slot",
        type=_mode_slot,
        default=1,
        metavar="N",
        help="the mode switch (ch5) position: FLTMODE slot 1..6 (default 1)",
    )
    p.add_argument(
        "--wind",
        type=_non_negative,
        default=0.0,
        metavar="SPEED",
        help="steady wind speed, m/s (default 0)",
    )
    p.add_argument(
        "--wind-from",
        type=_finite,
        default=0.0,
        metavar="DEG",
        help="direction the wind blows from, deg (0 = north, 90 = east; default 0)",
    )
    p.add_argument(
        "--gust",
        type=_non_negative,
        default=0.0,
        metavar="M/S",
        help="gust RMS per axis, m/s (default 0)",
    )
    p.add_argument(
        "--battery-mah",
        type=_positive,
        default=2200.0,
        metavar="MAH",
        help="pack capacity, mAh (default 2200; also sets the pack mass)",
    )
    p.add_argument(
        "--home",
        type=_home,
        default=DEFAULT_HOME,
        metavar="LAT,LON,ALT",
        help="position of NED origin: deg, deg, m AMSL (default "
        f"{DEFAULT_HOME[0]},{DEFAULT_HOME[1]},{DEFAULT_HOME[2]:g})",
    )
    p.add_argument(
        "--start-ned",
        type=_start_ned,
        default=(0.0, 0.0, 0.0),
        metavar="N,E,D",
        help="initial position from home, m (D <= 0; default 0,0,0 on the ground)",
    )
    p.add_argument(
        "--no-noise", action="store_true", help="sensors without noise, bias and vibration"
    )
    p.add_argument(
        "--no-gps-errors",
        action="store_true",
        help="the GPS reports the truth (no noise or walk; its rate and latency stay)",
    )
    p.add_argument(
        "--gps-lag-ms",
        type=_non_negative,
        default=GpsSpec.lag_ms,
        metavar="MS",
        help=f"GPS latency, ms (default {GpsSpec.lag_ms:g}; the vehicle's EST_GPS_DELAY)",
    )
    p.add_argument(
        "--gps-glitch",
        type=_glitch,
        default=None,
        metavar="T,S,N,E",
        help="GPS glitch: from T s of sim time for S s the fix jumps N m north, E m east",
    )
    p.add_argument(
        "--gps-loss",
        type=_loss,
        default=None,
        metavar="T[,S]",
        help="GPS loss (no fix) from T s of sim time, for S s (default: for good)",
    )
    p.add_argument(
        "--duration",
        type=_positive,
        default=None,
        metavar="S",
        help="stop after S seconds of sim time (default: run until Ctrl-C/SIGTERM)",
    )
    p.add_argument(
        "--record",
        metavar="FILE.csv",
        default=None,
        help="write the true trajectory every step (time_us, NED position, "
        "quaternion, body rates, motor rpm; repr floats)",
    )


DESCRIPTION = (
    "The simulator process: 6-DOF physics in lockstep with an autopilot over MAVLink "
    "(HIL_SENSOR + HIL_GPS 10 Hz (noise, walk, 150 ms lag) + HIL_STATE_QUATERNION out, HIL_ACTUATOR_CONTROLS in). "
    f"Accepts COMMAND_LONG {hil.CMD_SIM_PUSH} (push: p1..3 force N NED, p4 duration s, p5..7 "
    f"torque N·m body), {hil.CMD_SIM_WIND} (wind: p1 speed m/s, p2 from deg, p3 gust m/s) and "
    f"{hil.CMD_SIM_RC} (the transmitter: p1..p5 ch1..ch5 µs, 0 = unchanged; p6 1 = radio off, "
    f"0 = on), {hil.CMD_SIM_GPS} (the GPS: p1 1 = lost, 0 = back) and {hil.CMD_SIM_BATTERY} "
    "(a battery fault: p1 volts the pack reads low by, 0 = none) on the link. Prints a "
    "one-line summary on exit (also on Ctrl-C / SIGTERM)."
)


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``sim`` subcommand to a ``quadpilot`` subparsers object."""
    p = subparsers.add_parser(
        "sim", help="run the simulator process (lockstep over MAVLink)", description=DESCRIPTION
    )
    add_arguments(p)
    p.set_defaults(func=run)
    return p


def build_parser(prog: str = "python -m sim") -> argparse.ArgumentParser:
    p = ArgumentParser(prog=prog, description=DESCRIPTION)
    add_arguments(p)
    return p


def run(args: argparse.Namespace) -> int:
    """Run the simulator; 0 on a clean end (duration, SIGINT, SIGTERM), 1 if the link fails."""
    from protocol.link import open_link
    from sim.world import SimConfig, Simulation

    if args.free_run and args.speedup is None:
        print("sim: error: argument --free-run: needs --speedup N (it paces to the wall "
              "clock), not max", file=sys.stderr)  # fmt: skip
        return 2
    try:  # before the physics is built (a first start compiles it): a bad --out says so now
        check_endpoint(args.out)
    except (PortInUse, ValueError) as exc:
        print(f"sim: {exc}", file=sys.stderr)
        return 2
    try:
        cfg = SimConfig(
            seed=args.seed,
            battery_mah=args.battery_mah,
            control_rate_hz=args.rate_hz,
            noise=not args.no_noise,
            wind_speed_mps=args.wind,
            wind_from_deg=args.wind_from,
            gust_mps=args.gust,
            initial_position_ned_m=tuple(args.start_ned),
            gps=gps_spec_from_args(args),
            gps_errors=not args.no_gps_errors,
            home=tuple(args.home),
        )
        sim = Simulation(cfg)
    except ValueError as exc:
        print(f"sim: {exc}", file=sys.stderr)
        return 2
    try:
        link = open_link(args.out, args.sysid, SIM_COMPONENT_ID)
        transport = transport_for(link)
    except (PortInUse, ValueError) as exc:  # the URL's own words: a usage error, nothing ran
        print(f"sim: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"sim: cannot open {args.out}: {exc}", file=sys.stderr)
        return 1
    record = None
    if args.record:
        try:
            record = open(args.record, "w", encoding="ascii", buffering=1 << 16)  # noqa: SIM115
        except OSError as exc:
            print(f"sim: cannot write {args.record}: {exc}", file=sys.stderr)
            transport.close()
            return 1
    tx = None if args.rc == "none" else Transmitter(args.rc_hz, args.rc_mode_slot)
    server = SimServer(
        sim, transport, link.mav, speedup=args.speedup, free_run=args.free_run,
        duration_s=args.duration, transmitter=tx, record=record,
    )  # fmt: skip

    def _stop(signum: int, _frame: object) -> None:
        server.stop_requested = True

    old = {s: signal.signal(s, _stop) for s in (signal.SIGINT, signal.SIGTERM)}
    mode = "max" if args.speedup is None else f"{args.speedup:g}x"
    mode += ", free run" if args.free_run else ", lockstep"
    print(
        f"sim: {args.out} sysid {args.sysid} comp {SIM_COMPONENT_ID}, {args.rate_hz:g} Hz, "
        f"speedup {mode}, seed {args.seed}, pid {os.getpid()}",
        flush=True,
    )
    try:
        server.run()
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        if record is not None:
            record.close()
        transport.close()
    print(server.summary(), flush=True)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return run(args)
