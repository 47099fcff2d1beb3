"""The in-process closed loop: ``Vehicle`` + ``Simulation``, no sockets, with a flight recorder.

A scenario drives it like a pilot would (sticks, mode changes, arm command) and reads the sim's
true state for its figures. Same seed → same flight, exactly.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

from autopilot.failsafe import Failsafe
from autopilot.modes import ALT_HOLD
from autopilot.params import make_registry
from autopilot.types import PilotInput
from autopilot.vehicle import Vehicle
from protocol.hil import ESC_PWM_MIN_US, ESC_PWM_SPAN_US
from protocol.mission import FENCE, MISSION, RALLY, MissionItem, check_item, list_problem
from sim.world import SimConfig, Simulation, TruthState


class ScenarioError(RuntimeError):
    """A scenario could not do what it set out to (e.g. the vehicle never armed)."""


@dataclass
class ScenarioConfig:
    """What every scenario takes from the command line."""

    preset: str = "tuned"
    params: dict[str, float] = field(default_factory=dict)
    seed: int = 0
    battery_mah: float = 2200.0
    control_rate_hz: float = 400.0
    noise: bool = True
    motor_lag: bool = True
    gps_errors: bool = True  # the GPS's noise and walk (sim.gps); off: it reports the truth
    transport: str = "inprocess"  # or "udp": through a real autopilot process (udp_loop)


TRANSPORTS = ("inprocess", "udp")
_open_loops: list[ClosedLoop] = []


def open_loop(cfg: ScenarioConfig, sim_config: SimConfig | None = None) -> ClosedLoop:
    """The closed loop ``cfg.transport`` asks for; :func:`close_loops` releases them all."""
    if cfg.transport == "inprocess":
        loop = ClosedLoop(cfg, sim_config)
    elif cfg.transport == "udp":
        from sim.scenarios.udp_loop import UdpLoop  # processes and sockets: only when asked

        loop = UdpLoop(cfg, sim_config)
    else:
        raise ScenarioError(f"unknown transport {cfg.transport!r}; known: {', '.join(TRANSPORTS)}")
    _open_loops.append(loop)
    return loop


def close_loops() -> None:
    """Close every loop :func:`open_loop` opened (stops the autopilot processes)."""
    while _open_loops:
        _open_loops.pop().close()


@dataclass
class Trace:
    """Recorded time series (true state from the sim, targets from the vehicle)."""

    t_s: list[float] = field(default_factory=list)
    roll_deg: list[float] = field(default_factory=list)
    pitch_deg: list[float] = field(default_factory=list)
    yaw_deg: list[float] = field(default_factory=list)
    p_dps: list[float] = field(default_factory=list)
    q_dps: list[float] = field(default_factory=list)
    r_dps: list[float] = field(default_factory=list)
    alt_m: list[float] = field(default_factory=list)
    north_m: list[float] = field(default_factory=list)
    east_m: list[float] = field(default_factory=list)
    roll_target_deg: list[float] = field(default_factory=list)
    pitch_target_deg: list[float] = field(default_factory=list)
    yaw_target_deg: list[float] = field(default_factory=list)
    roll_rate_target_dps: list[float] = field(default_factory=list)
    alt_target_m: list[float] = field(default_factory=list)
    motor_pwm_us: list[tuple[float, float, float, float]] = field(default_factory=list)
    battery_v: list[float] = field(default_factory=list)

    def window(self, t0_s: float, t1_s: float) -> tuple[int, int]:
        """Index range [i0, i1) of samples with t0 ≤ t < t1."""
        ts = self.t_s
        i0 = next((i for i, t in enumerate(ts) if t >= t0_s), len(ts))
        i1 = next((i for i in range(i0, len(ts)) if ts[i] >= t1_s), len(ts))
        return i0, i1


def record_truth(tr: Trace, s: TruthState, pwm: tuple[float, ...]) -> None:
    """Append the sim's true state ``s`` and the motor outputs to ``tr`` (not the setpoints)."""
    tr.t_s.append(s.time_us * 1e-6)
    tr.roll_deg.append(math.degrees(s.roll_rad))
    tr.pitch_deg.append(math.degrees(s.pitch_rad))
    tr.yaw_deg.append(math.degrees(s.yaw_rad))
    tr.p_dps.append(math.degrees(s.p_rps))
    tr.q_dps.append(math.degrees(s.q_rps))
    tr.r_dps.append(math.degrees(s.r_rps))
    tr.alt_m.append(-s.z_m)
    tr.north_m.append(s.x_m)
    tr.east_m.append(s.y_m)
    tr.motor_pwm_us.append(pwm)  # type: ignore[arg-type]
    tr.battery_v.append(s.battery_voltage_v)


