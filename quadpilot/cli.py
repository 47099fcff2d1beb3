"""``quadpilot``: the one console script; each subcommand has its own ``--help``."""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections.abc import Sequence


def _param_arg(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    try:
        return name.strip().upper(), float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{name}: not a number: {value!r}") from None


def _json_safe(x: object) -> object:
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def cmd_scenario(args: argparse.Namespace) -> int:
    from sim.scenarios.catalog import run
    from sim.scenarios.report import format_table, plot_available, save_plot
    from sim.scenarios.runner import ScenarioConfig, ScenarioError

    if args.plot:  # before flying: a missing plotter must not cost the whole flight
        why = plot_available()
        folder = os.path.dirname(os.path.abspath(args.plot))
        if why is None and not os.path.isdir(folder):
            why = f"--plot {args.plot}: no such directory {folder}; nothing was flown"
        if why is not None:
            print(f"quadpilot scenario: {why}", file=sys.stderr)
            return 2

    cfg = ScenarioConfig(
        preset=args.preset,
        params=dict(args.param),
        seed=args.seed,
        battery_mah=args.battery_mah,
        control_rate_hz=args.rate_hz,
        noise=not args.no_noise,
        gps_errors=not args.no_gps_errors,
        motor_lag=not args.no_motor_lag,
        transport=args.transport,
    )
    try:
        result = run(args.name, cfg)
    except (ScenarioError, KeyError, ValueError) as exc:
        print(f"quadpilot scenario: {exc}", file=sys.stderr)
        return 2
    if args.json:
        doc = {
            "scenario": result.name,
            "preset": cfg.preset,
            "seed": cfg.seed,
            "transport": cfg.transport,
            "params": cfg.params,
            "figures": {k: _json_safe(v) for k, v in result.figures.items()},
        }
        print(json.dumps(doc, indent=2, sort_keys=False))
    else:
        print(format_table(result, cfg))
    if args.plot:
        save_plot(result, args.plot, cfg)
        if not args.json:
            print(f"plot saved to {args.plot}")
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from gcs.bench import GOALS as GCS_GOALS
    from gcs.bench import gcs_figures
    from quadpilot.bench_launcher import GOALS as LAUNCHER_GOALS
    from quadpilot.bench_launcher import launcher_figures
    from sim.bench import GOALS, format_bench, run_bench

    trials = args.sigkill_trials if args.sigkill_trials is not None else 0 if args.quick else 200
    figures = run_bench(repeats=args.repeats, quick=args.quick, sigkill_trials=trials)
    figures.update(launcher_figures(quick=args.quick))
    figures.update(gcs_figures(quick=args.quick))
    GOALS.update(GCS_GOALS)
    GOALS.update(LAUNCHER_GOALS)
    print(json.dumps(figures, indent=2) if args.json else format_bench(figures))
    return 0


def cmd_params(args: argparse.Namespace) -> int:
    from autopilot.params import make_registry

    try:
        reg = make_registry(args.preset)
    except KeyError as exc:
        print(f"quadpilot params: {exc}", file=sys.stderr)
        return 2
    if args.meta_json:
        from autopilot.params import all_declarations
        from protocol.params import meta_json

        sys.stdout.write(meta_json(all_declarations()))
        return 0
    if args.save:
        reg.save_parm(args.save)
        print(f"{len(reg)} parameters saved to {args.save}")
        return 0
    if args.markdown:
        print("| name | default | min | max | unit | description |")
        print("|---|---|---|---|---|---|")
    for name in reg.names():
        d = reg.decl(name)
        if args.markdown:
            text = d.description.replace("|", "\\|")  # a bare | would split the cell
            print(f"| `{name}` | {reg[name]:g} | {d.min:g} | {d.max:g} | {d.unit} | {text} |")
        else:
            print(
                f"{name:<16} {reg[name]:>10g}  [{d.min:g} .. {d.max:g}] {d.unit:<12} "
                f"{d.description}"
            )
    return 0


def build_parser() -> argparse.ArgumentParser:
    from protocol.link import ArgumentParser  # a bad connection string: one line

    p = ArgumentParser(
        prog="quadpilot",
        description="quadpilot: a MAVLink quadcopter flight stack (flight core, 6-DOF sim).",
    )
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    from sim.scenarios.catalog import SCENARIOS

    sc = sub.add_parser(
        "scenario",
        help="fly a scripted experiment and print its figures",
        description="Fly a closed loop (Vehicle + simulator, in-process, no sockets; or with "
        "--transport udp through a real `quadpilot autopilot` process over MAVLink) and print "
        "the figures, taken from the simulator's true state. Same seed, same figures.",
    )
    sc.add_argument("name", choices=sorted(SCENARIOS), help="the scenario")
    sc.add_argument(
        "--preset",
        default="tuned",
        choices=["tuned", "paper-table6"],
        help="gain preset (default: tuned)",
    )
    sc.add_argument(
        "--param",
        action="append",
        default=[],
        type=_param_arg,
        metavar="NAME=VALUE",
        help="override a parameter (repeatable)",
    )
    sc.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    sc.add_argument("--battery-mah", type=float, default=2200.0, help="pack capacity (2200)")
    sc.add_argument("--rate-hz", type=float, default=400.0, help="control rate (400)")
    sc.add_argument("--no-noise", action="store_true", help="sensors without noise/bias/vibration")
    sc.add_argument("--no-motor-lag", action="store_true", help="ideal motors (no lag)")
    sc.add_argument(
        "--no-gps-errors", action="store_true", help="the GPS reports the truth (no noise/walk)"
    )
    sc.add_argument(
        "--transport",
        default="inprocess",
        choices=["inprocess", "udp"],
        help="inprocess (default): the flight core in this process; udp: a real autopilot "
        "process, this one the simulator and the pilot, all over MAVLink 2 on loopback",
    )
    sc.add_argument("--json", action="store_true", help="print one JSON object")
    sc.add_argument("--plot", metavar="FILE.png", help="save a plot of the response")
    sc.set_defaults(func=cmd_scenario)

    b = sub.add_parser(
        "bench",
        help="measure the speed of the core, the physics and the loop",
        description="Print speed figures as medians over repeated runs.",
    )
    b.add_argument("--json", action="store_true", help="print one JSON object")
    b.add_argument("--repeats", type=int, default=7, help="repeated runs per figure (7)")
    b.add_argument("--quick", action="store_true", help="fewer iterations (smoke test)")
    b.add_argument(
        "--sigkill-trials", type=int, default=None, metavar="N",
        help="autopilots SIGKILLed during PARAM_SET bursts, then reloaded (200; --quick: 0)",
    )  # fmt: skip
    b.set_defaults(func=cmd_bench)

    pa = sub.add_parser(
        "params",
        help="list the parameters (declarations) or write a .parm",
        description="List every parameter with default, range, unit, text.",
    )
    pa.add_argument("--preset", default="tuned", help="preset to show (tuned, paper-table6)")
    pa.add_argument("--markdown", action="store_true", help="as a Markdown table")
    pa.add_argument("--save", metavar="FILE.parm", help="write the values to a .parm file")
    pa.add_argument("--meta-json", action="store_true",
                    help="the declarations as JSON (what protocol/param_meta.json holds)")  # fmt: skip
    pa.set_defaults(func=cmd_params)

    # The process front ends (SITL): each module declares its own subcommand and flags.
    from autopilot.service import add_parser as add_autopilot_parser
    from gcs.cli import add_parser as add_gcs_parser
    from quadpilot import mission_cli, sitl
    from sim.server_cli import add_parser as add_sim_parser

    add_sim_parser(sub)
    add_autopilot_parser(sub)
    add_gcs_parser(sub)
    sitl.add_parser(sub)
    mission_cli.add_parser(sub)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except BrokenPipeError:  # e.g. `quadpilot params | head`: the reader left, nothing to say
        sys.stderr.close()
        return 0


if __name__ == "__main__":
    raise SystemExit(main())
