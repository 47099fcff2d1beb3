"""What the vehicle does when a failsafe starts while it is armed: ArduCopter's actions for GCS
loss (``FS_GCS_ENABLE``), the battery (``BATT_FS_LOW_ACT``, ``BATT_FS_CRT_ACT``) and position
loss (``FS_EKF_ACTION``). Each acts once, in the step the failsafe starts, by a mode change the
operator sees; when the cause goes away the vehicle stays in that mode and the pilot (or a GCS)
takes over by changing mode, as in ArduCopter. RC loss is flown for as long as it lasts: the
level descent in the pilot-flown modes, in the others what :func:`rc_plan` says
(``FS_RC_ENABLE``, ArduCopter's FS_THR_ENABLE values), switched to by
``Vehicle._position_failsafe``.

The rules, in ArduCopter's order (``should_disarm_on_failsafe``, ``do_failsafe_action``):

* on the ground (landed, or still in the arming delay) an action disarms;
* a vehicle landing (LAND) keeps landing: an RTL or ALT_HOLD action never lifts it again;
* RTL when RTL can be entered (a position and a home), else LAND;
* there is no SmartRTL: "SmartRTL or RTL" is RTL and "SmartRTL or LAND" is LAND, as ArduCopter
  does when SmartRTL is unavailable;
* position loss acts only in a mode that needs the position (``FS_EKF_ACTION`` 3: in every
  mode); ALT_HOLD (2) only with live pilot input, else LAND (ArduCopter: not while in RC
  failsafe).

Each function returns what was done, for the STATUSTEXT (``Failsafe: GCS lost: RTL``): a mode
name, ``disarmed (landed)``, ``AUTO continues``, or "" when nothing was (only announced).
"""

from __future__ import annotations

from autopilot import nav_modes as nm
from autopilot.commands import VehicleCommands
from autopilot.failsafe import (
    BATT_LAND,
    BATT_NONE,
    BATT_SMARTRTL_OR_LAND,
    EKF_ALT_HOLD,
    EKF_LAND_EVEN_STABILIZE,
    GCS_AUTO_OR_RTL,
    GCS_LAND,
    GCS_SMARTRTL_OR_LAND,
    RC_AUTO_OR_RTL,
    RC_LAND,
    RC_SMARTRTL_OR_LAND,
    Failsafe,
)
from autopilot.modes import ALT_HOLD

_RC = int(Failsafe.RC)
_GCS = int(Failsafe.GCS)
_GPS = int(Failsafe.GPS)
_BATT_LOW = int(Failsafe.BATTERY_LOW)
_BATT_CRT = int(Failsafe.BATTERY_CRITICAL)
#: The failsafes that act here, in the order they act when several start in one step (a
#: critical battery last: its LAND is not undone by another's RTL).
ACTED = (_GCS, _GPS, _BATT_LOW, _BATT_CRT)
ACTED_BITS = _GCS | _GPS | _BATT_LOW | _BATT_CRT

LANDED = "disarmed (landed)"


def respond_all(v: VehicleCommands, started: int) -> dict[int, str]:
    """Act on every failsafe in ``started`` (bits); what was done, by flag."""
    done: dict[int, str] = {}
    for flag in ACTED:
        if started & flag:
            done[flag] = respond(v, flag)
    return done


def respond(v: VehicleCommands, flag: int) -> str:
    """Act on one failsafe that has just started; what was done ("" for nothing)."""
    if not v.armed:
        return ""
    fs = v.failsafe
    if flag == _GCS:
        action = fs.gcs_action
        if action == GCS_AUTO_OR_RTL and v.mode == nm.AUTO:
            return "AUTO continues"
        if action in (GCS_SMARTRTL_OR_LAND, GCS_LAND):
            return land(v)
        return rtl_or_land(v)
    if flag in (_BATT_LOW, _BATT_CRT):
        action = fs.batt_low_act if flag == _BATT_LOW else fs.batt_crt_act
        if action == BATT_NONE:
            return ""
        if action in (BATT_LAND, BATT_SMARTRTL_OR_LAND):
            return land(v)
        return rtl_or_land(v)
    if flag == _GPS:
        return position_lost(v, fs.ekf_action)
    return ""


def land(v: VehicleCommands) -> str:
    """LAND (or, on the ground, disarm)."""
    if v.land.landed:
        return _disarm(v)
    if v.mode != nm.LAND:
        v._switch_mode(nm.LAND, True)
    return "LAND"


def rtl_or_land(v: VehicleCommands) -> str:
    """RTL when it can be flown, else LAND; a landing carries on; on the ground, disarm."""
    if v.land.landed:
        return _disarm(v)
    mode = v.mode
    if mode == nm.LAND or mode == nm.RTL:
        return "LAND" if mode == nm.LAND else "RTL"
    if not v.modes[nm.RTL].requires():
        v._switch_mode(nm.RTL, True)
        return "RTL"
    v._switch_mode(nm.LAND, True)
    return "LAND"


def position_lost(v: VehicleCommands, action: int) -> str:
    """FS_EKF_ACTION: in a mode that flies on the position (every mode with 3), LAND or
    ALT_HOLD; in the others only announced."""
    if not v.mode_obj.needs_position and action != EKF_LAND_EVEN_STABILIZE:
        return ""
    if v.mode == nm.LAND:
        return "LAND"  # LAND flies without a position (the sticks lean it)
    if action == EKF_ALT_HOLD and not v.failsafe.active & _RC and not v.land.landed:
        v._switch_mode(ALT_HOLD, True)
        return "ALT_HOLD"
    return land(v)


def rc_plan(v: VehicleCommands) -> str:
    """What RC loss flies in the mode flown now (no side effects): the level descent in the
    pilot-flown modes; LAND and RTL carry on; AUTO carries on with FS_RC_ENABLE 2; LAND with
    3 or 5; else RTL (LAND when RTL cannot be flown)."""
    mode = v.mode
    if mode == nm.LAND:
        return "LAND"
    if not v.mode_obj.needs_position:
        return "level and descend"
    if mode == nm.RTL:
        return "RTL"
    action = v.failsafe.rc_action
    if action == RC_AUTO_OR_RTL and mode == nm.AUTO:
        return "AUTO continues"
    if action in (RC_LAND, RC_SMARTRTL_OR_LAND) or v.modes[nm.RTL].requires():
        return "LAND"
    return "RTL"


def _disarm(v: VehicleCommands) -> str:
    v.disarm(force=True, reason="failsafe, landed")
    return LANDED
