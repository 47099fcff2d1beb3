"""The simulator's public API: :class:`Simulation` (pure, steppable in-process) and its config.

A Simulation is a function of its parts — :mod:`sim.airframe`, :mod:`sim.motors`,
:mod:`sim.battery`, :mod:`sim.environment`, :mod:`sim.sensors` — advanced by the compiled
kernel of :mod:`sim.dynamics`. No sockets, clocks or threads; its randomness comes from its own
``numpy.random.default_rng(seed)``, so equal seeds give equal streams, independently of any other
Simulation in the process.

``step(motor_cmd)`` holds the four normalized commands (M1..M4, ArduCopter order, each
``(pwm − 1100)/800`` in [0, 1]) for one control period, advances ``ceil(physics/control)`` RK4
substeps and returns the sensors sampled at the new time. The first construction in a process
compiles (or loads from numba's cache) the kernel.
"""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from protocol.attitude import quat_to_euler_rad
from protocol.hil import FIELDS_ALL, GpsFix, SensorFrame
from sim import battery as bat
from sim import dynamics as dyn
from sim import motors
from sim import sensors as sen
from sim.airframe import Airframe, f450
from sim.battery import BatterySpec
from sim.environment import Environment, gust_coefficients
from sim.gps import DEFAULT_HOME, GpsModel, GpsSpec
from sim.motors import MotorParams
from sim.sensors import NoiseStream, SensorBiases, SensorSpec, draw_biases

_step = dyn.step_kernel
_sample = dyn.sample_kernel
_CALLS_PER_BLOCK = 4096  # kernel calls per block of normals
_P, _V = dyn.S_POS, dyn.S_VEL


@dataclass
class SimConfig:
    """Simulation settings (units in the names)."""

    seed: int = 0
    battery_mah: float = 2200.0
    control_rate_hz: float = 400.0
    physics_rate_hz: float = 1000.0  # minimum; substeps per control period = ceil(physics/control)
    noise: bool = True  # sensor noise, bias and vibration
    motor_lag: bool = True
    motor_time_constant_s: float = 0.03
    wind_speed_mps: float = 0.0
    wind_from_deg: float = 0.0
    gust_mps: float = 0.0
    initial_position_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    initial_yaw_deg: float = 0.0
    gps: GpsSpec = field(default_factory=GpsSpec)
    gps_errors: bool = True  # False: the receiver reports the truth (``gps`` rate and lag kept)
    home: tuple[float, float, float] = DEFAULT_HOME  # lat deg, lon deg, alt m AMSL of NED 0


@dataclass(slots=True)
class TruthState:
    """Ground truth at ``time_us``: NED position/velocity, attitude, body rates, rotors, pack."""

    time_us: int
    x_m: float
    y_m: float
    z_m: float
    vn_mps: float
    ve_mps: float
    vd_mps: float
    qw: float
    qx: float
    qy: float
    qz: float
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    p_rps: float
    q_rps: float
    r_rps: float
    motor_rpm: tuple[float, float, float, float]
    on_ground: bool
    battery_voltage_v: float
    battery_current_a: float
    battery_remaining_pct: float
    battery_consumed_mah: float


def _check(cfg: SimConfig) -> None:
    for name in ("control_rate_hz", "physics_rate_hz", "battery_mah"):
        v = getattr(cfg, name)
        if not (math.isfinite(v) and v > 0.0):
            raise ValueError(f"SimConfig.{name} must be finite and > 0, got {v}")
    if cfg.motor_lag and not cfg.motor_time_constant_s > 0.0:
        raise ValueError("SimConfig.motor_time_constant_s must be > 0 when motor_lag is on")
    if len(cfg.initial_position_ned_m) != 3:
        raise ValueError("SimConfig.initial_position_ned_m needs 3 components")


