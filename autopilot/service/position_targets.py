"""SET_POSITION_TARGET_LOCAL_NED (84) / _GLOBAL_INT (86) → GUIDED targets, as ArduCopter reads
them. These messages have no ACK: a refused one says why in a STATUSTEXT and changes nothing.

``type_mask`` (POSITION_TARGET_TYPEMASK): bits 0–2 ignore x/y/z, 3–5 ignore vx/vy/vz, 6–8
ignore the accelerations (not flown), 10 ignore yaw, 11 ignore yaw rate. Flown:

* position only → a straight GUIDED leg there at WPNAV_SPEED (``MAV_CMD_DO_REPOSITION``-like);
* velocity only → that velocity for 3 s (send it again to keep it);
* position and velocity → be there moving so (a trajectory streamed by the sender);
* yaw (deg from north, radians on the wire) → the heading target.

Local frames: LOCAL_NED (from the EKF origin), LOCAL_OFFSET_NED (from the vehicle), BODY_NED
(velocity rotated by the heading, position from the origin) and BODY_OFFSET_NED (both from the
vehicle, rotated by the heading). Global: GLOBAL (altitude AMSL) and GLOBAL_RELATIVE_ALT (above
home), and their deprecated ``_INT`` synonyms; terrain frames are refused (no terrain data). Position or velocity given only in part (one axis ignored) is refused.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from autopilot.vehicle import Vehicle

IGNORE_POS = 0b111
IGNORE_VEL = 0b111 << 3
IGNORE_YAW = 1 << 10
LOCAL_FRAMES = (
    mavlink.MAV_FRAME_LOCAL_NED,
    mavlink.MAV_FRAME_LOCAL_OFFSET_NED,
    mavlink.MAV_FRAME_BODY_NED,
    mavlink.MAV_FRAME_BODY_OFFSET_NED,
)
GLOBAL_FRAMES = (  # the _INT ones are the spec's deprecated synonyms, still what many send
    mavlink.MAV_FRAME_GLOBAL,
    mavlink.MAV_FRAME_GLOBAL_INT,
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
)
RAD2DEG = 180.0 / math.pi

GlobalTarget = Callable[[float, float, float, int], "tuple[float, float, float] | None"]


def apply(v: Vehicle, msg: object, is_global: bool, global_target: GlobalTarget) -> bool:
    """Fly what ``msg`` asks in GUIDED; False (with a STATUSTEXT) when refused."""
    m = msg
    what = "Position target"
    mask = int(m.type_mask)  # type: ignore[attr-defined]
    frame = int(m.coordinate_frame)  # type: ignore[attr-defined]
    has_pos = mask & IGNORE_POS == 0
    has_vel = mask & IGNORE_VEL == 0
    if (mask & IGNORE_POS not in (0, IGNORE_POS)) or (mask & IGNORE_VEL not in (0, IGNORE_VEL)):
        v.statustext_refusal(f"{what}: refused, position/velocity given in part (mask {mask})")
        return False
    frames = GLOBAL_FRAMES if is_global else LOCAL_FRAMES
    if frame not in frames:
        v.statustext_refusal(f"{what}: refused, frame {frame} not supported here")
        return False
    if not (has_pos or has_vel) and mask & IGNORE_YAW:
        v.statustext_refusal(f"{what}: refused, nothing to fly (mask {mask})")
        return False
    vn, ve, vd = float(m.vx), float(m.vy), float(m.vz)  # type: ignore[attr-defined]
    yaw = v.est.yaw_rad
    body = frame in (mavlink.MAV_FRAME_BODY_NED, mavlink.MAV_FRAME_BODY_OFFSET_NED)
    if body:
        c, s = math.cos(yaw), math.sin(yaw)
        vn, ve = vn * c - ve * s, vn * s + ve * c
    target: tuple[float, float, float] | None = None
    if has_pos:
        if is_global:
            target = global_target(m.lat_int * 1e-7, m.lon_int * 1e-7, float(m.alt), frame)  # type: ignore[attr-defined]
            if target is None:
                return False
        else:
            x, y, z = float(m.x), float(m.y), float(m.z)  # type: ignore[attr-defined]
            if not all(math.isfinite(c) for c in (x, y, z)):
                v.statustext_refusal(f"{what}: refused, position not finite")
                return False
            if frame == mavlink.MAV_FRAME_BODY_OFFSET_NED:
                c, s = math.cos(yaw), math.sin(yaw)
                x, y = x * c - y * s, x * s + y * c
            if frame in (mavlink.MAV_FRAME_LOCAL_OFFSET_NED, mavlink.MAV_FRAME_BODY_OFFSET_NED):
                target = (v.pos.pn_m + x, v.pos.pe_m + y, v.est.alt_m - z)
            else:
                target = (x, y, -z)
    if has_pos and has_vel:
        assert target is not None
        ok, _ = v.guided_pos_vel(target[0], target[1], target[2], vn, ve)
    elif has_pos:
        assert target is not None
        ok, _ = v.guided_goto(*target)
    elif has_vel:
        ok, _ = v.guided_velocity(vn, ve, vd)
    else:
        ok = v.mode == 4 and v.armed
        if not ok:
            v.statustext_refusal(f"{what}: refused, not armed in GUIDED")
    if ok and not mask & IGNORE_YAW:
        yaw_deg = float(m.yaw) * RAD2DEG  # type: ignore[attr-defined]
        if math.isfinite(yaw_deg):
            v.set_heading_target(yaw_deg)
    return ok
