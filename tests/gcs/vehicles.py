"""Test vehicles that are not ours: small MAVLink vehicles speaking the common dialect with the
identity of ArduPilot (ArduCopter), PX4 or a generic old autopilot, for the GCS tests.

A :class:`TestVehicle` runs on its own pymavlink connection in a background thread and connects
to the ground station the way ArduPilot SITL does (``udpout:127.0.0.1:PORT``). Like a real
autopilot it sends nothing but its 1 Hz HEARTBEAT until asked: streams start on
SET_MESSAGE_INTERVAL (ardupilot, px4) or REQUEST_DATA_STREAM (all; generic refuses the former).
It refuses to arm for ``arm_after_s`` after start, or until :meth:`TestVehicle.make_ready`
when that is None (saying ``refusal``: "PreArm: Gyros not calibrated", or ArduCopter's
arming-instant kind "Arm: Accels inconsistent"), answers the parameter protocol (ardupilot,
px4) and records everything it receives for the tests. As ArduCopter (ardupilot): no
AVAILABLE_MODES (the GCS uses its table), RUN_PREARM_CHECKS says the refusal again, and
NAV_TAKEOFF fails with no text unless armed in GUIDED.

``attitude_model=True`` (ardupilot) flies :class:`tests.gcs.vehicle_attitude.CopterAttitude`:
ATTITUDE follows an ATTITUDE_TARGET that the sticks set through ArduCopter's RC dead zone, and
CONDITION_YAW is ACKed but flown only in GUIDED/AUTO. It also sends GPS_RAW_INT when asked
(``gps`` sets the fix), and refuses the sim's push (MAV_CMD_USER_1: ``UNSUPPORTED``, a command
ArduCopter does not know) unless ``accept_push`` is set: then the model is kicked as our sim
would kick the vehicle.
"""

from __future__ import annotations

import contextlib
import math
import select
import struct
import threading
import time
from collections import Counter, deque
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import all as mav

from protocol.hil import CMD_SIM_PUSH  # our sim's push (MAV_CMD_USER_1), unknown to ArduCopter
from protocol.link import open_link
from tests.gcs.vehicle_attitude import CopterAttitude

IDENTITIES = ("ardupilot", "px4", "generic")
PREARM_TEXT = "PreArm: Gyros not calibrated"
PREARM_BIT = 0x10000000  # MAV_SYS_STATUS_PREARM_CHECK
SENSORS = 0x1 | 0x2 | 0x8 | 0x20 | PREARM_BIT  # gyro, accel, baro, GPS, pre-arm
ARMED_FLAG = mav.MAV_MODE_FLAG_SAFETY_ARMED
CUSTOM_FLAG = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
MAX_LOOP_S = 600.0  # a thread never outlives this, whatever happens to stop()

# ArduCopter's mode numbers (the vehicle's own table, independent of the GCS's).
COPTER_MODES: dict[int, str] = {
    0: "STABILIZE", 1: "ACRO", 2: "ALT_HOLD", 3: "AUTO", 4: "GUIDED", 5: "LOITER", 6: "RTL",
    7: "CIRCLE", 9: "LAND", 16: "POSHOLD", 17: "BRAKE", 21: "SMART_RTL",
}  # fmt: skip
# PX4 (main_mode, sub_mode) pairs → name.
PX4_MODES: dict[tuple[int, int], str] = {
    (1, 0): "Manual", (2, 0): "Altitude", (3, 0): "Position", (5, 0): "Acro",
    (6, 0): "Offboard", (7, 0): "Stabilized", (4, 2): "Takeoff", (4, 3): "Hold",
    (4, 4): "Mission", (4, 5): "Return", (4, 6): "Land",
}  # fmt: skip


def px4_mode(main: int, sub: int = 0) -> int:
    return (main & 0xFF) << 16 | (sub & 0xFF) << 24