class Simulation:
    """One simulated F450 with its environment and sensors."""

    def __init__(self, config: SimConfig | None = None) -> None:
        cfg = SimConfig() if config is None else config
        _check(cfg)
        dyn.warm_up()
        self.config = cfg
        self.airframe: Airframe = f450(cfg.battery_mah)
        self.substeps = max(1, math.ceil(cfg.physics_rate_hz / cfg.control_rate_hz - 1e-9))
        self.control_period_s = 1.0 / cfg.control_rate_hz
        self.physics_dt_s = self.control_period_s / self.substeps
        self._period_us = 1e6 / cfg.control_rate_hz
        self._steps = 0
        self.time_us = 0
        self._rng = np.random.default_rng(cfg.seed)
        spec = SensorSpec() if cfg.noise else SensorSpec().quiet()
        biases = draw_biases(self._rng, spec) if cfg.noise else SensorBiases()
        self.sensor_spec, self.sensor_biases = spec, biases
        self.environment = Environment(cfg.wind_speed_mps, cfg.wind_from_deg, cfg.gust_mps)
        self.motor_params = MotorParams(cfg.motor_time_constant_s, cfg.motor_lag)
        self.battery_spec = BatterySpec(cfg.battery_mah)
        x0, y0, z0 = (float(c) for c in cfg.initial_position_ned_m)
        z0 = min(z0, dyn.GROUND_Z_M)
        self._p = make_params(
            self.airframe, self.motor_params, self.battery_spec, spec, biases,
            self.environment, self.control_period_s, self.substeps, -z0,
        )  # fmt: skip
        self._s = dyn.initial_state(self._p, (x0, y0, z0), math.radians(cfg.initial_yaw_deg))
        if cfg.noise:  # random rotor phases for the vibration
            self._s[dyn.S_ANGLE : dyn.S_ANGLE + 4] = self._rng.uniform(0.0, 2 * math.pi, 4)
        n_noise = dyn.NOISE_PER_CALL * _CALLS_PER_BLOCK
        self._buf = dyn.make_buffer(self._s, self._p, n_noise)
        self._s, self._p, noise = dyn.split_buffer(self._buf)
        self._noise = NoiseStream(self._rng, dyn.NOISE_PER_CALL, _CALLS_PER_BLOCK, noise)
        self._calls_left = _CALLS_PER_BLOCK
        self._push_on = False  # pushes pending or active
        self._push_now: tuple = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        self.gps = GpsModel(cfg.gps if cfg.gps_errors else cfg.gps.perfect(), cfg.seed, cfg.home)
        self.gps_fix: GpsFix | None = None  # the fix that arrived with the last step, if any
        self.battery_drop_v = 0.0  # a battery fault: the pack reads this much low (battery_fault)
        self._calls_left -= 1
        self._last = _sample(self._buf)  # the sample at t = 0 (first call: JIT warm-up)

    def _refill(self) -> None:
        self._noise.refill()
        self._s[dyn.S_NOISE_OFF] = 0.0
        self._calls_left = _CALLS_PER_BLOCK

    # ---- the hot path ---------------------------------------------------------------------
    def step(self, motor_cmd: Sequence[float]) -> SensorFrame:
        """Hold ``motor_cmd`` (4 × [0, 1]) for one control period; return the new sensors."""
        try:
            c0, c1, c2, c3 = motor_cmd
        except (TypeError, ValueError):
            raise ValueError(f"motor_cmd needs 4 values (M1..M4), got {motor_cmd!r}") from None
        if self._calls_left == 0:
            self._refill()
        self._calls_left -= 1
        if self._push_on:
            self._update_push()
        try:
            vals = _step(self._buf, c0, c1, c2, c3)
        except TypeError:  # not numbers: count them as rejected (NaN)
            vals = _step(self._buf, *(_as_float(c) for c in (c0, c1, c2, c3)))
        self._last = vals
        self._steps += 1
        self.time_us = t = round(self._steps * self._period_us)
        gps = self.gps
        if gps.due(t):
            st = self._s
            self.gps_fix = gps.update(
                t, (float(st[_P]), float(st[_P + 1]), float(st[_P + 2])),
                (float(st[_V]), float(st[_V + 1]), float(st[_V + 2])),
            )  # fmt: skip
        elif self.gps_fix is not None:
            self.gps_fix = None
        frame = SensorFrame(t, *vals, FIELDS_ALL)
        if self.battery_drop_v:
            frame.battery_voltage_v = max(frame.battery_voltage_v - self.battery_drop_v, 0.0)
        return frame

    def sensors(self) -> SensorFrame:
        """The sensor sample at the current time (the one the last ``step`` returned)."""
        frame = SensorFrame(self.time_us, *self._last, FIELDS_ALL)
        if self.battery_drop_v:
            frame.battery_voltage_v = max(frame.battery_voltage_v - self.battery_drop_v, 0.0)
        return frame

    def battery_fault(self, drop_v: float) -> None:
        """From the next sample on, the pack's voltage reads ``drop_v`` low (0: no fault). A
        sensing fault (a failing cell as the monitor sees it): the motors keep the true
        voltage, so the flight is the same and only the vehicle's battery failsafe reacts; the
        truth keeps the true voltage too."""
        if not 0.0 <= drop_v <= 100.0:
            raise ValueError(f"battery drop {drop_v!r} V outside 0..100")
        self.battery_drop_v = float(drop_v)

    @property
    def rejected_commands(self) -> int:
        """Motor commands seen that were NaN, inf, not numbers or outside [0, 1]."""
        return int(self._s[dyn.S_REJECTED])

    @rejected_commands.setter
    def rejected_commands(self, value: int) -> None:
        self._s[dyn.S_REJECTED] = value

    # ---- disturbances -----------------------------------------------------------------------
    def push(
        self,
        force_ned_n: Sequence[float] = (0.0, 0.0, 0.0),
        torque_body_nm: Sequence[float] = (0.0, 0.0, 0.0),
        duration_s: float = 0.1,
    ) -> None:
        """Apply a force (NED, N) and torque (body FRD, N·m) from now for ``duration_s``."""
        self.environment.schedule_push(self.time_us, duration_s, force_ned_n, torque_body_nm)
        self._push_on = True

    def schedule_push(
        self,
        start_us: int,
        duration_s: float,
        force_ned_n: Sequence[float] = (0.0, 0.0, 0.0),
        torque_body_nm: Sequence[float] = (0.0, 0.0, 0.0),
    ) -> None:
        """Like :meth:`push`, starting at sim time ``start_us``."""
        self.environment.schedule_push(start_us, duration_s, force_ned_n, torque_body_nm)
        self._push_on = True

    def _update_push(self) -> None:
        env, t = self.environment, self.time_us
        now = env.push_at(t)
        if now != self._push_now:
            pack_push(self._p, *now)
            self._push_now = now
        env.prune(t)
        self._push_on = bool(env.pushes) or now != ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))

    def set_wind(self, speed_mps: float, from_deg: float, gust_mps: float) -> None:
        """Steady wind ``speed_mps`` blowing from ``from_deg`` (0 = north), gusts RMS ``gust_mps``."""
        self.environment.set_wind(speed_mps, from_deg, gust_mps)
        pack_wind(self._p, self.environment, self.control_period_s)

    # ---- ground truth -----------------------------------------------------------------------
    def truth(self) -> TruthState:
        s = self._s.tolist()
        qw, qx, qy, qz = s[dyn.S_QUAT : dyn.S_QUAT + 4]
        roll, pitch, yaw = quat_to_euler_rad((qw, qx, qy, qz))
        used_mah = s[dyn.S_USED_AH] * 1000.0
        cap = self.battery_spec.capacity_mah
        rpm = s[dyn.S_RPM : dyn.S_RPM + 4]
        return TruthState(
            self.time_us, *s[dyn.S_POS : dyn.S_POS + 3], *s[dyn.S_VEL : dyn.S_VEL + 3],
            qw, qx, qy, qz, roll, pitch, yaw, *s[dyn.S_RATE : dyn.S_RATE + 3],
            (rpm[0], rpm[1], rpm[2], rpm[3]), s[dyn.S_GROUND] > 0.5,
            s[dyn.S_VOLT], s[dyn.S_CURR], 100.0 * min(max(1.0 - used_mah / cap, 0.0), 1.0),
            used_mah,
        )  # fmt: skip


