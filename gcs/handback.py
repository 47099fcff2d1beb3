"""Who flies the vehicle once the GCS hands its sticks back (``x``, or quitting), and the
questions asked before doing that — or quitting — in the air, as ``D`` asks.

Released, RC_CHANNELS_OVERRIDE channels go back to the vehicle's own receiver; with none
heard, nobody flies it and the vehicle's RC-loss failsafe acts. The GCS decides from what it
has heard (:class:`ReceiverWatch`): SYS_STATUS' RC-receiver sensor bit (present and healthy)
seen while its own sticks were not overriding — while they are, the vehicle counts the
override as RC and that bit says nothing about the receiver — and RC_CHANNELS' RSSI (1–254: a
receiver reporting its signal; 0: no RC at all; 255: unknown, as ArduPilot without RSSI and the
sim's transmitter report it). A receiver lost while the GCS's sticks override it is not seen. The failsafe's action comes from the vehicle's
``FS_THR_ENABLE`` (ArduCopter) or ``FS_RC_ENABLE`` (quadpilot) when the parameters are known.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

from protocol.ground.state import VehicleView

RC_RECEIVER_BIT = 0x10000  # MAV_SYS_STATUS_SENSOR_RC_RECEIVER
RSSI_UNKNOWN = 255

# ArduCopter FS_THR_ENABLE: what the RC-loss failsafe does
FS_THR_ACTIONS = {
    1: "RTL", 2: "RTL (or carry on an AUTO mission)", 3: "LAND", 4: "SmartRTL, else RTL",
    5: "SmartRTL, else LAND", 6: "a DO_LAND_START mission, else RTL", 7: "BRAKE, else LAND",
}  # fmt: skip


@dataclass
class ReceiverWatch:
    """What the GCS has seen of the vehicle's own receiver (see module)."""

    heard: bool | None = None  # None: never seen without our sticks
    throttle_us: int = 0  # its throttle channel when last seen without our sticks (0: unknown)

    def observe(self, v: VehicleView, overriding: bool) -> None:
        rssi = v.rc_rssi
        if 0 < rssi < RSSI_UNKNOWN:
            self.heard = True  # a receiver says how well it hears its transmitter
        elif rssi == 0 and v.rc_pwm_us:
            self.heard = False  # the vehicle has no RC at all
        if overriding or not v.have_sys_status:
            return
        bit = v.sensors_present & v.sensors_health & RC_RECEIVER_BIT
        self.heard = bool(bit) and rssi != 0
        if self.heard and len(v.rc_pwm_us) >= 3 and v.rc_pwm_us[2] > 0:
            self.throttle_us = v.rc_pwm_us[2]


def failsafe_action(values: Mapping[str, float]) -> str:
    """What the vehicle's RC-loss failsafe will do, from its parameters."""
    thr = values.get("FS_THR_ENABLE")
    if thr is not None and math.isfinite(thr):
        if int(thr) == 0:
            return "FS_THR_ENABLE is 0: no RC failsafe is enabled, nothing will control it"
        return f"it flies {FS_THR_ACTIONS.get(int(thr), f'FS_THR_ENABLE {thr:g}')}"
    rc = values.get("FS_RC_ENABLE")  # quadpilot
    if rc is not None and math.isfinite(rc):
        if int(rc) == 0:
            return "FS_RC_ENABLE is 0: no RC failsafe is enabled, nothing will control it"
        where = {2: "RTL in the position modes, AUTO carries on", 3: "LAND in the position modes",
                 5: "LAND in the position modes"}.get(int(rc), "RTL in the position modes")  # fmt: skip
        return f"it levels off and descends ({where}), then disarms"
    return "what its failsafe setting says (not read yet)"


def successor(watch: ReceiverWatch, values: Mapping[str, float],
              climb_rate: bool = False) -> tuple[bool, str]:  # fmt: skip
    """(a receiver takes over, who flies it then — a sentence). ``climb_rate``: the mode reads
    the throttle as a climb rate (a low receiver throttle is then a descent)."""
    if watch.heard:
        thr = ""
        if watch.throttle_us:
            pct = (watch.throttle_us - 1000) / 10
            thr = f" (its throttle was {pct:.0f} % when last seen"
            thr += ": in this mode a descent)" if climb_rate and pct < 40 else ")"
        return True, f"The vehicle's own RC receiver takes over, its sticks as they are{thr}."
    return False, ("Nobody will fly it: no RC receiver is heard, so it is an RC-loss failsafe: "
                   + failsafe_action(values) + ".")  # fmt: skip


def handback_question(watch: ReceiverWatch, values: Mapping[str, float],
                      climb_rate: bool = False) -> tuple[str, str]:  # fmt: skip
    """The question ``x`` asks in the air: (question, detail)."""
    _, who = successor(watch, values, climb_rate)
    return "Hand the sticks back in the air?", who


def quit_question(sticks_active: bool, watch: ReceiverWatch, values: Mapping[str, float],
                  stops_vehicle: bool, climb_rate: bool = False) -> tuple[str, str]:  # fmt: skip
    """The question ``q`` asks while the vehicle is armed in the air: (question, detail)."""
    if stops_vehicle:
        detail = "quadpilot sitl stops the sim and the autopilot with the GCS: the flight ends."
    elif sticks_active:
        detail = "The GCS's sticks go back first. " + successor(watch, values, climb_rate)[1]
    else:
        detail = "Its own RC keeps control; the GCS's telemetry and commands stop."
    return "Quit while the vehicle is flying?", detail
