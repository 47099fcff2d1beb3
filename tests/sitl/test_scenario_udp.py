"""``quadpilot scenario NAME --transport udp``: the flight-core scenarios flown through a real
autopilot process over MAVLink (this process is the simulator and the pilot) agree with the
in-process figures within noise, and every autopilot process started is stopped."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from dataclasses import replace

import pytest

from sim.scenarios.catalog import run
from sim.scenarios.runner import ScenarioConfig, ScenarioError, close_loops, open_loop
from tests.sitl.conftest import alive

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
UDP = ScenarioConfig(transport="udp")

# |udp − in-process| ≤ max(REL·|in-process|, ABS[unit]); the wire rounds sticks to 1 µs of RC
# (1/500 of a stick) and the vehicle sees float32 sensors: figures move a little, not more.
REL = 0.10
ABS = {"_pct": 0.5, "_s": 0.01, "_deg": 0.05, "_dps": 0.2, "_m": 0.005}


_flown: dict[str, dict[str, float]] = {}  # scenario → figures of its first UDP flight here


def udp_figures(name: str) -> dict[str, float]:
    """The figures of ``name`` flown over UDP with the defaults, flown once per module (a UDP
    flight is an autopilot process and seconds of lockstep)."""
    if name not in _flown:
        _flown[name] = run(name, UDP).figures
    return _flown[name]


def _close(name: str, a: float, b: float) -> bool:
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    tol = next((t for suffix, t in ABS.items() if name.endswith(suffix)), 1e-3)
    return abs(a - b) <= max(REL * abs(a), tol)


@pytest.mark.parametrize(
    "name",  # step-pitch is step-roll on the next RC channel (channel order: test_receiver.py)
    ["hover", "step-roll", "step-yaw", "rate-step", "push", "wind", "saturation", "design"],
)  # fmt: skip
def test_udp_figures_agree_with_in_process(name: str) -> None:
    inproc = run(name, ScenarioConfig()).figures
    udp = udp_figures(name)
    assert udp.keys() == inproc.keys()
    off = {k: (inproc[k], udp[k]) for k in inproc if not _close(k, inproc[k], udp[k])}
    assert not off, f"{name}: in-process vs udp differ: {off}"


def test_udp_battery_small_pack_lands_on_critical() -> None:
    """Battery critical is seen over MAVLink (BATTERY_STATUS charge state), the vehicle lands
    and disarms; the hover time matches in-process (a 450 mAh pack keeps it short: under a minute of hover)."""
    cfg = ScenarioConfig(battery_mah=450.0)
    inproc = run("battery", cfg).figures
    udp = run("battery", replace(cfg, transport="udp")).figures
    key = "hover_time_450mah_min"
    assert udp[key] > 0.5
    assert abs(udp[key] - inproc[key]) <= 0.02 * inproc[key] + 0.01, (inproc, udp)


def test_same_seed_same_figures_over_udp() -> None:
    a = udp_figures("push")  # flown by the agreement test above (or now, when run alone)
    b = run("push", UDP).figures  # flown again, by another autopilot process
    assert a == b


def test_params_reach_the_autopilot_process() -> None:
    """--param travels as PARAM_SET and is confirmed before the flight: a much softer roll
    gain shows in the figures over UDP exactly as in-process."""
    soft = {"ANG_RLL_P": 4.0}
    inproc = run("step-roll", ScenarioConfig(params=soft)).figures
    udp = run("step-roll", replace(UDP, params=soft)).figures
    base = run("step-roll", ScenarioConfig()).figures
    assert udp["step10_rise_time_s"] > 2 * base["step10_rise_time_s"]
    assert _close("step10_rise_time_s", inproc["step10_rise_time_s"], udp["step10_rise_time_s"])


def test_autopilot_process_stopped_even_when_the_scenario_fails() -> None:
    loop = open_loop(UDP)
    try:
        pid = loop._proc.pid  # type: ignore[attr-defined]
        assert alive(pid)
        with pytest.raises(ScenarioError, match="refused"):
            try:
                loop.set_mode(3)  # AUTO without a mission: refused, the vehicle says so
            finally:
                close_loops()
        assert not alive(pid)
    finally:
        close_loops()  # whatever failed above: no autopilot process left behind


def test_bad_param_refused_before_any_process() -> None:
    try:
        with pytest.raises(ScenarioError, match="RAT_RLL_P"):
            open_loop(replace(UDP, params={"RAT_RLL_P": math.nan}))
    finally:
        close_loops()


def test_cli_transport_udp_json() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "quadpilot.cli", "scenario", "push", "--transport", "udp", "--json"],
        capture_output=True, text=True, timeout=120, cwd=ROOT, check=False,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    doc = json.loads(out.stdout)
    assert doc["transport"] == "udp"
    assert 0.0 < doc["figures"]["recovery_time_s"] < 0.4


@pytest.mark.parametrize("name", ["goto", "takeoff-land"])
def test_udp_position_scenarios_meet_the_goals_and_agree(name: str) -> None:
    """Through the autopilot process, commanded as a script would (NAV_TAKEOFF,
    SET_POSITION_TARGET_LOCAL_NED, DO_SET_MODE; state polled every 0.1 s of sim time, so the
    commands land up to a poll later than in process): the same goals, figures within 0.1 m."""
    inproc = run(name, ScenarioConfig()).figures
    udp = run(name, UDP).figures
    assert udp.keys() == inproc.keys()
    for k, a in inproc.items():
        tol = 0.1 if k.endswith(("_m", "_mps")) else 0.5 if k.endswith("_s") else 1e-9
        assert abs(udp[k] - a) <= tol, (k, a, udp[k])
    if name == "goto":
        assert udp["cross_track_rms_m"] <= 0.3 and udp["arrival_overshoot_m"] <= 0.5, udp
    else:
        assert udp["alt_overshoot_m"] <= 0.3 and udp["touchdown_speed_mps"] <= 0.6, udp
        assert udp["disarmed"] == 1.0