def _as_float(c: object) -> float:
    """Commands that are not numbers become NaN (and so count as rejected)."""
    try:
        return float(c)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return math.nan


def make_params(
    airframe: Airframe,
    motor: motors.MotorParams,
    pack: bat.BatterySpec,
    spec: sen.SensorSpec,
    biases: sen.SensorBiases,
    env: Environment,
    control_period_s: float,
    substeps: int,
    start_altitude_m: float,
) -> np.ndarray:
    """Pack every model constant into the kernel's parameter vector (layout ``dyn.P_*``)."""
    d, af = dyn, airframe
    p = np.zeros(d.P_N, dtype=np.float64)

    def put(i: int, *values: float) -> None:
        p[i : i + len(values)] = values

    dt = control_period_s / substeps
    put(d.P_MASS, af.mass_kg)
    put(d.P_G, d.GRAVITY_MPS2)
    put(d.P_JX, af.jx_kgm2)
    put(d.P_JY, af.jy_kgm2)
    put(d.P_JZ, af.jz_kgm2)
    put(d.P_JR, af.rotor_inertia_kgm2)
    put(d.P_MX, *(x for x, _ in af.motor_positions_m))
    put(d.P_MY, *(y for _, y in af.motor_positions_m))
    put(d.P_SPIN, *(-af.yaw_sign(i) for i in range(4)))  # rotor momentum z sign: CCW → −1 (up)
    put(d.P_CDH, af.drag_area_horizontal_m2)
    put(d.P_CDV, af.drag_area_vertical_m2)
    put(d.P_RHO, af.air_density_kgpm3)
    put(d.P_COP, af.cop_height_m)
    put(d.P_CRD, af.rotor_drag_nspm)
    put(d.P_DT, dt)
    put(d.P_SUBSTEPS, substeps)
    if motor.lag and motor.time_constant_s > 0.0:  # else all 0: rotors follow the command
        tau = motor.time_constant_s
        put(d.P_LAG_AF, math.exp(-dt / tau))
        put(d.P_LAG_AH, math.exp(-dt / 2 / tau))
        put(d.P_INV_TAU, 1 / tau)
    put(d.P_ETA, motor.shaft_efficiency)
    put(d.P_VREF, motor.reference_voltage_v)
    put(d.P_MAP_PWM, *motors.MAP_PWM_US)
    put(d.P_MAP_RPM, *motors.MAP_RPM)
    put(d.P_K_RPM, *motors.TABLE_RPM)
    put(d.P_K, *motors.TABLE_THRUST_COEFF_N_PER_RPM2)
    put(d.P_W, *motors.TABLE_POWER_W)
    put(d.P_CAP_AH, pack.capacity_mah / 1000.0)
    put(d.P_RINT, pack.internal_resistance_ohm)
    put(d.P_AVI_A, pack.avionics_current_a)
    put(d.P_CELLS, pack.cells)
    put(d.P_SOC, *bat.OCV_SOC)
    put(d.P_OCV, *bat.OCV_CELL_V)
    pack_wind(p, env, control_period_s)
    put(d.P_SIG_G, spec.gyro_noise_rps)
    put(d.P_SIG_A, spec.accel_noise_mps2)
    put(d.P_SIG_B, spec.baro_noise_m)
    put(d.P_SIG_M, spec.mag_noise_gauss)
    put(d.P_BIAS_G, *biases.gyro_rps)
    put(d.P_BIAS_A, *biases.accel_mps2)
    put(d.P_VIB_C, spec.vibration_coeff_mps2_per_rpm2)
    put(d.P_VIB_Z, spec.vibration_z_ratio)
    put(d.P_MAG, *sen.mag_field_ned_gauss(spec))
    put(d.P_ISA_P0, sen.SEA_LEVEL_PRESSURE_PA / 100.0)
    put(d.P_ISA_K, sen.ISA_K)
    put(d.P_ISA_E, sen.ISA_EXP)
    put(d.P_ISA_T0, sen.SEA_LEVEL_TEMPERATURE_C)
    put(d.P_ISA_L, sen.ISA_LAPSE_K_PER_M)
    put(d.P_H_START, start_altitude_m)
    put(d.P_GROUND_Z, d.GROUND_Z_M)
    put(d.P_REST_A, math.exp(-dt / d.GROUND_DAMPING_TIME_S))
    put(d.P_LEVEL_A, 1.0 - math.exp(-dt / d.GROUND_DAMPING_TIME_S))
    return p


