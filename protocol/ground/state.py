"""What the ground station knows, updated from MAVLink messages (pure: no sockets, no clocks —
every update takes ``now_s``, a monotonic wall time in seconds).

* :class:`LinkHealth` — messages per second, packet loss from the sequence numbers (per sender),
  bad data, the age of the last message.
* :class:`VehicleView` — one system: identity, armed state and mode, attitude and its setpoint,
  position/altitude, battery, motor outputs, RC, sensor health and the pre-arm state, landed
  state, the STATUSTEXT log, the recent ``PreArm:`` / ``Arm:`` reasons, the standard modes it offers, and
  short histories for the plots, and what the map needs (``nav``: :class:`protocol.ground.nav_state.NavState`).
* :class:`GroundState` — every system heard on the link (the vehicle picker), the selected one.

Attribute names carry units (``roll_deg``, ``alt_m``, ``pwm_us``); unknown values are NaN.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import protocol.link  # noqa: F401  (MAVLink 2, ArduPilot dialect)
from protocol.attitude import quat_to_euler_deg
from protocol.ground.gps_state import GpsState
from protocol.ground.mode_tables import AvailableModes, c_text, mode_name
from protocol.ground.nav_state import NAV_MESSAGES, NavState
from protocol.names import QUADPILOT_UID_TAG

NAN = math.nan
RAD2DEG = 180.0 / math.pi
MAV_MODE_FLAG_SAFETY_ARMED = 128
MAV_SYS_STATUS_PREARM_CHECK = 0x10000000
STATUS_LOG_LEN = 300
PREARM_MEMORY_S = 30.0  # a PreArm:/Arm: text is shown this long after it was last said
# Arming refusals: ArduPilot's pre-arm checks say "PreArm: …", its checks at the arming instant
# "Arm: …" (e.g. "Arm: Accels inconsistent"); both are reasons the vehicle is not ready.
ARMING_PREFIXES = ("PreArm:", "Arm:")
HISTORY_S = 20.0  # plot history kept per signal
GCS_TYPES = (6,)  # MAV_TYPE_GCS: heartbeats from other ground stations are not vehicles
MAV_AUTOPILOT_INVALID = 8  # components that are not flight controllers
RATE_WINDOW_S = 2.0
CHUNK_BYTES = 50  # a STATUSTEXT's text field: a longer text comes in chunks (MAVLink 2 id)
CHUNK_WAIT_S = 0.5  # a text whose last chunk is a full 50 bytes is complete after this


@dataclass
class LinkHealth:
    """Counters of one link, over every sender on it."""

    received: int = 0
    bad: int = 0
    lost: int = 0
    last_rx_s: float = -math.inf
    signing: bool = False  # MAVLink 2 signing on (protocol.ground.link)
    signing_rejected: int = 0  # messages refused for their signature (not in ``bad``)
    _seq: dict[tuple[int, int], int] = field(default_factory=dict)
    _last_s: dict[tuple[int, int], float] = field(default_factory=dict)
    _times: deque[float] = field(default_factory=deque)

    def on_message(self, sysid: int, compid: int, seq: int, now_s: float) -> None:
        key = (sysid, compid)
        last = self._seq.get(key)
        if last is not None:
            gap = (seq - last - 1) & 0xFF
            # A gap larger than the sender could have sent in the silence is a restarted sender
            # (it counts from 0 again) or a reordering, not loss.
            if 0 < gap < 128:  # (no gap, the usual case: nothing to weigh)
                silence_s = now_s - self._last_s.get(key, now_s)
                if gap <= 8 + 2.0 * self.rate_hz(now_s) * silence_s:
                    self.lost += gap
        self._seq[key] = seq
        self._last_s[key] = now_s
        self.received += 1
        self.last_rx_s = now_s
        t = self._times
        t.append(now_s)
        while t and t[0] < now_s - RATE_WINDOW_S:
            t.popleft()

    def on_bad(self) -> None:
        self.bad += 1

    def rate_hz(self, now_s: float) -> float:
        t = self._times
        while t and t[0] < now_s - RATE_WINDOW_S:
            t.popleft()
        return len(t) / RATE_WINDOW_S

    @property
    def loss_pct(self) -> float:
        total = self.received + self.lost
        return 100.0 * self.lost / total if total else 0.0


@dataclass(frozen=True)
class StatusLine:
    t_s: float
    severity: int  # MAV_SEVERITY: 0 emergency … 7 debug
    text: str
    sysid: int


class History:
    """Time series for the plots: (t_s, value) pairs, the last HISTORY_S seconds."""

    def __init__(self, span_s: float = HISTORY_S) -> None:
        self.span_s = span_s
        self.t_s: deque[float] = deque()
        self.values: deque[float] = deque()

    def add(self, t_s: float, value: float) -> None:
        self.t_s.append(t_s)
        self.values.append(value)
        while self.t_s and self.t_s[0] < t_s - self.span_s:
            self.t_s.popleft()
            self.values.popleft()

    def clear(self) -> None:
        self.t_s.clear()
        self.values.clear()

    def since(self, t0_s: float) -> tuple[list[float], list[float]]:
        pairs = [(t, v) for t, v in zip(self.t_s, self.values, strict=True) if t >= t0_s]
        return [p[0] for p in pairs], [p[1] for p in pairs]


SIGNALS = (
    "roll_deg", "pitch_deg", "yaw_deg", "roll_target_deg", "pitch_target_deg", "yaw_target_deg",
    "p_dps", "q_dps", "r_dps", "p_target_dps", "q_target_dps", "r_target_dps", "alt_m",
    "climb_mps",
)  # fmt: skip


@dataclass
class VehicleView:
    """One vehicle as the operator sees it."""

    sysid: int
    compid: int = 1
    mav_type: int = 0
    autopilot: int = 0
    base_mode: int = 0
    custom_mode: int = 0
    system_status: int = 0
    last_heartbeat_s: float = -math.inf
    roll_deg: float = NAN
    pitch_deg: float = NAN
    yaw_deg: float = NAN
    p_dps: float = NAN
    q_dps: float = NAN
    r_dps: float = NAN
    roll_target_deg: float = NAN
    pitch_target_deg: float = NAN
    yaw_target_deg: float = NAN
    p_target_dps: float = NAN
    q_target_dps: float = NAN
    r_target_dps: float = NAN
    alt_m: float = NAN  # above home (GLOBAL_POSITION_INT.relative_alt, else VFR_HUD.alt)
    climb_mps: float = NAN
    heading_deg: float = NAN
    groundspeed_mps: float = NAN
    throttle_pct: float = NAN
    battery_v: float = NAN
    battery_a: float = NAN
    battery_pct: float = NAN
    servo_pwm_us: tuple[float, float, float, float] = (NAN, NAN, NAN, NAN)
    rc_pwm_us: tuple[int, ...] = ()
    rc_rssi: int = -1  # RC_CHANNELS.rssi: 0 no RC, 255 unknown, -1 not heard yet
    sensors_present: int = 0
    sensors_enabled: int = 0
    sensors_health: int = 0
    have_sys_status: bool = False
    landed_state: int = 0  # MAV_LANDED_STATE: 0 undefined, 1 on ground, 2 in air, …
    status: deque[StatusLine] = field(default_factory=lambda: deque(maxlen=STATUS_LOG_LEN))
    prearm_texts: dict[str, float] = field(default_factory=dict)  # PreArm:/Arm: → last said (s)
    modes: AvailableModes = field(default_factory=AvailableModes)
    uid: int = 0  # AUTOPILOT_VERSION.uid (ours: 0x5150… "QP")
    version_known: bool = False
    first_heartbeat_s: float = math.nan
    history: dict[str, History] = field(default_factory=lambda: {s: History() for s in SIGNALS})
    nav: NavState = field(default_factory=NavState)
    gps: GpsState = field(default_factory=GpsState)  # GPS_RAW_INT
    status_count: int = 0  # lines ever added to ``status``
    _chunks: dict[int, tuple[int, list[str], float]] = field(default_factory=dict)

    # ---- derived ---------------------------------------------------------------------------
    @property
    def armed(self) -> bool:
        return bool(self.base_mode & MAV_MODE_FLAG_SAFETY_ARMED)

    @property
    def is_quadpilot(self) -> bool:
        """Our vehicle (AUTOPILOT_VERSION's uid carries QUADPILOT_UID_TAG)."""
        return (self.uid >> 16) == QUADPILOT_UID_TAG

    @property
    def mode_name(self) -> str:
        return mode_name(self.autopilot, self.mav_type, self.custom_mode, self.base_mode)

    @property
    def prearm_ok(self) -> bool | None:
        """The pre-arm bit of SYS_STATUS; None when the vehicle does not report it."""
        if not self.have_sys_status or not self.sensors_present & MAV_SYS_STATUS_PREARM_CHECK:
            return None
        return bool(self.sensors_health & MAV_SYS_STATUS_PREARM_CHECK)

    @property
    def in_air(self) -> bool:
        """Flying, as far as the vehicle says (EXTENDED_SYS_STATE), else armed and above 0.3 m."""
        if self.landed_state in (2, 3, 4):  # IN_AIR, TAKEOFF, LANDING
            return True
        if self.landed_state == 1:
            return False
        return self.armed and self.alt_m == self.alt_m and self.alt_m > 0.3

    def unhealthy_sensors(self) -> int:
        """Bits present and enabled but not healthy (the pre-arm bit left out)."""
        bad = self.sensors_present & self.sensors_enabled & ~self.sensors_health
        return bad & ~MAV_SYS_STATUS_PREARM_CHECK

    def recent_prearm(self, now_s: float) -> list[str]:
        return [t for t, at in self.prearm_texts.items() if now_s - at <= PREARM_MEMORY_S]

    def heartbeat_age_s(self, now_s: float) -> float:
        return now_s - self.last_heartbeat_s

    # ---- updates ---------------------------------------------------------------------------
    def _on_statustext(self, m: object, now_s: float) -> None:
        """One STATUSTEXT; a chunked one (id ≠ 0) becomes one line once its last chunk (shorter
        than 50 bytes) is in, so a reason is never cut at 50 characters."""
        text = c_text(m.text)  # type: ignore[attr-defined]
        severity, chunk_id = m.severity, getattr(m, "id", 0)  # type: ignore[attr-defined]
        if not chunk_id:
            self._add_status(now_s, severity, text)
            return
        seq = getattr(m, "chunk_seq", 0)
        held = self._chunks.get(chunk_id)
        if held is None or seq == 0:
            if held is not None:
                self._add_status(held[2], held[0], "".join(held[1]))
            held = self._chunks[chunk_id] = (severity, [], now_s)
        held[1].append(text)
        if len(text.encode("utf-8", "replace")) < CHUNK_BYTES:
            del self._chunks[chunk_id]
            self._add_status(held[2], severity, "".join(held[1]))

    def _flush_chunks(self, now_s: float) -> None:
        for chunk_id, (severity, parts, t0) in list(self._chunks.items()):
            if now_s - t0 >= CHUNK_WAIT_S:
                del self._chunks[chunk_id]
                self._add_status(t0, severity, "".join(parts))

    def _add_status(self, t_s: float, severity: int, text: str) -> None:
        self.status.append(StatusLine(t_s, severity, text, self.sysid))
        self.status_count += 1
        if text.startswith(ARMING_PREFIXES):
            self.prearm_texts.pop(text, None)  # re-said: the newest last
            self.prearm_texts[text] = t_s

    def new_status(self, seen: int) -> list[StatusLine]:
        """The lines added after the first ``seen`` (those still kept)."""
        fresh = min(self.status_count - seen, len(self.status))
        return list(self.status)[-fresh:] if fresh > 0 else []

    def on_message(self, m: object, now_s: float) -> None:
        t = m.get_type()  # type: ignore[attr-defined]
        h = self.history
        if t in NAV_MESSAGES:
            self.nav.on_message(m, t, now_s)
        elif t == "GPS_RAW_INT":
            self.gps.on_message(m, now_s)
        if t == "HEARTBEAT":
            if m.autopilot == MAV_AUTOPILOT_INVALID:  # type: ignore[attr-defined]
                return  # a camera, gimbal, companion …: not the flight controller
            self.mav_type, self.autopilot = m.type, m.autopilot  # type: ignore[attr-defined]
            self.base_mode, self.custom_mode = m.base_mode, m.custom_mode  # type: ignore[attr-defined]
            self.system_status = m.system_status  # type: ignore[attr-defined]
            self.compid = m.get_srcComponent()  # type: ignore[attr-defined]
            self.last_heartbeat_s = now_s
            if self.first_heartbeat_s != self.first_heartbeat_s:
                self.first_heartbeat_s = now_s
        elif t == "ATTITUDE":
            self.roll_deg = m.roll * RAD2DEG  # type: ignore[attr-defined]
            self.pitch_deg = m.pitch * RAD2DEG  # type: ignore[attr-defined]
            self.yaw_deg = m.yaw * RAD2DEG  # type: ignore[attr-defined]
            self.p_dps = m.rollspeed * RAD2DEG  # type: ignore[attr-defined]
            self.q_dps = m.pitchspeed * RAD2DEG  # type: ignore[attr-defined]
            self.r_dps = m.yawspeed * RAD2DEG  # type: ignore[attr-defined]
            for name in ("roll_deg", "pitch_deg", "yaw_deg", "p_dps", "q_dps", "r_dps"):
                h[name].add(now_s, getattr(self, name))
        elif t == "ATTITUDE_TARGET":
            q = list(m.q)  # type: ignore[attr-defined]
            if not m.type_mask & 0x80 and all(math.isfinite(x) for x in q):  # type: ignore[attr-defined]
                r, p, y = quat_to_euler_deg(q)
                self.roll_target_deg, self.pitch_target_deg, self.yaw_target_deg = r, p, y
            self.p_target_dps = m.body_roll_rate * RAD2DEG  # type: ignore[attr-defined]
            self.q_target_dps = m.body_pitch_rate * RAD2DEG  # type: ignore[attr-defined]
            self.r_target_dps = m.body_yaw_rate * RAD2DEG  # type: ignore[attr-defined]
            for name in ("roll_target_deg", "pitch_target_deg", "yaw_target_deg",
                         "p_target_dps", "q_target_dps", "r_target_dps"):  # fmt: skip
                h[name].add(now_s, getattr(self, name))
        elif t == "GLOBAL_POSITION_INT":
            self.alt_m = m.relative_alt / 1000.0  # type: ignore[attr-defined]
            self.climb_mps = -m.vz / 100.0  # type: ignore[attr-defined]
            if m.hdg != 65535:  # type: ignore[attr-defined]
                self.heading_deg = m.hdg / 100.0  # type: ignore[attr-defined]
            h["alt_m"].add(now_s, self.alt_m)
            h["climb_mps"].add(now_s, self.climb_mps)
        elif t == "VFR_HUD":
            self.heading_deg = float(m.heading)  # type: ignore[attr-defined]
            self.groundspeed_mps = m.groundspeed  # type: ignore[attr-defined]
            self.throttle_pct = float(m.throttle)  # type: ignore[attr-defined]
            self.climb_mps = m.climb  # type: ignore[attr-defined]
            if self.alt_m != self.alt_m:
                self.alt_m = m.alt  # type: ignore[attr-defined]
        elif t == "SYS_STATUS":
            self.have_sys_status = True
            self.sensors_present = m.onboard_control_sensors_present  # type: ignore[attr-defined]
            self.sensors_enabled = m.onboard_control_sensors_enabled  # type: ignore[attr-defined]
            self.sensors_health = m.onboard_control_sensors_health  # type: ignore[attr-defined]
            mv = m.voltage_battery  # type: ignore[attr-defined]
            self.battery_v = mv / 1000.0 if 0 < mv < 65535 else self.battery_v
            ca = m.current_battery  # type: ignore[attr-defined]
            self.battery_a = ca / 100.0 if ca >= 0 else self.battery_a
            pct = m.battery_remaining  # type: ignore[attr-defined]
            self.battery_pct = float(pct) if 0 <= pct <= 100 else self.battery_pct
        elif t == "BATTERY_STATUS":
            cells = [c for c in m.voltages if c != 65535]  # type: ignore[attr-defined]
            if cells and m.id == 0:  # type: ignore[attr-defined]
                self.battery_v = cells[0] / 1000.0 if len(cells) == 1 else sum(cells) / 1000.0
            ca = m.current_battery  # type: ignore[attr-defined]
            if ca >= 0:
                self.battery_a = ca / 100.0
            pct = m.battery_remaining  # type: ignore[attr-defined]
            if 0 <= pct <= 100:
                self.battery_pct = float(pct)
        elif t == "SERVO_OUTPUT_RAW":
            self.servo_pwm_us = (
                float(m.servo1_raw), float(m.servo2_raw),  # type: ignore[attr-defined]
                float(m.servo3_raw), float(m.servo4_raw),  # type: ignore[attr-defined]
            )  # fmt: skip
        elif t == "RC_CHANNELS":
            n = max(0, min(18, m.chancount or 8))  # type: ignore[attr-defined]
            self.rc_pwm_us = tuple(getattr(m, f"chan{i}_raw") for i in range(1, n + 1))
            self.rc_rssi = m.rssi  # type: ignore[attr-defined]
        elif t == "EXTENDED_SYS_STATE":
            self.landed_state = m.landed_state  # type: ignore[attr-defined]
        elif t == "STATUSTEXT":
            self._on_statustext(m, now_s)
        elif t == "AUTOPILOT_VERSION":
            self.uid = m.uid  # type: ignore[attr-defined]
            self.version_known = True
        elif t == "AVAILABLE_MODES":
            self.modes.add(m)
        elif t == "AVAILABLE_MODES_MONITOR":
            self.modes.on_monitor(m.seq)  # type: ignore[attr-defined]
        if self._chunks and t != "STATUSTEXT":
            self._flush_chunks(now_s)


@dataclass
class GroundState:
    """Everything heard on one link."""

    link: LinkHealth = field(default_factory=LinkHealth)
    vehicles: dict[int, VehicleView] = field(default_factory=dict)
    selected: int | None = None
    log: deque[StatusLine] = field(default_factory=lambda: deque(maxlen=STATUS_LOG_LEN))
    log_count: int = 0  # lines ever appended to ``log`` (for readers that show only new ones)

    def add_log(self, line: StatusLine) -> None:
        self.log.append(line)
        self.log_count += 1

    def new_log_lines(self, seen: int) -> tuple[list[StatusLine], int]:
        """The lines after the first ``seen`` ever appended (those still kept), and the count."""
        fresh = min(self.log_count - seen, len(self.log))
        return (list(self.log)[-fresh:] if fresh > 0 else []), self.log_count

    @property
    def vehicle(self) -> VehicleView | None:
        return self.vehicles.get(self.selected) if self.selected is not None else None

    def on_message(self, m: object, now_s: float) -> VehicleView | None:
        """Update from one message; returns the vehicle it was about (None: not a vehicle)."""
        sysid = m.get_srcSystem()  # type: ignore[attr-defined]
        self.link.on_message(sysid, m.get_srcComponent(), m.get_seq(), now_s)  # type: ignore[attr-defined]
        t = m.get_type()  # type: ignore[attr-defined]
        v = self.vehicles.get(sysid)
        if v is None:
            if t != "HEARTBEAT" or m.type in GCS_TYPES or m.autopilot == MAV_AUTOPILOT_INVALID:  # type: ignore[attr-defined]
                return None  # a vehicle is known by its flight controller's heartbeat
            v = self.vehicles[sysid] = VehicleView(sysid)
            if self.selected is None:
                self.selected = sysid
        seen = v.status_count
        v.on_message(m, now_s)
        if v.status_count != seen:
            for line in v.new_status(seen):
                self.add_log(line)
        return v

    def select(self, sysid: int) -> bool:
        if sysid in self.vehicles:
            self.selected = sysid
            return True
        return False
