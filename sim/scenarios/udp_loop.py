"""The closed loop through the real processes: ``--transport udp`` for every scenario.

This process is the simulator (the same :class:`sim.server.SimServer` lockstep code as
``quadpilot sim``, over a UDP sim link) and the pilot (a MAVLink ground client); the vehicle is a
real ``quadpilot autopilot`` process started here, talked to only over MAVLink 2:

* sticks → ``RC_CHANNELS_OVERRIDE`` (sent when they change, and every 0.5 s of sim time);
* mode → ``MAV_CMD_DO_SET_MODE``, heading → ``MAV_CMD_CONDITION_YAW``, arming →
  ``MAV_CMD_COMPONENT_ARM_DISARM``, parameters → ``PARAM_SET`` (confirmed by ``PARAM_VALUE``);
* a push → the documented sim command 31010 sent to the autopilot, which relays it over the
  sim link to the simulator here;
* the vehicle's state (estimate, armed, failsafes) → ``REQUEST_MESSAGE`` answered at once;
  setpoints for the trace → ``ATTITUDE_TARGET`` and ``POSITION_TARGET_LOCAL_NED`` streamed at
  the control rate and matched to the steps by ``time_boot_ms``.

Lockstep keeps it deterministic: every request is answered before the next sample is sent, and
the autopilot serves ground datagrams that arrived before a sample ahead of that sample. Figures
differ from in-process only by what the wire does (float32 sensors, 1 µs RC steps).
"""

from __future__ import annotations

import math
import select
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from autopilot.service.pilot import stick_to_pwm, throttle_to_pwm
from autopilot.service.telemetry import mavlink
from protocol.attitude import quat_to_euler_deg
from protocol.hil import CMD_SIM_PUSH, ESC_PWM_MIN_US, ESC_PWM_SPAN_US
from protocol.link import open_link
from quadpilot.sitl import child_setup, stop_all
from sim.scenarios.runner import ClosedLoop, ScenarioConfig, ScenarioError, Trace, record_truth
from sim.scenarios.udp_nav import UdpNavigation
from sim.server import SimServer
from sim.transport import UdpTransport
from sim.world import SimConfig