def pack_wind(p: np.ndarray, env: Environment, control_period_s: float) -> None:
    """Copy the environment's steady wind and gust settings into ``p``."""
    p[dyn.P_WIND : dyn.P_WIND + 3] = env.wind_ned_mps
    a, b = gust_coefficients(control_period_s, env.gust_time_constant_s)
    p[dyn.P_GUST_SIG], p[dyn.P_GUST_A], p[dyn.P_GUST_B] = env.gust_mps, a, b


def pack_push(p: np.ndarray, force_ned_n: tuple, torque_body_nm: tuple) -> None:
    p[dyn.P_PUSH_F : dyn.P_PUSH_F + 3] = force_ned_n
    p[dyn.P_PUSH_T : dyn.P_PUSH_T + 3] = torque_body_nm


def hover_command(config: SimConfig | None = None) -> float:
    """Equal motor command (0..1) that hovers the full-pack vehicle of ``config`` (see
    :func:`sim.motors.hover_point`)."""
    cfg = SimConfig() if config is None else config
    return motors.hover_point(f450(cfg.battery_mah), BatterySpec(cfg.battery_mah))[0]


def axis_torque_per_us_nm(config: SimConfig | None = None) -> tuple[float, float, float]:
    """(roll, pitch, yaw) N·m per µs of mixer differential at hover (see
    :func:`sim.motors.axis_torque_per_us_nm`)."""
    cfg = SimConfig() if config is None else config
    return motors.axis_torque_per_us_nm(f450(cfg.battery_mah), BatterySpec(cfg.battery_mah))


