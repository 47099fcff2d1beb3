"""Fly examples/square.plan from a script with protocol.client (README "Missions from a script").

    quadpilot sitl --no-gcs --speedup max &      # or any vehicle: --connect URL
    python examples/fly_square.py [PLAN] [--connect URL]

Uploads the mission, waits for a GPS fix and home, arms in GUIDED (AUTO is not armable, as in
ArduCopter), starts the mission (MISSION_START switches to AUTO) and prints each item as the
vehicle reaches it, until it has landed and disarmed. Exit status 1 with the vehicle's reason
when it refuses anything.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from protocol.client import ClientTimeout, CommandError, MissionError, Telemetry, connect
from protocol.mission_files import read_mission_file


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("plan", nargs="?", type=Path, default=Path(__file__).with_name("square.plan"))
    ap.add_argument("--connect", default="udpin:127.0.0.1:14540", help="the scripts port")
    args = ap.parse_args()
    mission = read_mission_file(args.plan).mission
    try:
        with connect(args.connect) as v:
            v.upload_mission(mission)
            v.wait_ready(timeout_s=120)
            v.set_mode("GUIDED")
            v.arm()
            v.start_mission()
            seen = -1

            def landed(t: Telemetry) -> bool:
                nonlocal seen
                if t.mission_seq != seen:
                    seen = t.mission_seq
                    print(f"item {seen}/{len(mission) - 1}  alt {t.alt_rel_m:.1f} m  {t.mode}")
                return not t.armed and t.on_ground

            v.wait_until(landed, timeout_s=600, what="landed and disarmed")
    except (CommandError, MissionError, ClientTimeout) as exc:
        print(f"fly_square: {exc}", file=sys.stderr)
        return 1
    print("landed and disarmed")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