START_TIMEOUT_S = 20.0  # wall time for the autopilot to come up
REPLY_TIMEOUT_S = 5.0  # wall time for any one answer
RC_REFRESH_US = 500_000  # resend unchanged sticks this often (sim time): RC loss is 3 s
STATE_EVERY_S = 0.1  # battery/armed conditions are asked for this often (sim time)
RESULT_ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
ATTITUDE_TARGET = mavlink.MAVLINK_MSG_ID_ATTITUDE_TARGET
POSITION_TARGET = mavlink.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class UdpLoop(UdpNavigation, ClosedLoop):
    """A :class:`ClosedLoop` whose vehicle is a ``quadpilot autopilot`` process (see module)."""

    MAX_RATE_HZ = 1000.0  # time_boot_ms matches setpoints to steps: at most one step a ms

    def __init__(self, cfg: ScenarioConfig, sim_config: SimConfig | None = None) -> None:
        self._setup(cfg, sim_config)
        self._trace = Trace()
        self._record_every = 1
        self._period_us = round(1e6 / cfg.control_rate_hz)
        self._sent_sticks: tuple[int, ...] = ()
        self._sticks_sent_us = -RC_REFRESH_US
        self._targets: dict[int, tuple[float, float, float, float]] = {}  # ms → r, p, y, p_rate
        self._alt_targets: dict[int, float] = {}
        self._rows: list[int] = []  # time_boot_ms of the vehicle step behind each trace row
        self._filled = 0
        self._replies: list[object] = []
        self._state_cache: dict[str, tuple[int, object]] = {}
        self._dir = Path(tempfile.mkdtemp(prefix="quadpilot-scenario-"))
        self._proc: subprocess.Popen[bytes] | None = None
        try:
            self._start()
        except BaseException:
            self.close()
            raise

    # ------------------------------------------------------------------ processes, links
    def _start(self) -> None:
        self.ground = open_link("udpin:127.0.0.1:0", source_system=255, source_component=190)
        self.ground.mav.robust_parsing = True
        self._gsock: socket.socket = self.ground.port
        self._gsock.setblocking(False)
        gport = self._gsock.getsockname()[1]
        for _attempt in range(3):  # the sim port is picked free, then bound by the child
            sport = _free_udp_port()
            self._spawn(sport, gport)
            if self._wait_param_echo("ANGLE_MAX", START_TIMEOUT_S):
                break
            if self._proc is not None and self._proc.poll() is None:
                raise ScenarioError("the autopilot process did not answer: " + self._stderr())
        else:
            raise ScenarioError("the autopilot process would not start: " + self._stderr())
        self.simlink = open_link(f"udpout:127.0.0.1:{sport}", source_system=1, source_component=51)
        self.server = SimServer(self.sim, UdpTransport(self.simlink), self.simlink.mav)
        for name in self.registry.changed_from_default():
            self._set_param(name, self.registry[name])
        self.record_every = 1

    def _spawn(self, sim_port: int, ground_port: int) -> None:
        cmd = [
            sys.executable, "-m", "autopilot.service", "--sim", f"udpin:127.0.0.1:{sim_port}",
            "--out", f"udpout:127.0.0.1:{ground_port}", "--state-dir", str(self._dir),
            "--preset", self.cfg.preset,
        ]  # fmt: skip
        err = open(self._dir / "autopilot.err", "wb")  # noqa: SIM115 (the child keeps it)
        self._proc = subprocess.Popen(
            cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=err,
            preexec_fn=lambda: child_setup(None),
        )  # fmt: skip
        err.close()

    def _stderr(self) -> str:
        try:
            text = (self._dir / "autopilot.err").read_text(errors="replace").strip()
        except OSError:
            text = ""
        return text[-800:] or "(no output)"

    def close(self) -> None:
        if getattr(self, "ground", None) is not None and hasattr(self, "_trace"):
            self._fill_targets()
        if self._proc is not None:
            stop_all({"autopilot": self._proc})
            self._proc = None
        for name in ("ground", "simlink"):
            link = getattr(self, name, None)
            if link is not None:
                link.close()
                setattr(self, name, None)
        shutil.rmtree(self._dir, ignore_errors=True)

    # ------------------------------------------------------------------ ground messages
    def _pump_ground(self) -> None:
        """Handle every ground datagram waiting now."""
        mav, sock = self.ground.mav, self._gsock
        while True:
            try:
                data, addr = sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            if addr not in self.ground.clients:  # where pymavlink's udpin link writes to
                self.ground.clients.add(addr)
                self.ground.clients_last_alive[addr] = time.time()
            try:
                msgs = mav.parse_buffer(data) or ()
            except Exception:  # a malformed frame: skip it
                continue
            for m in msgs:
                self._on_ground(m)

    def _on_ground(self, m: object) -> None:
        t = m.get_type()  # type: ignore[attr-defined]
        if t == "ATTITUDE_TARGET":
            r, p, y = quat_to_euler_deg(m.q)  # type: ignore[attr-defined]
            self._targets[m.time_boot_ms] = (r, p, y, math.degrees(m.body_roll_rate))  # type: ignore[attr-defined]
        elif t == "POSITION_TARGET_LOCAL_NED":
            self._alt_targets[m.time_boot_ms] = -m.z  # type: ignore[attr-defined]
        elif t == "STATUSTEXT":
            text = m.text  # type: ignore[attr-defined]
            self.events.append(f"{self.t_s:8.3f} {text}")
        elif t in ("COMMAND_ACK", "PARAM_VALUE", "HEARTBEAT", "SYS_STATUS", "BATTERY_STATUS",
                   "LOCAL_POSITION_NED", "HOME_POSITION"):  # fmt: skip
            self._replies.append(m)

    def _await(self, match, timeout_s: float = REPLY_TIMEOUT_S, resend=None) -> object | None:
        """Wait (wall time, no stepping) for a ground reply ``match(m)`` accepts."""
        deadline = time.monotonic() + timeout_s
        next_resend = time.monotonic() + 0.5
        while True:
            self._pump_ground()
            for i, m in enumerate(self._replies):
                if match(m):
                    del self._replies[: i + 1]
                    return m
            self._replies.clear()
            now = time.monotonic()
            if now >= deadline:
                return None
            if self._proc is not None and self._proc.poll() is not None:
                raise ScenarioError("the autopilot process died: " + self._stderr())
            if resend is not None and now >= next_resend:
                resend()
                next_resend = now + 0.5
            socket_wait(self._gsock, min(0.05, deadline - now))

    def _command(self, command: int, *params: float) -> int:
        p = list(params) + [0.0] * (7 - len(params))
        self._replies.clear()
        self.ground.mav.command_long_send(1, 1, command, 0, *p)
        ack = self._await(lambda m: m.get_type() == "COMMAND_ACK" and m.command == command)
        if ack is None:
            raise ScenarioError(f"no COMMAND_ACK for command {command}")
        return ack.result  # type: ignore[attr-defined]

    def _request(self, msg_type: str, msgid: int) -> object:
        self._replies.clear()
        self.ground.mav.command_long_send(1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, msgid,
                                          0, 0, 0, 0, 0, 0)  # fmt: skip
        m = self._await(lambda m: m.get_type() == msg_type)
        if m is None:
            raise ScenarioError(f"no {msg_type} from the autopilot")
        return m

    def _wait_param_echo(self, name: str, timeout_s: float) -> object | None:
        def ask() -> None:
            self.ground.mav.param_request_read_send(1, 1, name.encode(), -1)

        ask()
        return self._await(
            lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == name, timeout_s, ask
        )

    def _set_param(self, name: str, value: float) -> None:
        self._replies.clear()
        self.ground.mav.param_set_send(1, 1, name.encode(), value,
                                       mavlink.MAV_PARAM_TYPE_REAL32)  # fmt: skip
        pv = self._await(lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == name)
        if pv is None or not math.isclose(pv.param_value, value, rel_tol=1e-6, abs_tol=1e-6):  # type: ignore[attr-defined]
            raise ScenarioError(f"the autopilot refused {name} = {value:g}: " + self._last_text())

    def _last_text(self) -> str:
        return self.events[-1] if self.events else "(no reason given)"

    def _set_interval(self, msgid: int, interval_us: int) -> None:
        result = self._command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msgid, interval_us)
        if result != RESULT_ACCEPTED:
            raise ScenarioError(f"the autopilot will not stream message {msgid}")

    # ------------------------------------------------------------------ stepping
    def step(self) -> None:
        t_us = self.sim.time_us
        self.pilot.time_us = t_us
        if self.pilot_alt_m is not None:
            self._pilot_throttle()
        self._send_sticks(t_us)
        if not self.server.exchange(self.frame, REPLY_TIMEOUT_S):
            raise ScenarioError(
                f"the autopilot did not answer the sample at t={t_us * 1e-6:.3f} s: "
                + self._stderr()
            )
        cmd = self.server.last_cmd
        self.frame = self.sim.step(cmd)
        self._pump_ground()
        self._n += 1
        if self.record_every and self._n % self.record_every == 0:
            self._record_row(t_us, cmd)
        if self._n % 1000 == 0:
            self._fill_targets(wait=False)

    def _send_sticks(self, t_us: int) -> None:
        p = self.pilot
        chans = (stick_to_pwm(p.roll), stick_to_pwm(p.pitch), throttle_to_pwm(p.throttle),
                 stick_to_pwm(p.yaw))  # fmt: skip
        if chans == self._sent_sticks and t_us - self._sticks_sent_us < RC_REFRESH_US:
            return
        self._sent_sticks, self._sticks_sent_us = chans, t_us
        keep = 65535  # UINT16_MAX: leave the channel as it is
        self.ground.mav.rc_channels_override_send(1, 1, *chans, keep, keep, keep, keep)

    def _record_row(self, t_vehicle_us: int, cmd: list[float]) -> None:
        pwm = tuple(ESC_PWM_MIN_US + c * ESC_PWM_SPAN_US for c in cmd)
        record_truth(self._trace, self.sim.truth(), pwm)
        self._rows.append(t_vehicle_us // 1000)  # its setpoints come later, by this time

    @property
    def record_every(self) -> int:  # type: ignore[override]
        """Record every N-th step (0: none). The setpoint streams run at the control rate
        while anything is recorded (so each row finds its step's setpoints), off with 0."""
        return self._record_every

    @record_every.setter
    def record_every(self, n: int) -> None:
        self._record_every = n
        interval = self._period_us if n > 0 else -1
        self._set_interval(ATTITUDE_TARGET, interval)
        self._set_interval(POSITION_TARGET, interval)

    @property
    def trace(self) -> Trace:  # type: ignore[override]
        """The trace, with the setpoints the vehicle streamed filled in so far."""
        self._fill_targets()
        return self._trace

    def _fill_targets(self, wait: bool = True) -> None:
        """Give the recorded rows their setpoints. ``wait``: all rows, waiting (bounded) for the
        last step's, which the autopilot sends after its answer; otherwise all but the last
        row, whose setpoints may still be in flight (those of every earlier step went out
        before the answer that ended that row's step, so they are in by now)."""
        tr = self._trace
        end = len(self._rows) if wait else len(self._rows) - 1
        if self._filled >= end:
            return
        if wait and self._rows[-1] not in self._targets:
            wait_until = time.monotonic() + 5.0  # returns as soon as they are in
            while self._rows[-1] not in self._targets and time.monotonic() < wait_until:
                socket_wait(self._gsock, 0.01)
                self._pump_ground()
        nan4 = (math.nan,) * 4
        for i in range(self._filled, end):
            ms = self._rows[i]
            prev = (tr.roll_target_deg[-1], tr.pitch_target_deg[-1], tr.yaw_target_deg[-1],
                    tr.roll_rate_target_dps[-1]) if i else nan4  # fmt: skip
            r, p, y, rate = self._targets.pop(ms, prev)  # a lost datagram: hold the last one
            tr.roll_target_deg.append(r)
            tr.pitch_target_deg.append(p)
            tr.yaw_target_deg.append(y)
            tr.roll_rate_target_dps.append(rate)
            prev_alt = tr.alt_target_m[-1] if i else math.nan
            tr.alt_target_m.append(self._alt_targets.pop(ms, prev_alt))
        self._filled = end
        if end:  # setpoints of steps that are not in the trace (record_every > 1)
            last = self._rows[end - 1]
            self._targets = {k: x for k, x in self._targets.items() if k > last}
            self._alt_targets = {k: x for k, x in self._alt_targets.items() if k > last}

    # ------------------------------------------------------------------ the vehicle
    def arm(self, timeout_s: float = 10.0) -> None:
        self.sticks(0.0, 0.0, 0.0, 0.0)
        prearm = mavlink.MAV_SYS_STATUS_PREARM_CHECK

        def ready() -> bool:
            st = self._request("SYS_STATUS", mavlink.MAVLINK_MSG_ID_SYS_STATUS)
            return bool(st.onboard_control_sensors_health & prearm)  # type: ignore[attr-defined]

        self.run_until(ready, timeout_s, "pre-arm checks: " + self._last_text())
        if self._command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) != RESULT_ACCEPTED:
            raise ScenarioError("arming refused: " + self._last_text())
        self.run_for(self.param("ARMING_DELAY_S") + 0.1)

    def set_mode(self, mode: int) -> None:
        flag = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self._command(mavlink.MAV_CMD_DO_SET_MODE, flag, mode) != RESULT_ACCEPTED:
            raise ScenarioError(f"mode {mode} refused: " + self._last_text())

    def param(self, name: str) -> float:
        pv = self._wait_param_echo(name, REPLY_TIMEOUT_S)
        if pv is None:
            raise ScenarioError(f"no value for parameter {name}")
        return float(pv.param_value)  # type: ignore[attr-defined]

    def set_heading(self, heading_deg: float) -> None:
        result = self._command(mavlink.MAV_CMD_CONDITION_YAW, heading_deg, 0.0, 0.0, 0.0)
        if result != RESULT_ACCEPTED:
            raise ScenarioError(f"heading {heading_deg:g}° refused (result {result})")

    def alt_climb(self) -> tuple[float, float]:
        m = self._request("LOCAL_POSITION_NED", mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED)
        return -m.z, -m.vz  # type: ignore[attr-defined]

    def hover_throttle(self) -> float:
        return self.param("MOT_THST_HOVER")

    def _cached(self, key: str, fetch) -> object:
        """``fetch()`` at most every STATE_EVERY_S of sim time (conditions polled per step)."""
        t = self.sim.time_us
        hit = self._state_cache.get(key)
        if hit is None or t - hit[0] >= STATE_EVERY_S * 1e6:
            hit = (t, fetch())
            self._state_cache[key] = hit
        return hit[1]

    def armed(self) -> bool:
        hb = self._cached(
            "hb", lambda: self._request("HEARTBEAT", mavlink.MAVLINK_MSG_ID_HEARTBEAT)
        )
        return bool(hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)  # type: ignore[attr-defined]

    def battery_critical(self) -> bool:
        def fetch() -> object:
            return self._request("BATTERY_STATUS", mavlink.MAVLINK_MSG_ID_BATTERY_STATUS)

        bs = self._cached("battery", fetch)
        critical = (mavlink.MAV_BATTERY_CHARGE_STATE_CRITICAL,
                    mavlink.MAV_BATTERY_CHARGE_STATE_EMERGENCY)  # fmt: skip
        return bs.charge_state in critical  # type: ignore[attr-defined]

    def push(
        self,
        force_n: tuple[float, float, float],
        torque_nm: tuple[float, float, float],
        duration_s: float,
    ) -> None:
        result = self._command(CMD_SIM_PUSH, *force_n, duration_s, *torque_nm)
        if result != RESULT_ACCEPTED:
            raise ScenarioError(f"push refused by the autopilot (result {result})")
        self.server.drain()  # the relayed command is here now: it acts from the next step


def socket_wait(sock: socket.socket, timeout_s: float) -> None:
    """Block until ``sock`` is readable or ``timeout_s`` (wall) has passed."""
    if timeout_s > 0:
        select.select((sock,), (), (), timeout_s)
