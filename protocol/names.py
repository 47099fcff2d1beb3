"""The names MAVLink gives numbers, for messages to people: a MAV_MISSION_RESULT, a MAV_RESULT,
a MAV_CMD (from pymavlink's ArduPilot dialect; the number itself when it has no name)."""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink

QUADPILOT_UID_TAG = 0x5150  # our vehicle's AUTOPILOT_VERSION.uid >> 16 ("QP"): how a GCS knows it


def result_name(result: int) -> str:
    """``MAV_MISSION_UNSUPPORTED`` for 3 (``MAV_MISSION_RESULT 99`` when unknown)."""
    entry = mavlink.enums["MAV_MISSION_RESULT"].get(result)
    return entry.name if entry is not None else f"MAV_MISSION_RESULT {result}"


def mav_result_name(result: int) -> str:
    """``MAV_RESULT_DENIED`` for 2 (``MAV_RESULT 99`` when unknown)."""
    entry = mavlink.enums["MAV_RESULT"].get(result)
    return entry.name if entry is not None else f"MAV_RESULT {result}"


def command_name(command: int) -> str:
    """``CONDITION_YAW`` for 115 (``command 31999`` when the dialect does not name it)."""
    entry = mavlink.enums["MAV_CMD"].get(command)
    name = entry.name if entry is not None else ""
    return name.removeprefix("MAV_CMD_") if name.startswith("MAV_CMD_") else f"command {command}"
