"""Telemetry messages built from the flight core's state (no sockets: each builder returns one
pymavlink message object, or None when it has nothing to say).

Times are the vehicle clock (``time_boot_ms`` = sim ``time_usec`` / 1000).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import all as mavall
from pymavlink.dialects.v20 import ardupilotmega as mavlink

import protocol.link  # noqa: F401  (MAVLink 2 + ardupilotmega before pymavlink loads)
from autopilot.failsafe import Failsafe
from autopilot.service import scheduler as s
from autopilot.service.pilot import PilotMapper
from autopilot.vehicle import Vehicle
from protocol.hil import GpsFix, gps_fix_wire
from protocol.modes import MODE_TABLE, FlightMode, ModeInfo
from protocol.names import QUADPILOT_UID_TAG

RAD2DEG = 180.0 / math.pi
DEG2RAD = math.pi / 180.0
EARTH_R_M = 6378137.0
VERSION = (0, 1, 0)

CAPABILITIES = (
    mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
    | mavlink.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
)

_SENSORS = (
    mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG
    | mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | mavlink.MAV_SYS_STATUS_AHRS
)
_CONTROL = (
    mavlink.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    | mavlink.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
    | mavlink.MAV_SYS_STATUS_SENSOR_YAW_POSITION
    | mavlink.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
    | mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
)
_RC = mavlink.MAV_SYS_STATUS_SENSOR_RC_RECEIVER
_BATT = mavlink.MAV_SYS_STATUS_SENSOR_BATTERY
_GPS = mavlink.MAV_SYS_STATUS_SENSOR_GPS
_PREARM = mavlink.MAV_SYS_STATUS_PREARM_CHECK

# The standard-modes messages (CURRENT_MODE 436, AVAILABLE_MODES 435, AVAILABLE_MODES_MONITOR
# 437) are not in pymavlink's ardupilotmega dialect: they are built from the ``all`` dialect's
# classes, which carry their own id and crc_extra, so the ground links' ardupilotmega MAVLink
# instances pack them unchanged.
STANDARD_MODES: dict[int, int] = {
    FlightMode.ALT_HOLD: mavall.MAV_STANDARD_MODE_ALTITUDE_HOLD,
    FlightMode.LOITER: mavall.MAV_STANDARD_MODE_POSITION_HOLD,
    FlightMode.POSHOLD: mavall.MAV_STANDARD_MODE_POSITION_HOLD,
    FlightMode.RTL: mavall.MAV_STANDARD_MODE_SAFE_RECOVERY,
    FlightMode.AUTO: mavall.MAV_STANDARD_MODE_MISSION,
    FlightMode.LAND: mavall.MAV_STANDARD_MODE_LAND,
}
ADVANCED_MODES = frozenset({int(FlightMode.ACRO)})  # MAV_MODE_PROPERTY_ADVANCED
AVAILABLE_MODES: tuple[ModeInfo, ...] = tuple(m for m in MODE_TABLE if m.implemented)
AVAILABLE_MODES_SEQ = 1  # the set of available modes never changes at run time

# POSITION_TARGET_LOCAL_NED: only the height (z) and climb-rate (vz) targets are meaningful.
POSITION_TARGET_IGNORED = (
    mavlink.POSITION_TARGET_TYPEMASK_X_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_Y_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_VX_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_VY_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_AY_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_AZ_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_YAW_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
)


@dataclass
class SimState:
    """What the service knows from the sim link besides HIL_SENSOR."""

    attached: bool = False
    battery_current_a: float = math.nan
    battery_remaining_pct: int = -1
    gps: object = None  # the last GpsFix from HIL_GPS
    extra: dict = field(default_factory=dict)


def heartbeat(v: Vehicle) -> object:
    base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
    if v.armed:
        base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        status = mavlink.MAV_STATE_CRITICAL if v.failsafe.active else mavlink.MAV_STATE_ACTIVE
    else:
        status = mavlink.MAV_STATE_STANDBY
    return mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, base, v.mode, status, 3
    )


def sys_status(v: Vehicle, pilot: PilotMapper, sim: SimState) -> object:
    present = _SENSORS | _CONTROL | _RC | _BATT | _PREARM | (_GPS if sim.gps is not None else 0)
    health = 0
    if sim.attached:
        if v.est.healthy:
            health |= _SENSORS | (_GPS if v.pos.pos_ok else 0)
        health |= _CONTROL
        if v._battery_v == v._battery_v and not v.failsafe.active & 0b1100:
            health |= _BATT
        if v.prearm_ok():
            health |= _PREARM
    if pilot.live(v.t_us, v.failsafe.rc_timeout_us):
        health |= _RC
    volt = v._battery_v
    cur = sim.battery_current_a
    return mavlink.MAVLink_sys_status_message(
        present,
        present,
        health,
        0,
        round(volt * 1000) if volt == volt else 65535,
        round(cur * 100) if cur == cur else -1,
        sim.battery_remaining_pct,
        0,
        0,
        0,
        0,
        0,
        0,
    )


def attitude(v: Vehicle) -> object:
    e = v.est
    return mavlink.MAVLink_attitude_message(
        v.t_us // 1000, e.roll_rad, e.pitch_rad, e.yaw_rad,
        e.roll_rate_rps, e.pitch_rate_rps, e.yaw_rate_rps,
    )  # fmt: skip


def euler_to_quat(roll: float, pitch: float, yaw: float) -> list[float]:
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return [
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ]


def attitude_target(v: Vehicle) -> object:
    q = euler_to_quat(
        v.roll_target_deg * DEG2RAD, v.pitch_target_deg * DEG2RAD, v.yaw_target_deg * DEG2RAD
    )
    a = v.att
    return mavlink.MAVLink_attitude_target_message(
        v.t_us // 1000, 0, q,
        a.rate_target_roll_dps * DEG2RAD, a.rate_target_pitch_dps * DEG2RAD,
        a.rate_target_yaw_dps * DEG2RAD, _throttle(v),
    )  # fmt: skip


def _throttle(v: Vehicle) -> float:
    mx = v.mixer
    if not v.armed:
        return 0.0
    x = (mx.throttle_out_us - mx.pwm_min_us) / (mx.pwm_max_us - mx.pwm_min_us)
    return min(max(x, 0.0), 1.0)


def gps_raw_int(v: Vehicle, sim: SimState) -> object:
    """The GPS as received (the sim's HIL_GPS); fix type 0 (no GPS) before the first one."""
    g = sim.gps
    if not isinstance(g, GpsFix):
        return mavlink.MAVLink_gps_raw_int_message(v.t_us, 0, 0, 0, 0, 65535, 65535, 65535,
                                                   65535, 255)  # fmt: skip
    lat, lon, alt, eph, epv, vel, _vn, _ve, _vd, cog = gps_fix_wire(g)
    return mavlink.MAVLink_gps_raw_int_message(
        g.time_us, g.fix_type, lat, lon, alt, eph, epv, vel, cog, g.satellites
    )


def system_time(v: Vehicle) -> object:
    """The vehicle clock; UNIX time 0 = unknown (the sim's GPS carries none)."""
    return mavlink.MAVLink_system_time_message(0, v.t_us // 1000)


def global_position_int(v: Vehicle) -> object:
    """The position estimate (0, 0 before the EKF has an origin); ``relative_alt`` above home."""
    pos, nav = v.pos, v.nav
    if pos.has_origin:
        lat, lon = pos.global_of(pos.pn_m, pos.pe_m)
        lat_e7, lon_e7 = round(lat * 1e7), round(lon * 1e7)
    else:
        lat_e7 = lon_e7 = 0
    alt_amsl = pos.origin_alt_m + v.est.alt_m
    rel = v.est.alt_m - nav.home_alt_m
    hdg = round((v.est.yaw_rad * RAD2DEG) % 360.0 * 100) % 36000
    return mavlink.MAVLink_global_position_int_message(
        v.t_us // 1000, lat_e7, lon_e7, round(alt_amsl * 1000), round(rel * 1000),
        _cm(pos.vn_mps), _cm(pos.ve_mps), _cm(-v.est.climb_mps), hdg,
    )  # fmt: skip


def _cm(x: float) -> int:
    return max(-32767, min(32767, round(x * 100)))


def local_position_ned(v: Vehicle) -> object:
    """Position and velocity from the EKF origin (z: minus the baro altitude)."""
    p = v.pos
    return mavlink.MAVLink_local_position_ned_message(
        v.t_us // 1000, p.pn_m, p.pe_m, -v.est.alt_m, p.vn_mps, p.ve_mps, -v.est.climb_mps
    )


def ekf_status_report(v: Vehicle) -> object:
    """EKF_STATUS_REPORT (193) as ArduPilot fills it: what the estimate can be used for, and
    the innovation test ratios (1 = at the gate)."""
    e, p = v.est, v.pos
    flags = 0
    if e.healthy and e.calibrated:
        flags |= (
            mavlink.EKF_ATTITUDE | mavlink.EKF_VELOCITY_VERT | mavlink.EKF_POS_VERT_ABS
            | mavlink.EKF_POS_VERT_AGL
        )  # fmt: skip
        if p.pos_ok:
            flags |= (
                mavlink.EKF_VELOCITY_HORIZ | mavlink.EKF_POS_HORIZ_REL | mavlink.EKF_POS_HORIZ_ABS
                | mavlink.EKF_PRED_POS_HORIZ_REL | mavlink.EKF_PRED_POS_HORIZ_ABS
            )  # fmt: skip
        else:
            flags |= mavlink.EKF_CONST_POS_MODE
    else:
        flags |= mavlink.EKF_UNINITIALIZED
    if p._refused_since_us >= 0:
        flags |= mavlink.EKF_GPS_GLITCHING
    ratio = min(p.innov_pos_m / p._gate, 9.99) if p.pos_ok else 0.0
    return mavlink.MAVLink_ekf_status_report_message(flags, 0.1 * ratio, ratio, 0.1, 0.1, 0.0)


def vfr_hud(v: Vehicle) -> object:
    vn, ve = v.pos.vn_mps, v.pos.ve_mps
    hdg = round(v.est.yaw_rad * RAD2DEG) % 360
    return mavlink.MAVLink_vfr_hud_message(
        0.0, math.hypot(vn, ve), hdg, round(_throttle(v) * 100), v.est.alt_m, v.est.climb_mps
    )


def servo_output_raw(v: Vehicle) -> object:
    pwm = [round(p) for p in v.outputs.motor_pwm_us] + [0] * 12
    return mavlink.MAVLink_servo_output_raw_message(v.t_us & 0xFFFFFFFF, 0, *pwm)


def rc_channels(v: Vehicle, pilot: PilotMapper) -> object:
    """Channels 1..5 as the core gets them (overrides merged over the receiver; sticks 0 once
    the input is older than FS_RC_TIMEOUT); RSSI is the receiver's while it is heard, 255 with
    only overrides, 0 with no input."""
    live = pilot.live(v.t_us, v.failsafe.rc_timeout_us)
    ch = pilot.rc_pwm(live) + [65535] * 13
    rssi = pilot.rx_rssi if pilot.receiver_live(v.t_us) else 255 if live else 0
    return mavlink.MAVLink_rc_channels_message(v.t_us // 1000, 5, *ch, rssi)


def battery_status(v: Vehicle, sim: SimState) -> object:
    volt, cur = v._battery_v, sim.battery_current_a
    cells = [round(volt * 1000) if volt == volt else 65535] + [65535] * 9
    active = v.failsafe.active
    if active & Failsafe.BATTERY_CRITICAL:
        charge = mavlink.MAV_BATTERY_CHARGE_STATE_CRITICAL
    elif active & Failsafe.BATTERY_LOW:
        charge = mavlink.MAV_BATTERY_CHARGE_STATE_LOW
    else:
        charge = mavlink.MAV_BATTERY_CHARGE_STATE_OK
    return mavlink.MAVLink_battery_status_message(
        0, mavlink.MAV_BATTERY_FUNCTION_ALL, mavlink.MAV_BATTERY_TYPE_LIPO, 32767, cells,
        round(cur * 100) if cur == cur else -1, -1, -1, sim.battery_remaining_pct, 0, charge,
    )  # fmt: skip


def extended_sys_state(v: Vehicle) -> object:
    """The landed state MAVSDK's ``in_air``/``landed_state`` read: ON_GROUND disarmed or landed;
    TAKEOFF while a GUIDED or AUTO take-off climbs; LANDING while LAND (RTL's, AUTO's) descends;
    IN_AIR otherwise."""
    if not v.armed or v.land.landed:
        landed = mavlink.MAV_LANDED_STATE_ON_GROUND
    elif v.mode_obj.taking_off:
        landed = mavlink.MAV_LANDED_STATE_TAKEOFF
    elif v.mode_obj.landing:
        landed = mavlink.MAV_LANDED_STATE_LANDING
    else:
        landed = mavlink.MAV_LANDED_STATE_IN_AIR
    return mavlink.MAVLink_extended_sys_state_message(0, landed)


def home_position(v: Vehicle) -> object | None:
    """HOME_POSITION (where it armed, or the first good fix); None while it has none."""
    nav, pos = v.nav, v.pos
    if not nav.home_set:
        return None
    lat, lon = pos.global_of(nav.home_n_m, nav.home_e_m)
    return mavlink.MAVLink_home_position_message(
        round(lat * 1e7), round(lon * 1e7), round((pos.origin_alt_m + nav.home_alt_m) * 1000),
        nav.home_n_m, nav.home_e_m, -nav.home_alt_m, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
    )  # fmt: skip


def standard_mode(custom_mode: int) -> int:
    """MAV_STANDARD_MODE of an ArduCopter custom_mode (NON_STANDARD when it has none)."""
    return STANDARD_MODES.get(custom_mode, mavall.MAV_STANDARD_MODE_NON_STANDARD)


def current_mode(v: Vehicle) -> object:
    """CURRENT_MODE (436): the mode flown is always the mode asked for (no fallbacks yet)."""
    return mavall.MAVLink_current_mode_message(standard_mode(v.mode), v.mode, v.mode)


def available_mode(index: int) -> object:
    """AVAILABLE_MODES (435) for the ``index``-th (1-based) implemented mode."""
    info = AVAILABLE_MODES[index - 1]
    mode = int(info.mode)
    props = mavall.MAV_MODE_PROPERTY_ADVANCED if mode in ADVANCED_MODES else 0
    return mavall.MAVLink_available_modes_message(
        len(AVAILABLE_MODES), index, standard_mode(mode), mode, props, info.mode.name.encode()
    )


def available_modes(index: int) -> list[object] | None:
    """REQUEST_MESSAGE(435, index): every mode for index 0, else that one (1-based); None when
    the index is out of range."""
    n = len(AVAILABLE_MODES)
    if index == 0:
        return [available_mode(i) for i in range(1, n + 1)]
    return [available_mode(index)] if 1 <= index <= n else None


def available_modes_monitor() -> object:
    """AVAILABLE_MODES_MONITOR (437): ``seq`` changes only when the set of modes does."""
    return mavall.MAVLink_available_modes_monitor_message(AVAILABLE_MODES_SEQ)


def position_target_local_ned(v: Vehicle) -> object:
    """POSITION_TARGET_LOCAL_NED (85): z = −height target (m), vz = −climb-rate target (m/s);
    every other field is marked ignored in ``type_mask``."""
    return mavlink.MAVLink_position_target_local_ned_message(
        v.t_us // 1000, mavlink.MAV_FRAME_LOCAL_NED, POSITION_TARGET_IGNORED,
        0.0, 0.0, -v.alt_target_m, 0.0, 0.0, -v.climb_target_mps, 0.0, 0.0, 0.0, 0.0, 0.0,
    )  # fmt: skip


def autopilot_version(sysid: int) -> object:
    major, minor, patch = VERSION
    sw = (major << 24) | (minor << 16) | (patch << 8) | 255  # FIRMWARE_VERSION_TYPE_OFFICIAL
    return mavlink.MAVLink_autopilot_version_message(
        CAPABILITIES, sw, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, (QUADPILOT_UID_TAG << 16) + sysid
    )


def build(msgid: int, v: Vehicle, pilot: PilotMapper, sim: SimState, sysid: int) -> object | None:
    """The message ``msgid`` now, or None when this vehicle does not produce it."""
    if msgid == s.ATTITUDE:
        return attitude(v)
    if msgid == s.ATTITUDE_TARGET:
        return attitude_target(v)
    if msgid == s.SERVO_OUTPUT_RAW:
        return servo_output_raw(v)
    if msgid == s.HEARTBEAT:
        return heartbeat(v)
    if msgid == s.SYS_STATUS:
        return sys_status(v, pilot, sim)
    if msgid == s.GLOBAL_POSITION_INT:
        return global_position_int(v)
    if msgid == s.LOCAL_POSITION_NED:
        return local_position_ned(v)
    if msgid == s.VFR_HUD:
        return vfr_hud(v)
    if msgid == s.EKF_STATUS_REPORT:
        return ekf_status_report(v)
    if msgid == s.RC_CHANNELS:
        return rc_channels(v, pilot)
    if msgid == s.BATTERY_STATUS:
        return battery_status(v, sim)
    if msgid == s.EXTENDED_SYS_STATE:
        return extended_sys_state(v)
    if msgid == s.HOME_POSITION:
        return home_position(v)
    if msgid == s.CURRENT_MODE:
        return current_mode(v)
    if msgid == s.AVAILABLE_MODES_MONITOR:
        return available_modes_monitor()
    if msgid == s.POSITION_TARGET_LOCAL_NED:
        return position_target_local_ned(v)
    if msgid == s.AUTOPILOT_VERSION:
        return autopilot_version(sysid)
    if msgid == s.GPS_RAW_INT:
        return gps_raw_int(v, sim)
    if msgid == s.SYSTEM_TIME:
        return system_time(v)
    return None


def statustext(severity: int, text: str, chunk_id: int) -> list[object]:
    """STATUSTEXT messages for ``text`` (MAVLink 2 chunks of 50 bytes when longer)."""
    data = text.encode("utf-8", "replace")
    if len(data) <= 50:
        return [mavlink.MAVLink_statustext_message(severity, data, 0, 0)]
    chunks = [data[i : i + 50] for i in range(0, len(data), 50)]
    return [
        mavlink.MAVLink_statustext_message(severity, c, chunk_id, n) for n, c in enumerate(chunks)
    ]