class ClosedLoop:
    """One vehicle flying one simulated airframe, stepped at the control rate."""

    MAX_RATE_HZ = 2000.0

    def __init__(self, cfg: ScenarioConfig, sim_config: SimConfig | None = None) -> None:
        self._setup(cfg, sim_config)
        self.vehicle = Vehicle(self.registry)
        self.trace = Trace()
        self.record_every = 1

    def _setup(self, cfg: ScenarioConfig, sim_config: SimConfig | None) -> None:
        """What every closed loop has: the checked config and parameters, the simulation, the
        pilot's sticks."""
        self.cfg = cfg
        if not 50.0 <= cfg.control_rate_hz <= self.MAX_RATE_HZ:
            raise ScenarioError(
                f"control rate {cfg.control_rate_hz:g} Hz outside 50..{self.MAX_RATE_HZ:g} Hz"
            )
        if not 100.0 <= cfg.battery_mah <= 20000.0:
            raise ScenarioError(f"battery {cfg.battery_mah:g} mAh outside 100..20000 mAh")
        self.registry = make_registry(cfg.preset)
        errors = self.registry.set_many(cfg.params)
        if errors:
            raise ScenarioError("; ".join(errors))
        sc = sim_config or SimConfig()
        sc.seed = cfg.seed
        sc.battery_mah = cfg.battery_mah
        sc.control_rate_hz = cfg.control_rate_hz
        sc.noise = cfg.noise
        sc.motor_lag = cfg.motor_lag
        sc.gps_errors = cfg.gps_errors
        self.sim = Simulation(sc)
        self.pilot = PilotInput(throttle=0.0, present=True)
        self.pilot_live = True  # False: the pilot's input stops arriving (RC loss as it happens)
        self.frame = self.sim.sensors()
        self.pilot_alt_m: float | None = None  # a scripted pilot holds this on the throttle
        self._n = 0
        self.events: list[str] = []
        self._lists: dict[int, list[MissionItem]] = {}

    @property
    def t_s(self) -> float:
        return self.sim.time_us * 1e-6

    def step(self) -> None:
        t_us = self.sim.time_us
        if self.pilot_live:
            self.pilot.time_us = t_us
        if self.pilot_alt_m is not None:
            self._pilot_throttle()
        out = self.vehicle.step(self.frame, self.pilot, t_us)
        fix = self.sim.gps_fix  # arrived with this frame: fused after the step, as over UDP
        if fix is not None:
            self.vehicle.feed_gps(fix)
        pwm = out.motor_pwm_us
        self.frame = self.sim.step(
            (
                (pwm[0] - ESC_PWM_MIN_US) / ESC_PWM_SPAN_US,
                (pwm[1] - ESC_PWM_MIN_US) / ESC_PWM_SPAN_US,
                (pwm[2] - ESC_PWM_MIN_US) / ESC_PWM_SPAN_US,
                (pwm[3] - ESC_PWM_MIN_US) / ESC_PWM_SPAN_US,
            )
        )
        if self.vehicle.events:
            self.events.extend(
                f"{e.time_us * 1e-6:8.3f} {e.text}" for e in self.vehicle.pop_events()
            )
        self._n += 1
        if self.record_every and self._n % self.record_every == 0:
            self._record(pwm)

    def _pilot_throttle(self) -> None:
        """A pilot's eye on the height in manual-throttle modes: nudge the throttle stick around
        mid-stick (= the hover throttle) by the altitude and climb rate it sees (true state)."""
        s = self.sim.truth()
        stick = 0.5 + 0.08 * (self.pilot_alt_m + s.z_m) + 0.1 * s.vd_mps
        self.pilot.throttle = 0.2 if stick < 0.2 else 0.8 if stick > 0.8 else stick

    def _record(self, pwm: tuple[float, float, float, float]) -> None:
        tr = self.trace
        record_truth(tr, self.sim.truth(), pwm)
        v = self.vehicle
        tr.roll_target_deg.append(v.roll_target_deg)
        tr.pitch_target_deg.append(v.pitch_target_deg)
        tr.yaw_target_deg.append(v.yaw_target_deg)
        tr.roll_rate_target_dps.append(v.att.rate_target_roll_dps)
        tr.alt_target_m.append(v.alt_target_m)

    # ------------------------------------------------------------------ pilot helpers
    def run_for(self, seconds: float) -> None:
        n = round(seconds * self.cfg.control_rate_hz)
        step = self.step
        for _ in range(n):
            step()

    def run_until(
        self, cond: Callable[[], bool], timeout_s: float, what: str | Callable[[], str]
    ) -> float:
        """Step until ``cond()``; returns the time it took. Raises after ``timeout_s``, saying
        ``what`` (or what ``what()`` says then) was awaited."""
        t0 = self.t_s
        n = round(timeout_s * self.cfg.control_rate_hz)
        for _ in range(n):
            if cond():
                return self.t_s - t0
            self.step()
        text = what() if callable(what) else what
        raise ScenarioError(f"timed out after {timeout_s:g} s waiting for {text}")

    def sticks(
        self,
        roll: float | None = None,
        pitch: float | None = None,
        yaw: float | None = None,
        throttle: float | None = None,
    ) -> None:
        p = self.pilot
        if roll is not None:
            p.roll = roll
        if pitch is not None:
            p.pitch = pitch
        if yaw is not None:
            p.yaw = yaw
        if throttle is not None:
            p.throttle = throttle

    def arm(self, timeout_s: float = 10.0) -> None:
        """Wait for the pre-arm checks, arm by command, wait out the motor spin-up delay."""
        v = self.vehicle
        self.sticks(0.0, 0.0, 0.0, 0.0)
        self.run_until(v.prearm_ok, timeout_s, lambda: "pre-arm checks: " + _reasons(v))
        result = v.arm()
        if not result.ok:
            raise ScenarioError(f"arming refused: {result.text}")
        self.run_for(self.vehicle.params["ARMING_DELAY_S"] + 0.1)

    def takeoff(self, alt_m: float = 2.0, settle_s: float = 4.0) -> None:
        """ALT_HOLD take-off with the throttle stick, like a pilot: climb, centre, settle."""
        self.set_mode(ALT_HOLD)
        self.sticks(throttle=0.85)
        accel = self.param("PILOT_ACCEL_Z")

        def near() -> bool:  # centre the stick one stopping distance early
            alt, climb = self.alt_climb()
            c = max(climb, 0.0)
            return alt >= alt_m - c * c / (2.0 * accel)

        self.run_until(near, 20.0, f"climb to {alt_m} m")
        self.sticks(throttle=0.5)
        self.run_for(settle_s)

    # ------------------------------------------------------------------ the vehicle, as a
    # scenario sees it (a remote vehicle answers the same over MAVLink: sim.scenarios.udp_loop)
    def set_mode(self, mode: int) -> None:
        ok, text = self.vehicle.set_mode(mode)
        if not ok:
            raise ScenarioError(text)

    def param(self, name: str) -> float:
        return self.vehicle.params[name]

    def set_heading(self, heading_deg: float) -> None:
        """Hold this heading (MAV_CMD_CONDITION_YAW, absolute)."""
        self.vehicle.set_heading_target(heading_deg)

    def alt_climb(self) -> tuple[float, float]:
        """The vehicle's estimate: altitude (m) and climb rate (m/s)."""
        return self.vehicle.est.alt_m, self.vehicle.est.climb_mps

    def hover_throttle(self) -> float:
        """The learned hover throttle (0..1)."""
        return self.vehicle.alt.hover_throttle

    def armed(self) -> bool:
        return self.vehicle.armed

    def battery_critical(self) -> bool:
        return bool(self.vehicle.failsafe.active & Failsafe.BATTERY_CRITICAL)

    def push(
        self,
        force_n: tuple[float, float, float],
        torque_nm: tuple[float, float, float],
        duration_s: float,
    ) -> None:
        """A shove on the airframe (body frame), from the next step on."""
        self.sim.push(force_n, torque_nm, duration_s)

    def guided_takeoff(self, alt_m: float) -> None:
        """MAV_CMD_NAV_TAKEOFF in GUIDED: climb to ``alt_m`` above home."""
        ok, text = self.vehicle.guided_takeoff(alt_m)
        if not ok:
            raise ScenarioError(text)

    def goto(self, north_m: float, east_m: float, alt_m: float) -> None:
        """GUIDED: fly to a local point (m from the EKF origin), ``alt_m`` above home."""
        v = self.vehicle
        ok, text = v.guided_goto(north_m, east_m, v.nav.home_alt_m + alt_m)
        if not ok:
            raise ScenarioError(text)

    def set_param(self, name: str, value: float) -> None:
        r = self.vehicle.params.set(name, value)
        if not r.ok:
            raise ScenarioError(f"{name} = {value:g} refused: {r.reason}")

    def upload(self, items: list[MissionItem], mission_type: int = MISSION) -> None:
        """Give the vehicle a mission, fence or rally list, checked as an upload is."""
        for it in items:
            why = check_item(it, mission_type)
            if why is not None:
                raise ScenarioError(why[1])
        whole = list_problem(items, mission_type)
        if whole is not None:
            raise ScenarioError(whole[1])
        v = self.vehicle
        if mission_type == MISSION:
            v.auto.load(items)
            return
        lists = self._lists
        lists[mission_type] = list(items)
        v.fence.load(lists.get(FENCE, []), lists.get(RALLY, []))

    def mission_start(self) -> None:
        """MAV_CMD_MISSION_START: AUTO, from the mission's start (armed)."""
        ok, text = self.vehicle.mission_start(0)
        if not ok:
            raise ScenarioError(text)

    def position(self) -> tuple[float, float, float]:
        """The vehicle's estimate: north, east (m from the EKF origin), altitude above home."""
        v = self.vehicle
        return v.pos.pn_m, v.pos.pe_m, v.est.alt_m - v.nav.home_alt_m

    def position_ready(self) -> bool:
        """A settled position estimate: the position modes can be entered and armed in."""
        return self.vehicle.pos.settled

    def mode(self) -> int:
        return self.vehicle.mode

    def close(self) -> None:
        """Release what the loop holds (processes, sockets); nothing in process."""

    def true_alt_m(self) -> float:
        return -self.sim.truth().z_m


def _reasons(v: Vehicle) -> str:
    return ", ".join(f.text for f in v.prearm_failures()) or "none"