def roll_torque_per_us_nm(config: SimConfig | None = None) -> float:
    """Roll torque, N·m, per µs of roll differential at hover."""
    return axis_torque_per_us_nm(config)[0]


def bench_physics(n: int = 20000) -> dict[str, float]:
    """Median µs per ``Simulation.step`` (400 Hz, 3 substeps, noise on) and per RK4 substep.

    The vehicle hovers open-loop in the air; its state is restored every 400 steps (outside the
    timed region) so every timed step runs the full in-flight RK4 path.
    """
    sim = Simulation(SimConfig(initial_position_ned_m=(0.0, 0.0, -50.0)))
    u = hover_command(sim.config)
    cmd = [u, u, u, u]
    step, clock = sim.step, time.perf_counter
    for _ in range(400):
        step(cmd)
    buf0 = sim._buf.copy()
    step_us = []
    for i in range(n):
        if i % 400 == 0:
            sim._buf[:] = buf0
        t0 = clock()
        step(cmd)
        step_us.append((clock() - t0) * 1e6)
    chunk = 300  # substeps per timed kernel call (0.25 s of flight)
    buf = buf0.copy()
    _, p, _ = dyn.split_buffer(buf)
    p[dyn.P_SUBSTEPS] = chunk
    sub_us = []
    for _ in range(max(5, n // 100)):
        buf[: dyn.S_N] = buf0[: dyn.S_N]
        t0 = clock()
        _step(buf, u, u, u, u)
        sub_us.append((clock() - t0) * 1e6 / chunk)
    return {
        "step_us": statistics.median(step_us),
        "substep_us": statistics.median(sub_us),
        "substeps_per_step": float(sim.substeps),
        "steps": float(n),
    }
