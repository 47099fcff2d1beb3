"""``quadpilot bench``: speed figures as medians over repeated runs (not asserted by tests).

* ``vehicle_step_us``: one ``Vehicle.step`` in flight (ALT_HOLD hover, all loops active);
  ``vehicle_step_loiter_us``: the same in LOITER (position estimate, position controller and the
  attitude cascade; the GPS fixes of the flight fused where they came).
* ``physics_step_us``: one RK4 physics substep; ``sim_step_400hz_us``: one control period of
  the simulator (substeps + sensors).
* ``rtf_inprocess_400hz`` / ``rtf_inprocess_1khz``: simulated seconds per wall second of the
  whole closed loop in-process (vehicle + physics at ≥ 1 kHz).
* ``rtf_udp_pair_400hz`` / ``rtf_udp_pair_1khz`` (the bare sim–autopilot pair, no ground
  listener; what users run, through ``quadpilot sitl``, is ``rtf_udp_*`` of
  :mod:`quadpilot.bench_launcher`), the paced ``--speedup 1`` figures, ``param_download_ms``,
  ``command_ack_rtt_ms``: the SITL processes over loopback UDP (:mod:`sim.bench_sitl`).
* ``param_set_durable_ms`` (PARAM_SET → echo, the echo waiting for the fsync),
  ``param_journal_append_ms`` / ``param_atomic_write_ms`` (the durable write alone),
  ``param_burst_late_steps_pct`` (late steps of a paced run taking 100-set bursts) and, with
  ``sigkill_trials`` > 0, the ``sigkill_*`` counts: :mod:`sim.bench_durable`.
* ``unflooded_late_steps_pct`` / ``flood_late_steps_pct``, ``fuzz_frames_per_s_survived`` and
  the hover's worst height and tilt under them: a hover under a ground-link flood
  (:mod:`sim.bench_flood`; not in ``--quick``).
* ``core_compiled``: whether the flight core ran compiled (mypyc) or as pure Python
  (``QUADPILOT_PURE=1``); run both to compare.
"""

from __future__ import annotations

import statistics
import time

import autopilot
from autopilot.nav_modes import GUIDED, LOITER
from autopilot.types import PilotInput
from sim import bench_durable, bench_flood, bench_sitl
from sim.scenarios.runner import ClosedLoop, ScenarioConfig
from sim.world import bench_physics


def _hovering_loop(rate_hz: float) -> ClosedLoop:
    loop = ClosedLoop(ScenarioConfig(control_rate_hz=rate_hz))
    loop.record_every = 0
    loop.arm()
    loop.takeoff(2.0, settle_s=2.0)
    return loop


def _loitering_loop() -> ClosedLoop:
    loop = ClosedLoop(ScenarioConfig())
    loop.record_every = 0
    loop.run_until(loop.position_ready, 30.0, "a position")
    loop.set_mode(GUIDED)
    loop.arm()
    loop.guided_takeoff(5.0)
    loop.run_for(8.0)
    loop.set_mode(LOITER)
    loop.sticks(throttle=0.5)
    loop.run_for(2.0)
    return loop


def _vehicle_step_us(n: int, loiter: bool = False) -> float:
    loop = _loitering_loop() if loiter else _hovering_loop(400.0)
    frames = []
    for _ in range(n):
        frames.append((loop.frame, loop.sim.time_us, loop.sim.gps_fix))
        loop.step()
    vehicle = loop.vehicle
    pilot = PilotInput(throttle=0.5, present=True)
    step = vehicle.step
    feed = vehicle.feed_gps
    t0 = time.perf_counter()
    for frame, t_us, fix in frames:
        pilot.time_us = t_us
        step(frame, pilot, t_us)
        if fix is not None:
            feed(fix)
    return (time.perf_counter() - t0) / n * 1e6


def _rtf(rate_hz: float, sim_seconds: float) -> float:
    loop = _hovering_loop(rate_hz)
    n = round(sim_seconds * rate_hz)
    step = loop.step
    t0 = time.perf_counter()
    for _ in range(n):
        step()
    return sim_seconds / (time.perf_counter() - t0)


