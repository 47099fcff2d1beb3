"""``quadpilot gcs``: the command line of the terminal ground station."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

DEFAULT_CONNECT = "udpin:0.0.0.0:14550"


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "gcs",
        help="the terminal ground station (Textual)",
        description="Fly, arm, switch modes and tune the gains of any MAVLink vehicle from a "
        "terminal (80x24 and up). Records every session as a .tlog in <state dir>/logs/DATE/.",
    )
    from protocol.link import url_arg

    p.add_argument("--connect", default=DEFAULT_CONNECT, metavar="URL", type=url_arg,
                   help=f"pymavlink connection string (default {DEFAULT_CONNECT}); tcp:HOST:PORT, "
                   "udpout:HOST:PORT and serial DEVICE,BAUD work too")  # fmt: skip
    p.add_argument("--replay", type=Path, metavar="FILE.tlog",
                   help="play a recorded session back into the screens (read-only)")  # fmt: skip
    p.add_argument("--speed", type=float, default=1.0,
                   help="replay speed (1 = as recorded, 0 = as fast as possible)")  # fmt: skip
    p.add_argument("--state-dir", type=Path, default=None, metavar="DIR",
                   help="where logs/ goes (default $XDG_DATA_HOME/quadpilot)")  # fmt: skip
    add_signing_flags(p)
    p.set_defaults(func=run)
    return p


def add_signing_flags(p: argparse.ArgumentParser) -> None:
    """``--signing-passphrase TEXT`` | ``--signing-key FILE``: MAVLink 2 signing (README
    "Signing"); the same flags on ``quadpilot autopilot``, ``gcs`` and ``sitl``."""
    key = p.add_mutually_exclusive_group()
    key.add_argument("--signing-passphrase", metavar="TEXT",
                     help="sign with the key SHA-256(TEXT) (MAVProxy's `signing setup TEXT`)")  # fmt: skip
    key.add_argument("--signing-key", type=Path, metavar="FILE",
                     help="sign with the key in FILE (32 bytes, or 64 hex digits)")  # fmt: skip


def signing_key_of(args: argparse.Namespace) -> bytes | None:
    """The key the signing flags give (None: neither); ``ValueError``/``OSError`` if bad."""
    from protocol.signing import key_from_flags

    return key_from_flags(getattr(args, "signing_passphrase", None),
                          getattr(args, "signing_key", None))  # fmt: skip


def state_dir_or_default(path: Path | None) -> Path:
    from protocol.paths import default_state_dir

    return path if path is not None else default_state_dir()


def run(args: argparse.Namespace) -> int:
    from gcs.app import run_app

    if args.replay is not None and not args.replay.is_file():
        print(f"quadpilot gcs: no such log file: {args.replay}", file=sys.stderr)
        return 2
    if not args.speed >= 0:
        print("quadpilot gcs: --speed must be >= 0", file=sys.stderr)
        return 2
    if args.replay is None:  # a held port, a bad host: one line now, not a retrying screen
        from protocol.ports import check_endpoint

        try:
            check_endpoint(args.connect)
        except (OSError, ValueError) as exc:
            print(f"quadpilot gcs: {exc}", file=sys.stderr)
            return 2
    try:
        key = signing_key_of(args)
        return run_app(args.connect, state_dir_or_default(args.state_dir), args.replay, args.speed,
                       key)  # fmt: skip
    except (OSError, ValueError) as exc:
        print(f"quadpilot gcs: {exc}", file=sys.stderr)
        return 2