def f32(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", x))[0]


@dataclass
class Param:
    value: float
    low: float
    high: float
    type: int = mav.MAV_PARAM_TYPE_REAL32


def ardupilot_params() -> dict[str, Param]:
    return {
        "ATC_RAT_RLL_P": Param(0.135, 0.01, 0.5),
        "ATC_RAT_RLL_I": Param(0.135, 0.01, 2.0),
        "ATC_RAT_RLL_D": Param(0.0036, 0.0, 0.05),
        "ATC_RAT_PIT_P": Param(0.135, 0.01, 0.5),
        "ATC_RAT_YAW_P": Param(0.18, 0.1, 2.5),
        "ATC_ANG_RLL_P": Param(4.5, 3.0, 12.0),
        "ATC_ANG_PIT_P": Param(4.5, 3.0, 12.0),
        "ANGLE_MAX": Param(3000, 1000, 8000, mav.MAV_PARAM_TYPE_INT16),
        "MOT_SPIN_ARM": Param(0.1, 0.0, 0.2),
        "MOT_SPIN_MIN": Param(0.15, 0.0, 0.3),
    }


def px4_params() -> dict[str, Param]:
    return {
        "MC_ROLLRATE_P": Param(0.15, 0.01, 0.6),
        "MC_PITCHRATE_P": Param(0.15, 0.01, 0.6),
        "MC_YAWRATE_P": Param(0.2, 0.0, 0.6),
        "MC_ROLL_P": Param(6.5, 0.0, 12.0),
        "MC_PITCH_P": Param(6.5, 0.0, 12.0),
        "MPC_THR_HOVER": Param(0.5, 0.1, 0.8),
    }


# REQUEST_DATA_STREAM groups → the messages in them.
DATA_STREAMS: dict[int, tuple[int, ...]] = {
    mav.MAV_DATA_STREAM_EXTENDED_STATUS: (
        mav.MAVLINK_MSG_ID_SYS_STATUS, mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
        mav.MAVLINK_MSG_ID_GPS_RAW_INT,
    ),
    mav.MAV_DATA_STREAM_POSITION: (mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,),
    mav.MAV_DATA_STREAM_EXTRA1: (mav.MAVLINK_MSG_ID_ATTITUDE,),
    mav.MAV_DATA_STREAM_EXTRA2: (mav.MAVLINK_MSG_ID_VFR_HUD,),
    mav.MAV_DATA_STREAM_EXTRA3: (mav.MAVLINK_MSG_ID_BATTERY_STATUS,),
    mav.MAV_DATA_STREAM_RC_CHANNELS: (
        mav.MAVLINK_MSG_ID_RC_CHANNELS, mav.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW,
    ),
}  # fmt: skip
ASK_ONLY = (mav.MAVLINK_MSG_ID_ATTITUDE_TARGET,)  # in no stream group; SET_MESSAGE_INTERVAL only


@dataclass
class GpsFix:
    """What GPS_RAW_INT reports: fix type (3 = 3D), satellites, HDOP, position (deg, m AMSL)."""

    fix_type: int = 3
    satellites: int = 12
    hdop: float = 0.8
    lat_deg: float = 47.397742
    lon_deg: float = 8.545594
    alt_m: float = 488.0


class TestVehicle:
    """One vehicle (see module). ``start()`` it, ``stop()`` it (also after a failure)."""

    __test__ = False  # not a pytest test class

    def __init__(
        self,
        identity: str,
        gcs_port: int,
        sysid: int = 1,
        compid: int = 1,
        arm_after_s: float | None = 2.0,
        host: str = "127.0.0.1",
        answer_intervals: bool = True,
        attitude_model: bool = False,
        accept_push: bool = False,
        refusal: str = PREARM_TEXT,
    ) -> None:
        if identity not in IDENTITIES:
            raise ValueError(f"identity must be one of {IDENTITIES}, not {identity!r}")
        self.identity = identity
        self.url = f"udpout:{host}:{gcs_port}"
        self.sysid, self.compid = sysid, compid
        self.arm_after_s = arm_after_s
        self.refusal = refusal  # what it says when it refuses to arm
        self.answer_intervals = answer_intervals  # False: SET_MESSAGE_INTERVAL gets no answer
        self.lock = threading.RLock()
        self.armed = False
        self.landed_state = mav.MAV_LANDED_STATE_ON_GROUND
        self.attitude = (0.1, -0.05, 1.0)  # roll, pitch, yaw (rad)
        self.rel_alt_m = 0.0
        # the ArduCopter attitude response (tuning tests) and the GPS it reports
        self.model: CopterAttitude | None = CopterAttitude() if attitude_model else None
        self._model_s = time.monotonic()
        self.gps = GpsFix()
        self.accept_push = accept_push  # the sim's push: kick the model instead of refusing
        if identity == "ardupilot":
            self.autopilot, self.custom_mode = mav.MAV_AUTOPILOT_ARDUPILOTMEGA, 0  # STABILIZE
            self.params = ardupilot_params()
        elif identity == "px4":
            self.autopilot, self.custom_mode = mav.MAV_AUTOPILOT_PX4, px4_mode(3)  # Position
            self.params = px4_params()
        else:
            self.autopilot, self.custom_mode = mav.MAV_AUTOPILOT_GENERIC, 0
            self.params = {}
        self.param_names = list(self.params)
        # what it received (under ``lock``)
        self.counts: Counter[str] = Counter()
        self.last: dict[str, Any] = {}
        self.commands: list[tuple[int, tuple[float, ...]]] = []  # (command, params 1–7)
        self.first_at: dict[str, float] = {}  # kind (COMMAND_LONG: "COMMAND_LONG 511") → arrival
        self._made_ready = False
        self.rc_history: deque[tuple[int, ...]] = deque(maxlen=5000)  # channels 1–8
        self.mc_history: deque[tuple[int, int, int, int]] = deque(maxlen=5000)  # x, y, z, r
        self.ignored = 0  # messages addressed to another system
        self.sent: Counter[str] = Counter()
        self.intervals: dict[int, float] = {}  # msgid → interval (s), what it streams
        self._due: dict[int, float] = {}
        self._stop = threading.Event()
        self._t0 = time.monotonic()
        self._conn: Any = None
        self._thread = threading.Thread(target=self._run, name=f"vehicle-{sysid}", daemon=True)
        self.error: BaseException | None = None

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> TestVehicle:
        self._conn = open_link(self.url, self.sysid, self.compid, dialect="all")
        self._conn.mav.robust_parsing = True
        self._t0 = time.monotonic()
        self._thread.start()
        return self

    def stop(self, timeout_s: float = 3.0) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=timeout_s)
        conn, self._conn = self._conn, None
        if conn is not None:
            with contextlib.suppress(Exception):
                conn.close()

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()

    def uptime_s(self) -> float:
        return time.monotonic() - self._t0

    # ------------------------------------------------------------------ queries
    def count(self, kind: str) -> int:
        with self.lock:
            return self.counts[kind]

    def last_of(self, kind: str) -> Any:
        with self.lock:
            return self.last.get(kind)

    def commands_of(self, command: int) -> list[tuple[float, ...]]:
        with self.lock:
            return [p for c, p in self.commands if c == command]

    def stick_count(self) -> int:
        """Stick messages (RC_CHANNELS_OVERRIDE or MANUAL_CONTROL) received so far."""
        with self.lock:
            return self.counts["RC_CHANNELS_OVERRIDE"] + self.counts["MANUAL_CONTROL"]

    def param_value(self, name: str) -> float:
        with self.lock:
            return self.params[name].value

    @property
    def mode_name(self) -> str:
        if self.identity == "ardupilot":
            return COPTER_MODES.get(self.custom_mode, f"MODE({self.custom_mode})")
        if self.identity == "px4":
            key = ((self.custom_mode >> 16) & 0xFF, (self.custom_mode >> 24) & 0xFF)
            return PX4_MODES.get(key, hex(self.custom_mode))
        return "STABILIZE"

    # ------------------------------------------------------------------ the thread
    def _run(self) -> None:
        conn = self._conn
        next_hb = 0.0
        deadline = time.monotonic() + MAX_LOOP_S
        try:
            while not self._stop.is_set() and time.monotonic() < deadline:
                now = time.monotonic()
                if now >= next_hb:
                    next_hb = now + 1.0
                    self._send("HEARTBEAT", self._heartbeat)
                self._step_model(now)
                self._send_streams(now)
                with contextlib.suppress(OSError):
                    select.select([conn.fd], [], [], 0.005)
                for _ in range(200):  # bounded: a flood cannot starve the streams
                    try:
                        msg = conn.recv_msg()
                    except OSError:
                        msg = None
                    if msg is None:
                        break
                    self._on_message(msg)
        except BaseException as exc:  # kept for the test to report
            self.error = exc

    def _send(self, kind: str, fn: Any) -> None:
        conn = self._conn
        if conn is None:
            return
        try:
            fn(conn.mav)
        except OSError:
            return  # the GCS is not listening yet
        with self.lock:
            self.sent[kind] += 1

    def _heartbeat(self, m: Any) -> None:
        base = CUSTOM_FLAG | mav.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        if self.identity == "generic":
            base = mav.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | mav.MAV_MODE_FLAG_STABILIZE_ENABLED
        if self.armed:
            base |= ARMED_FLAG
        status = mav.MAV_STATE_ACTIVE if self.armed else mav.MAV_STATE_STANDBY
        m.heartbeat_send(mav.MAV_TYPE_QUADROTOR, self.autopilot, base, self.custom_mode, status)

    def make_ready(self) -> None:
        """Calibrated from now on (for a vehicle started with ``arm_after_s=None``)."""
        with self.lock:
            self._made_ready = True

    def _ready(self) -> bool:
        if self.arm_after_s is None:
            return self._made_ready
        return self.uptime_s() >= self.arm_after_s

    def _send_streams(self, now: float) -> None:
        with self.lock:
            due = [mid for mid, t in self._due.items() if now >= t]
            for mid in due:
                interval = self.intervals[mid]
                self._due[mid] = max(self._due[mid] + interval, now)
        for mid in due:
            self._send_stream(mid)

    # ------------------------------------------------------------------ the attitude model
    def _step_model(self, now: float) -> None:
        if self.model is None:
            return
        with self.lock:
            dt, self._model_s = now - self._model_s, now
            amax = self.params["ANGLE_MAX"].value / 100.0 if "ANGLE_MAX" in self.params else 30.0
            self.model.step(dt, now, amax, self.armed)
            roll, pitch, yaw = (math.radians(a) for a in self.model.att_deg)
            self.attitude = (roll, pitch, yaw)

    def _attitude_target(self, m: Any, ms: int) -> None:
        model = self.model
        with self.lock:
            if model is None:
                q = [1.0, 0.0, 0.0, 0.0]
                rates = (0.0, 0.0, 0.0)
            else:
                q = model.quaternion()
                rates = tuple(math.radians(r) for r in model.target_rate_dps)
        m.attitude_target_send(ms, 0, q, *rates, 0.5)

    def _gps_raw(self, m: Any) -> None:
        g = self.gps
        m.gps_raw_int_send(int(self.uptime_s() * 1e6), g.fix_type, round(g.lat_deg * 1e7),
                           round(g.lon_deg * 1e7), round(g.alt_m * 1000), round(g.hdop * 100),
                           65535, 0, 65535, g.satellites)  # fmt: skip

    def _send_stream(self, mid: int) -> None:
        ms = int(self.uptime_s() * 1000)
        roll, pitch, yaw = self.attitude
        rates = (0.01, -0.02, 0.03)
        if self.model is not None:
            rates = tuple(math.radians(r) for r in self.model.rate_dps)  # type: ignore[assignment]
        health = SENSORS if self._ready() else SENSORS & ~(0x1 | PREARM_BIT)
        rel_mm = int(self.rel_alt_m * 1000)
        senders: dict[int, tuple[str, Any]] = {
            mav.MAVLINK_MSG_ID_ATTITUDE: ("ATTITUDE", lambda m: m.attitude_send(
                ms, roll, pitch, yaw, *rates)),
            mav.MAVLINK_MSG_ID_ATTITUDE_TARGET: ("ATTITUDE_TARGET",
                lambda m: self._attitude_target(m, ms)),
            mav.MAVLINK_MSG_ID_GPS_RAW_INT: ("GPS_RAW_INT", self._gps_raw),
            mav.MAVLINK_MSG_ID_SYS_STATUS: ("SYS_STATUS", lambda m: m.sys_status_send(
                SENSORS, SENSORS, health, 250, 12300, 150, 80, 0, 0, 0, 0, 0, 0)),
            mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: ("GLOBAL_POSITION_INT",
                lambda m: m.global_position_int_send(
                    ms, 473977420, 85455940, 488000 + rel_mm, rel_mm, 0, 0, 0, 5730)),
            mav.MAVLINK_MSG_ID_VFR_HUD: ("VFR_HUD", lambda m: m.vfr_hud_send(
                0.0, 0.0, 57, 0, self.rel_alt_m, 0.0)),
            mav.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: ("SERVO_OUTPUT_RAW",
                lambda m: m.servo_output_raw_send(
                    ms * 1000, 0, *((1300,) * 4 if self.armed else (1000,) * 4), 0, 0, 0, 0)),
            mav.MAVLINK_MSG_ID_BATTERY_STATUS: ("BATTERY_STATUS",
                lambda m: m.battery_status_send(
                    0, 0, 0, 2500, [12300] + [65535] * 9, 150, 100, -1, 80)),
            mav.MAVLINK_MSG_ID_RC_CHANNELS: ("RC_CHANNELS", lambda m: m.rc_channels_send(
                ms, 8, 1500, 1500, 1000, 1500, 1000, 1000, 1000, 1000,
                *((0,) * 10), 255)),
            mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: ("EXTENDED_SYS_STATE",
                lambda m: m.extended_sys_state_send(0, self.landed_state)),
        }  # fmt: skip
        if mid in senders:
            kind, fn = senders[mid]
            self._send(kind, fn)

    # ------------------------------------------------------------------ receiving
    def _on_message(self, msg: Any) -> None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            return
        target = getattr(msg, "target_system", 0)
        if target not in (0, self.sysid):
            with self.lock:
                self.ignored += 1
            return
        with self.lock:
            self.counts[kind] += 1
            self.last[kind] = msg
            key = f"{kind} {msg.command}" if kind == "COMMAND_LONG" else kind
            self.first_at.setdefault(key, time.monotonic())
        if kind == "COMMAND_LONG":
            self._on_command(msg)
        elif kind == "REQUEST_DATA_STREAM":
            self._on_data_stream(msg)
        elif kind == "RC_CHANNELS_OVERRIDE":
            chans = tuple(getattr(msg, f"chan{i}_raw") for i in range(1, 9))
            with self.lock:
                self.rc_history.append(chans)
                if self.model is not None:
                    self.model.on_rc_override(chans, time.monotonic())
        elif kind == "MANUAL_CONTROL":
            with self.lock:
                self.mc_history.append((msg.x, msg.y, msg.z, msg.r))
        elif kind == "PARAM_REQUEST_LIST":
            for i in range(len(self.param_names)):
                self._send_param(i)
        elif kind == "PARAM_REQUEST_READ":
            self._on_param_read(msg)
        elif kind == "PARAM_SET":
            self._on_param_set(msg)

    def _ack(self, command: int, result: int) -> None:
        self._send("COMMAND_ACK", lambda m: m.command_ack_send(command, result))

    def _text(self, severity: int, text: str) -> None:
        self._send("STATUSTEXT", lambda m: m.statustext_send(severity, text.encode()))

    def _on_command(self, msg: Any) -> None:
        cmd = msg.command
        p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
        with self.lock:
            self.commands.append((cmd, p))
        if cmd == mav.MAV_CMD_COMPONENT_ARM_DISARM:
            self._on_arm(p[0] >= 0.5)
        elif cmd == mav.MAV_CMD_DO_SET_MODE:
            self._on_set_mode(p)
        elif cmd == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
            self._on_interval(int(p[0]), p[1])
        elif cmd == mav.MAV_CMD_REQUEST_MESSAGE:
            self._on_request_message(int(p[0]))
        elif cmd == mav.MAV_CMD_CONDITION_YAW and self.model is not None:
            self._on_condition_yaw(p)
        elif cmd == CMD_SIM_PUSH:
            self._on_push(p)
        elif cmd == mav.MAV_CMD_RUN_PREARM_CHECKS and self.identity == "ardupilot":
            if not self._ready():
                self._text(mav.MAV_SEVERITY_CRITICAL, self.refusal)
            self._ack(cmd, mav.MAV_RESULT_ACCEPTED)
        elif cmd == mav.MAV_CMD_NAV_TAKEOFF and self.identity == "ardupilot":
            ok = self.armed and self.mode_name == "GUIDED"  # ArduCopter: FAILED, no text
            self._ack(cmd, mav.MAV_RESULT_ACCEPTED if ok else mav.MAV_RESULT_FAILED)
        else:
            self._ack(cmd, mav.MAV_RESULT_UNSUPPORTED)

    def _on_arm(self, arm: bool) -> None:
        cmd = mav.MAV_CMD_COMPONENT_ARM_DISARM
        if arm and not self._ready():
            self._text(mav.MAV_SEVERITY_CRITICAL, self.refusal)
            refused = mav.MAV_RESULT_FAILED if self.identity == "ardupilot" else None
            self._ack(cmd, refused if refused is not None else mav.MAV_RESULT_DENIED)
            return
        with self.lock:
            self.armed = arm
        self._send("HEARTBEAT", self._heartbeat)
        self._ack(cmd, mav.MAV_RESULT_ACCEPTED)

    def _on_condition_yaw(self, p: tuple[float, ...]) -> None:
        """ACKed in every mode, flown only in GUIDED/AUTO (ArduCopter)."""
        with self.lock:
            assert self.model is not None
            self.model.on_condition_yaw(p, self.mode_name)
        self._ack(mav.MAV_CMD_CONDITION_YAW, mav.MAV_RESULT_ACCEPTED)

    def _on_push(self, p: tuple[float, ...]) -> None:
        """The sim's push: not a command ArduCopter (or PX4) knows — unless ``accept_push``."""
        with self.lock:
            kick = self.accept_push and self.model is not None
            if kick:
                assert self.model is not None
                self.model.kick((p[4], p[5], p[6]), p[3])
        self._ack(CMD_SIM_PUSH, mav.MAV_RESULT_ACCEPTED if kick else mav.MAV_RESULT_UNSUPPORTED)

    def _on_set_mode(self, p: tuple[float, ...]) -> None:
        cmd = mav.MAV_CMD_DO_SET_MODE
        if self.identity == "ardupilot":
            number = int(p[1])
            name = COPTER_MODES.get(number) if int(p[0]) & CUSTOM_FLAG else None
            new = number
        elif self.identity == "px4":
            key = (int(p[1]), int(p[2]))
            name = PX4_MODES.get(key) if int(p[0]) & CUSTOM_FLAG else None
            new = px4_mode(*key)
        else:
            self._ack(cmd, mav.MAV_RESULT_UNSUPPORTED)
            return
        if name is None:
            self._ack(cmd, mav.MAV_RESULT_DENIED)
            return
        with self.lock:
            self.custom_mode = new
        self._send("HEARTBEAT", self._heartbeat)
        self._ack(cmd, mav.MAV_RESULT_ACCEPTED)
        self._text(mav.MAV_SEVERITY_INFO, f"Mode {name}")

    def _on_interval(self, msgid: int, interval_us: float) -> None:
        cmd = mav.MAV_CMD_SET_MESSAGE_INTERVAL
        if not self.answer_intervals:
            return  # a vehicle that drops unknown commands silently
        if self.identity == "generic":
            self._ack(cmd, mav.MAV_RESULT_UNSUPPORTED)  # an old vehicle
            return
        if msgid == mav.MAVLINK_MSG_ID_HEARTBEAT:
            self._ack(cmd, mav.MAV_RESULT_ACCEPTED)  # always 1 Hz
            return
        if msgid not in ASK_ONLY and not any(msgid in group for group in DATA_STREAMS.values()):
            self._ack(cmd, mav.MAV_RESULT_UNSUPPORTED)  # a message it cannot send
            return
        self._set_rate(msgid, None if interval_us < 0 else (interval_us or 1e6) / 1e6)
        self._ack(cmd, mav.MAV_RESULT_ACCEPTED)

    def _set_rate(self, msgid: int, interval_s: float | None) -> None:
        with self.lock:
            if interval_s is None or not math.isfinite(interval_s):
                self.intervals.pop(msgid, None)
                self._due.pop(msgid, None)
            else:
                self.intervals[msgid] = max(0.005, interval_s)
                self._due.setdefault(msgid, time.monotonic())

    def _on_data_stream(self, msg: Any) -> None:
        stream = msg.req_stream_id
        groups = list(DATA_STREAMS) if stream == mav.MAV_DATA_STREAM_ALL else [stream]
        on = msg.start_stop and msg.req_message_rate > 0
        for g in groups:
            for mid in DATA_STREAMS.get(g, ()):
                self._set_rate(mid, 1.0 / msg.req_message_rate if on else None)

    def _on_request_message(self, msgid: int) -> None:
        cmd = mav.MAV_CMD_REQUEST_MESSAGE
        if msgid == mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION and self.identity != "generic":
            self._ack(cmd, mav.MAV_RESULT_ACCEPTED)
            self._send("AUTOPILOT_VERSION", lambda m: m.autopilot_version_send(
                0, 0x04050700, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0x1209, 0x5740,
                0x0012_3456_789A_BCDE + self.sysid,
            ))  # fmt: skip
            return
        self._ack(cmd, mav.MAV_RESULT_UNSUPPORTED)  # AVAILABLE_MODES: the GCS uses its tables

    # ------------------------------------------------------------------ parameters
    def _send_param(self, index: int) -> None:
        name = self.param_names[index]
        with self.lock:
            p = self.params[name]
            value, ptype = p.value, p.type
        self._send("PARAM_VALUE", lambda m: m.param_value_send(
            name.encode(), value, ptype, len(self.param_names), index
        ))  # fmt: skip

    def _on_param_read(self, msg: Any) -> None:
        if msg.param_index >= 0:
            if msg.param_index < len(self.param_names):
                self._send_param(msg.param_index)
            return
        name = _name(msg.param_id)
        if name in self.params:
            self._send_param(self.param_names.index(name))

    def _on_param_set(self, msg: Any) -> None:
        name = _name(msg.param_id)
        if name not in self.params:
            return  # unknown: no answer, like ArduPilot
        value = float(msg.param_value)
        with self.lock:
            p = self.params[name]
            ok = math.isfinite(value) and p.low <= value <= p.high
            if ok:
                p.value = f32(value) if p.type == mav.MAV_PARAM_TYPE_REAL32 else round(value)
        if not ok:
            self._text(mav.MAV_SEVERITY_WARNING, f"{name}: {value:g} out of range")
        self._send_param(self.param_names.index(name))


def _name(raw: object) -> str:
    if isinstance(raw, bytes | bytearray):
        raw = raw.decode("ascii", "replace")
    return str(raw).split("\x00", 1)[0].strip()