def run_bench(
    repeats: int = 7, quick: bool = False, sigkill_trials: int = 0
) -> dict[str, float | bool]:
    n = 2_000 if quick else 20_000
    sim_s = 1.0 if quick else 20.0
    repeats = max(1, repeats if not quick else 1)  # quick: a smoke test of every figure
    samples: dict[str, list[float]] = {
        "vehicle_step_us": [],
        "vehicle_step_loiter_us": [],
        "physics_step_us": [],
        "sim_step_400hz_us": [],
        "rtf_inprocess_400hz": [],
        "rtf_inprocess_1khz": [],
    }
    for _ in range(repeats):
        samples["vehicle_step_us"].append(_vehicle_step_us(n))
        samples["vehicle_step_loiter_us"].append(_vehicle_step_us(n, loiter=True))
        phys = bench_physics(n)
        samples["physics_step_us"].append(phys["substep_us"])
        samples["sim_step_400hz_us"].append(phys["step_us"])
        samples["rtf_inprocess_400hz"].append(_rtf(400.0, sim_s))
        samples["rtf_inprocess_1khz"].append(_rtf(1000.0, sim_s / 2))
    udp_400 = [bench_sitl.lockstep_rtf(400.0, sim_s / 2) for _ in range(min(repeats, 3))]
    udp_1k = [bench_sitl.lockstep_rtf(1000.0, sim_s / 4) for _ in range(min(repeats, 3))]
    samples["rtf_udp_pair_400hz"] = udp_400
    samples["rtf_udp_pair_1khz"] = udp_1k
    figures: dict[str, float | bool] = {
        k: round(statistics.median(v), 3) for k, v in samples.items()
    }
    figures.update(bench_sitl.paced_figures(0.5 if quick else 5.0, min(repeats, 3)))
    figures.update(bench_sitl.ground_figures(repeats=1 if quick else 5))
    figures.update(bench_durable.durable_write_ms(20 if quick else 200))
    figures.update(bench_durable.set_figures(1.2 if quick else 6.0, loop_repeats=1 if quick else 5))
    if sigkill_trials > 0:
        figures.update(bench_durable.sigkill_trials(sigkill_trials).figures())
    if not quick:  # minutes of real time; the suite flies a short one (tests/sitl/test_flood.py)
        figures.update(bench_flood.flood_figures(repeats=min(repeats, 3)))
    figures["repeats"] = repeats
    figures["core_compiled"] = autopilot.COMPILED
    return figures


GOALS = {
    "vehicle_step_us": ("<=", 8.0),
    "vehicle_step_loiter_us": ("<=", 10.0),
    "physics_step_us": ("<=", 15.0),
    "rtf_inprocess_400hz": (">=", 150.0),
    "rtf_paced_1x": (">=", 0.98),
    "param_download_ms": ("<=", 100.0),
    "command_ack_rtt_ms": ("<=", 2.0),
    "mission_100_up_down_ms": ("<=", 500.0),
    "sigkill_corrupt": ("<=", 0.0),
    "sigkill_acked_lost": ("<=", 0.0),
    "sigkill_temps_left": ("<=", 0.0),
    "flood_max_height_err_m": ("<=", bench_flood.HEIGHT_LIMIT_M),
    "flood_max_tilt_deg": ("<=", bench_flood.TILT_LIMIT_DEG),
    "fuzz_max_height_err_m": ("<=", bench_flood.HEIGHT_LIMIT_M),
    "fuzz_max_tilt_deg": ("<=", bench_flood.TILT_LIMIT_DEG),
}


def format_bench(figures: dict[str, float | bool]) -> str:
    core = "compiled (mypyc)" if figures["core_compiled"] else "pure Python"
    lines = [f"quadpilot bench (medians of {figures['repeats']:g} runs; flight core {core})"]
    for k, v in figures.items():
        if k in ("repeats", "core_compiled"):
            continue
        goal = GOALS.get(k)
        tail = f"   goal {goal[0]} {goal[1]:g}" if goal else ""
        lines.append(f"{k:<22} {v:>10.3f}{tail}")
    return "\n".join(lines)
