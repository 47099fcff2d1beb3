"""``quadpilot mission upload|download|clear|fly``: mission files to and from a vehicle, and a
mission flown from one command, over :mod:`protocol.client`.

The default link is the scripts port of SITL instance 0 (``udpin:127.0.0.1:14540``, README
"Position flight and scripts"; ``-I N`` for instance N, ``--connect URL`` for anything else).
Files are read and written by :mod:`protocol.mission_files` (``.plan`` or ``.waypoints``).
Exit status: 0 done; 1 the vehicle refused, stopped answering or a wait timed out (one line on
stderr says which and why); 2 a bad file or arguments.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import TextIO

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from protocol import mission as pm
from protocol.client import (
    ClientTimeout,
    CommandError,
    ConnectTimeout,
    LinkLostError,
    MissionError,
    Telemetry,
    Vehicle,
    connect,
)
from protocol.client.errors import mav_result_name
from protocol.client.reader import Subscription
from protocol.link import url_arg
from protocol.mission_files import (
    WPL_SUFFIXES,
    MissionFile,
    MissionFileError,
    read_mission_file,
    write_mission_file,
)
from protocol.ports import PortInUse
from quadpilot.sitl import API_PORT

TYPES = {"mission": (pm.MISSION,), "fence": (pm.FENCE,), "rally": (pm.RALLY,),
         "all": (pm.MISSION, pm.FENCE, pm.RALLY)}  # fmt: skip
M_PER_DEG = 6378137.0 * math.pi / 180.0
BAR_CELLS = 24
COMPLETE = mavlink.MISSION_STATE_COMPLETE


class Failure(Exception):
    """A one-line reason to stop with exit status ``code``."""

    def __init__(self, text: str, code: int = 1) -> None:
        super().__init__(text)
        self.code = code


class Output:
    """Progress to ``stream``: a bar redrawn in place on a terminal, a line per event else."""

    def __init__(self, stream: TextIO) -> None:
        self.stream = stream
        self.tty = stream.isatty()
        self._status = False  # a status line is on screen (tty)

    def line(self, text: str) -> None:
        if self._status:
            self.stream.write("\r\x1b[2K")
            self._status = False
        self.stream.write(text + "\n")
        self.stream.flush()

    def end(self) -> None:
        """Leave the status line (before an error is printed)."""
        if self._status:
            self.stream.write("\n")
            self.stream.flush()
            self._status = False

    def status(self, text: str) -> None:
        """Redrawn in place on a terminal; elsewhere not shown (see :meth:`line`)."""
        if self.tty:
            self.stream.write("\r\x1b[2K" + text)
            self.stream.flush()
            self._status = True

    def transfer(self, label: str) -> Callable[[int, int], None]:
        def progress(done: int, total: int) -> None:
            self.status(f"{label:<8} {bar(done / total if total else 1.0)} {done}/{total}")

        return progress


def bar(fraction: float) -> str:
    n = round(max(0.0, min(1.0, fraction)) * BAR_CELLS)
    return "[" + "#" * n + "-" * (BAR_CELLS - n) + f"] {100 * fraction:3.0f}%"


def command_label(command: int) -> str:
    entry = mavlink.enums["MAV_CMD"].get(command)
    return entry.name.removeprefix("MAV_CMD_") if entry is not None else str(command)


# --- the actions -----------------------------------------------------------------------------
def _open(args: argparse.Namespace) -> Vehicle:
    url = args.connect or f"udpin:127.0.0.1:{API_PORT + 10 * args.instance}"
    try:
        return connect(url, sysid=args.sysid, timeout_s=args.timeout)
    except ConnectTimeout:
        raise Failure(f"no vehicle heartbeat on {url} within {args.timeout:g} s") from None
    except (PortInUse, ValueError) as exc:  # a bad URL or a port held: a usage error
        raise Failure(str(exc), 2) from None  # it names the URL
    except OSError as exc:
        raise Failure(f"cannot open {url}: {exc}") from None


def _upload(v: Vehicle, f: MissionFile, out: Output, timeout_s: float) -> None:
    for t, items in f.lists().items():
        if not items:
            continue
        name = pm.TYPE_NAMES[t]
        try:
            v.upload_items(items, t, timeout_s=timeout_s, progress=out.transfer(name))
        except MissionError as exc:
            raise Failure(str(exc)) from None
        out.line(f"{name}: {len(items)} items uploaded")


def cmd_upload(args: argparse.Namespace, out: Output) -> int:
    f = read_mission_file(args.file)
    if not any(f.lists().values()):
        raise Failure(f"{args.file}: no items to upload", 2)
    with _open(args) as v:
        _upload(v, f, out, args.timeout)
    return 0


def cmd_download(args: argparse.Namespace, out: Output) -> int:
    path: Path = args.file
    kind = args.type or ("mission" if path.suffix.lower() in WPL_SUFFIXES else "all")
    if kind == "all" and path.suffix.lower() in WPL_SUFFIXES:
        raise Failure(f"a {path.suffix} file holds one list: --type mission|fence|rally, or "
                      "write a .plan", 2)  # fmt: skip
    f = MissionFile()
    with _open(args) as v:
        for t in TYPES[kind]:
            name = pm.TYPE_NAMES[t]
            items = v.download_items(t, timeout_s=args.timeout, progress=out.transfer(name))
            f.lists()[t].extend(items)
            out.line(f"{name}: {len(items)} items downloaded")
    write_mission_file(path, f)
    out.line(f"wrote {path}")
    return 0


def cmd_clear(args: argparse.Namespace, out: Output) -> int:
    kind = args.type or "mission"
    mtype = mavlink.MAV_MISSION_TYPE_ALL if kind == "all" else TYPES[kind][0]
    with _open(args) as v:
        v.clear_items(mtype, timeout_s=args.timeout)
    out.line(f"cleared {'mission, fence and rally' if kind == 'all' else kind}")
    return 0


def cmd_fly(args: argparse.Namespace, out: Output) -> int:
    """Upload, wait ready, arm in GUIDED (AUTO is not armable, as in ArduCopter), MISSION_START,
    then show progress until the vehicle has landed and disarmed."""
    f = read_mission_file(args.file)
    if len(f.mission) < 2:
        raise Failure(f"{args.file}: no mission items to fly (item 0 is home)", 2)
    with _open(args) as v:
        _upload(v, f, out, args.timeout)
        try:
            v.wait_ready(args.ready_timeout)
        except ClientTimeout as exc:
            raise Failure(f"vehicle not ready: {exc}") from None
        _refused("mode GUIDED", lambda: v.set_mode("GUIDED", timeout_s=args.timeout))
        _refused("arming", lambda: v.arm(timeout_s=args.timeout))
        try:
            _refused("mission start", lambda: v.start_mission(timeout_s=args.timeout))
        except Failure:
            with contextlib.suppress(CommandError, TimeoutError):  # not left armed on the ground
                v.disarm(timeout_s=args.timeout)
            raise
        out.line(f"mission started: {len(f.mission) - 1} items")
        return _follow(v, f.mission, out, args.fly_timeout)


def _refused(what: str, step: Callable[[], object]) -> None:
    """``step()``; a refusal becomes a Failure with the vehicle's reason (or its result)."""
    try:
        step()
    except CommandError as exc:
        raise Failure(f"{what} refused: {exc.reason or mav_result_name(exc.result)}") from None


