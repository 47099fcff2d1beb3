"""The flight screen's "why not ready?" panel: the pre-arm state and the reasons the vehicle
gives now, asking the vehicle again when it says NOT READY without one.

* The reasons are the vehicle's own texts: ``PreArm: …`` and ArduPilot's arming-instant ``Arm: …``
  (kept by :class:`protocol.ground.state.VehicleView` for ``PREARM_MEMORY_S``).
* NOT READY (SYS_STATUS pre-arm bit clear) with no recent reason — after an auto-disarm, after
  a mission landed — makes :class:`PrearmAsker` send ``MAV_CMD_RUN_PREARM_CHECKS``: ArduPilot
  and quadpilot run their checks and say every failing one as a ``PreArm:`` STATUSTEXT (at most
  once every ``ASK_EVERY_S``; a vehicle that answers UNSUPPORTED is not asked again).
* Our vehicle without its simulator (no sensor sample yet, or "Sim link lost" said last) has no
  sensors at all: the panel says it is waiting for the simulator instead of listing every
  sensor as unhealthy.
"""

from __future__ import annotations

import math

from rich.text import Text

from protocol.ground.link import CommandResult, mavlink
from protocol.ground.state import VehicleView

RUN_PREARM_CHECKS = mavlink.MAV_CMD_RUN_PREARM_CHECKS
ASK_EVERY_S = 5.0
IDENTITY_WAIT_S = 2.0  # AUTOPILOT_VERSION is awaited this long after the first heartbeat
SIM_LOST, SIM_BACK = "Sim link lost", "Sim link back"
# SYS_STATUS sensor bits → names for "why not ready?"
SENSOR_NAMES = {
    0x1: "gyro", 0x2: "accelerometer", 0x4: "magnetometer", 0x8: "barometer", 0x20: "GPS",
    0x400: "rate control", 0x800: "attitude control", 0x1000: "yaw control",
    0x2000: "altitude control", 0x8000: "motor outputs", 0x10000: "RC receiver",
    0x200000: "AHRS", 0x2000000: "battery",
}  # fmt: skip


def waiting_for_sim(v: VehicleView | None) -> str:
    """Why our vehicle has no sensors: "" when it has them (or is not ours)."""
    if v is None or not v.is_quadpilot:
        return ""
    for line in reversed(v.status):
        if line.text.startswith(SIM_BACK):
            return ""
        if line.text.startswith(SIM_LOST):
            return "sim link lost: waiting for the simulator"
    if not math.isfinite(v.roll_deg):  # no ATTITUDE yet: the sim has not sent a sample
        return "waiting for the simulator (no sensor sample yet)"
    return ""


class PrearmAsker:
    """Asks a vehicle that is NOT READY without saying why to run its pre-arm checks."""

    def __init__(self) -> None:
        self._asked_s: dict[int, float] = {}
        self.unsupported: set[int] = set()

    def due(self, v: VehicleView | None, now_s: float) -> bool:
        """True when the command should go out now (and notes that it did)."""
        if v is None or v.armed or v.prearm_ok is not False or v.sysid in self.unsupported:
            return False
        if v.recent_prearm(now_s) or waiting_for_sim(v):
            return False
        if not v.version_known and now_s - v.first_heartbeat_s < IDENTITY_WAIT_S:
            return False  # who it is decides (ours without its sim has no checks to run yet)
        if now_s - self._asked_s.get(v.sysid, -math.inf) < ASK_EVERY_S:
            return False
        self._asked_s[v.sysid] = now_s
        return True

    def on_result(self, sysid: int, r: CommandResult) -> None:
        if r.result in (mavlink.MAV_RESULT_UNSUPPORTED, mavlink.MAV_RESULT_DENIED):
            self.unsupported.add(sysid)

    def asked(self, sysid: int, now_s: float) -> bool:
        return now_s - self._asked_s.get(sysid, -math.inf) < ASK_EVERY_S


def not_ready_text(v: VehicleView | None, now_s: float, asker: PrearmAsker | None = None) -> Text:
    """ "Why not ready?": the pre-arm bit, unhealthy sensors, the recent PreArm:/Arm: texts."""
    t = Text()
    if v is None:
        return t
    waiting = "" if v.armed else waiting_for_sim(v)
    if waiting:
        t.append(f"{waiting}\n", style="bold yellow")
        return t
    ok = v.prearm_ok
    if v.armed:
        t.append("armed\n", style="green")
    elif ok is True:
        t.append("ready to arm\n", style="bold green")
    elif ok is False:
        t.append("NOT READY\n", style="bold red")
    else:
        t.append("pre-arm state not reported\n", style="dim")
    bad = v.unhealthy_sensors()
    for bit, name in SENSOR_NAMES.items():
        if bad & bit:
            t.append(f"• {name} unhealthy\n", style="red")
    reasons = [] if v.armed else v.recent_prearm(now_s)[-6:]
    if ok is True:  # passed its pre-arm checks: only what the arming instant refused still holds
        reasons = [r for r in reasons if r.startswith("Arm:")]
    for text in reasons:
        t.append(f"• {text.removeprefix('PreArm: ')}\n", style="yellow")
    if ok is False and not v.armed and not reasons and not bad and asker is not None:
        if v.sysid in asker.unsupported:
            t.append("• the vehicle gives no reason\n", style="dim")
        elif asker.asked(v.sysid, now_s):
            t.append("• asking the vehicle why…\n", style="dim")
    return t