def _distance_m(t: Telemetry, it: pm.MissionItem) -> float:
    if it.command not in pm.POSITIONAL or (it.x == 0 and it.y == 0) or not t.has_position:
        return math.nan
    dn = (it.lat_deg - t.lat_deg) * M_PER_DEG
    de = (it.lon_deg - t.lon_deg) * M_PER_DEG * math.cos(math.radians(t.lat_deg))
    return math.hypot(dn, de)


def _follow(v: Vehicle, mission: list[pm.MissionItem], out: Output, timeout_s: float) -> int:
    """Progress until disarmed on the ground; 0 when the mission ran to its end in AUTO. Every
    MISSION_CURRENT is read (the vehicle sends one on each change), so an item flown faster
    than the display refreshes (SITL at --speedup max) is still listed."""
    with v.messages(lambda m: m.get_type() == "MISSION_CURRENT") as currents:
        return _follow_items(v, mission, out, timeout_s, currents)


def _follow_items(
    v: Vehicle, mission: list[pm.MissionItem], out: Output, timeout_s: float,
    currents: Subscription,
) -> int:  # fmt: skip
    total = len(mission)
    deadline = time.monotonic() + timeout_s
    texts_seen = v.telemetry().statustext_count
    last_seq, last_mode, left_auto = -1, "", ""
    furthest = 0
    while True:
        try:
            t = v.wait_until(lambda t: not t.armed and t.on_ground, 0.25, "landed")
            done = True
        except LinkLostError:
            raise Failure("the vehicle stopped answering (no heartbeat for "
                          f"{v.heartbeat_timeout_s:g} s)") from None  # fmt: skip
        except ClientTimeout:
            t, done = v.telemetry(), False
        new = t.statustext_count - texts_seen
        for text in t.statustexts[len(t.statustexts) - min(new, len(t.statustexts)):]:
            out.line(f"vehicle: {text}")
        texts_seen = t.statustext_count
        seq = t.mission_seq
        if t.mode != last_mode:
            if last_mode == "AUTO" and not left_auto and not done:
                left_auto = t.mode
            last_mode = t.mode
            out.line(f"mode {t.mode}")
        while (mc := currents.get(0.0)) is not None:
            if mc.seq != last_seq and 0 <= mc.seq < total:
                last_seq = mc.seq
                furthest = max(furthest, mc.seq)
                out.line(f"item {mc.seq}/{total - 1}: {command_label(mission[mc.seq].command)}")
        it = mission[seq] if 0 <= seq < total else None
        dist = _distance_m(t, it) if it is not None else math.nan
        away = f"{dist:6.1f} m away" if math.isfinite(dist) else "         -    "
        frac = (furthest - 1) / (total - 2) if total > 2 else 1.0
        out.status(f"item {max(seq, 0)}/{total - 1} {away}  alt {t.alt_rel_m:5.1f} m  "
                   f"{t.mode:<8} {bar(frac if not done else 1.0)}")  # fmt: skip
        if done:
            break
        if time.monotonic() > deadline:
            raise Failure(f"timed out after {timeout_s:g} s at item {seq}/{total - 1} "
                          f"(mode {t.mode}; the vehicle flies on)")  # fmt: skip
    if left_auto:
        raise Failure(f"landed, but not by the mission: it left AUTO for {left_auto} at item "
                      f"{furthest}/{total - 1}")  # fmt: skip
    if t.mission_state != COMPLETE and furthest < total - 1:
        raise Failure(f"landed at item {furthest}/{total - 1}: the mission did not finish")
    out.line(f"mission complete: landed and disarmed ({total - 1} items)")
    return 0


# --- the command line ------------------------------------------------------------------------
ACTIONS = {"upload": cmd_upload, "download": cmd_download, "clear": cmd_clear, "fly": cmd_fly}


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "mission",
        help="upload, download, clear or fly a mission file (.plan or .waypoints)",
        description="Mission files to and from a vehicle over MAVLink, and a mission flown "
        "from one command. Exit status 0 done, 1 refused / no answer / timed out, 2 bad file.",
    )
    acts = p.add_subparsers(dest="action", required=True, metavar="ACTION")
    helps = {
        "upload": "send the mission, fence and rally lists the file holds",
        "download": "write what the vehicle has (the format by the suffix)",
        "clear": "clear the vehicle's lists",
        "fly": "upload, arm in GUIDED, MISSION_START, follow it until landed and disarmed",
    }
    for name, text in helps.items():
        a = acts.add_parser(name, help=text, description=text)
        if name != "clear":
            a.add_argument("file", type=Path, metavar="FILE", help=".plan, .waypoints or .txt")
        if name in ("download", "clear"):
            a.add_argument("--type", choices=sorted(TYPES), default=None,
                           help="which list (download: all for a .plan, mission for a "
                           ".waypoints; clear: mission)")  # fmt: skip
        a.add_argument("--connect", metavar="URL", default=None, type=url_arg,
                       help=f"pymavlink connection string (default udpin:127.0.0.1:{API_PORT}, "
                       "the SITL scripts port)")  # fmt: skip
        a.add_argument("-I", "--instance", type=int, default=0,
                       help="SITL instance N: the scripts port +10·N (without --connect)")
        a.add_argument("--sysid", type=int, default=None, help="the vehicle (default: the first "
                       "heard)")  # fmt: skip
        a.add_argument("--timeout", type=float, default=30.0, metavar="S",
                       help="for the heartbeat, each transfer and each command (30 s)")
        if name == "fly":
            a.add_argument("--ready-timeout", type=float, default=120.0, metavar="S",
                           help="for a GPS fix and home (120 s)")
            a.add_argument("--fly-timeout", type=float, default=900.0, metavar="S",
                           help="for the whole flight, wall clock (900 s)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    out = Output(sys.stdout)
    prog = f"quadpilot mission {args.action}"
    try:
        return ACTIONS[args.action](args, out)
    except Failure as exc:
        out.end()
        print(f"{prog}: {exc}", file=sys.stderr)
        return exc.code
    except MissionFileError as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return 2
    except LinkLostError:
        print(f"{prog}: the vehicle stopped answering", file=sys.stderr)
        return 1
    except (MissionError, CommandError, TimeoutError) as exc:
        out.end()
        print(f"{prog}: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
