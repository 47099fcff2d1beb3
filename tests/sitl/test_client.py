"""protocol.client against a real vehicle: one ``quadpilot sitl --no-gcs --speedup max`` for the
module (sim + autopilot processes over loopback UDP), one client on its scripts port.

The tests run in file order on the one vehicle (on the ground between tests). Every wait is
bounded on the wall clock, generously: a loaded machine slows the lockstep clock, never the
flight; outcomes are judged on what the vehicle reports.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from protocol.client import (
    ClientTimeout,
    CommandError,
    ConnectTimeout,
    LinkLostError,
    MissionError,
    ParamError,
    ParamTimeout,
    Vehicle,
    connect,
)
from protocol.mission_files import read_mission_file
from sim.gps import DEFAULT_HOME
from tests.sitl.conftest import SITL_BASES, free_udp_port

_SIM, _GCS, API_BASE = SITL_BASES
EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
WALL_S = 120.0
M_PER_DEG = 6378137.0 * math.pi / 180.0


@pytest.fixture(scope="module")
def sitl(module_sitl):  # type: ignore[no-untyped-def]
    return module_sitl  # one vehicle for the module (tests/sitl/conftest.py)


@pytest.fixture(scope="module")
def vehicle(sitl) -> Vehicle:
    _proc, instance, _kids = sitl
    url = f"udpin:127.0.0.1:{API_BASE + 10 * instance}"
    with connect(url, sysid=1 + instance, timeout_s=30.0) as v:
        yield v


def _ne_m(t, lat_deg: float, lon_deg: float) -> tuple[float, float]:
    return ((lat_deg - t.home.lat_deg) * M_PER_DEG,
            (lon_deg - t.home.lon_deg) * M_PER_DEG * math.cos(math.radians(t.home.lat_deg)))  # fmt: skip


def _same(a, b) -> bool:
    """Items equal in what the vehicle keeps (NaN equal to NaN; seq, current aside)."""

    def key(it):  # type: ignore[no-untyped-def]
        ps = (it.param1, it.param2, it.param3, it.param4, it.z)
        return (it.frame, it.command, it.autocontinue, it.x, it.y, it.mission_type,
                tuple("nan" if math.isnan(p) else p for p in ps))  # fmt: skip

    return key(a) == key(b)


def test_connect_times_out_when_nothing_answers():
    with pytest.raises(ConnectTimeout, match=r"after 0\.5 s waiting for a heartbeat from a vehicle"):
        connect(f"udpin:127.0.0.1:{free_udp_port()}", timeout_s=0.5)


def test_wait_ready_reports_a_settled_vehicle(vehicle, sitl):
    t = vehicle.wait_ready(WALL_S)
    assert vehicle.sysid == 1 + sitl[1]
    assert t.mode == "STABILIZE" and not t.armed and t.on_ground
    assert t.gps_fix_type >= 3 and t.attitude_seen and t.has_position
    lat0, lon0, alt0 = DEFAULT_HOME
    n, e = _ne_m(t, lat0, lon0)  # the sim's GPS: noise and a slow walk, metres at most
    assert math.hypot(n, e) < 5.0 and abs(t.home.alt_amsl_m - alt0) < 5.0
    assert abs(t.alt_rel_m) < 1.0 and 14.0 < t.battery_v < 17.5 and t.heartbeat_age_s < 5.0


def test_params_get_set_and_refusals(vehicle):
    assert vehicle.param_get("WPNAV_SPEED") == 500.0
    assert vehicle.param_set("WPNAV_SPEED", 450.0) == 450.0
    assert vehicle.param_get("wpnav_speed") == 450.0
    assert vehicle.param_set("PSC_POSXY_P", 0.15) == 0.15  # float32 on the wire, 0.15 back
    with pytest.raises(ParamError) as e:  # out of range: the old value echoed, the reason sent
        vehicle.param_set("WPNAV_SPEED", 1e9)
    assert e.value.actual == 450.0 and "out of range" in e.value.reason
    with pytest.raises(ParamError) as e:
        vehicle.param_set("WPNAV_SPEED", math.nan)
    assert e.value.actual == 450.0 and "NaN" in e.value.reason
    with pytest.raises(ParamTimeout) as e:  # no echo at all; the vehicle says why
        vehicle.param_set("NO_SUCH_PARAM", 1.0, timeout_s=2.0)
    assert "unknown parameter" in e.value.reason and isinstance(e.value, TimeoutError)
    with pytest.raises(ParamTimeout):
        vehicle.param_get("NO_SUCH_PARAM", timeout_s=1.5)
    every = vehicle.param_fetch_all(timeout_s=WALL_S)
    assert len(every) > 50 and every["WPNAV_SPEED"] == 450.0 and every["PSC_POSXY_P"] == 0.15
    assert vehicle.param_set("WPNAV_SPEED", 500.0) == 500.0


def test_refusals_carry_the_vehicles_reason(vehicle):
    with pytest.raises(CommandError) as e:  # a mode this vehicle does not have
        vehicle.set_mode(7)
    assert e.value.result == mav.MAV_RESULT_DENIED and "refused: not available" in e.value.reason
    with pytest.raises(KeyError):
        vehicle.set_mode("WARP")
    assert vehicle.set_mode("LAND").mode == "LAND"
    with pytest.raises(CommandError) as e:  # LAND cannot be armed in
        vehicle.arm()
    assert e.value.result == mav.MAV_RESULT_FAILED and e.value.reason.startswith("PreArm:")
    assert "LAND" in e.value.reason
    with pytest.raises(CommandError) as e:  # a take-off outside GUIDED
        vehicle.takeoff(10)
    assert "not GUIDED" in e.value.reason
    with pytest.raises(CommandError) as e:  # MISSION_START needs an armed vehicle
        vehicle.start_mission()
    assert e.value.result == mav.MAV_RESULT_FAILED and "not armed" in e.value.reason
    assert vehicle.set_mode("STABILIZE").mode == "STABILIZE"


def test_arm_and_disarm(vehicle):
    assert vehicle.arm().armed  # on the sim's radio: sticks centred, throttle low
    assert not vehicle.disarm().armed  # (or the vehicle's own auto-disarm came first)
    assert any("Arming motors" in s for s in vehicle.telemetry().statustexts)


def test_mission_fence_rally_round_trip_and_clear(vehicle):
    plan = read_mission_file(EXAMPLES / "fence.plan")
    progress: list[tuple[int, int]] = []
    vehicle.upload_mission(plan.mission, progress=lambda done, n: progress.append((done, n)))
    assert progress[-1] == (8, 8) and len(progress) == 9
    vehicle.upload_fence(plan.fence)
    vehicle.upload_rally(plan.rally)
    got = vehicle.download_mission()
    assert len(got) == 8 and all(_same(a, b) for a, b in zip(got[1:], plan.mission[1:],
                                                               strict=True))  # fmt: skip
    # item 0 is the vehicle's home now: ask for HOME_POSITION (the last one streamed may be
    # older than a re-arm that moved home, other tests of the module arm)
    vehicle.command(mav.MAV_CMD_REQUEST_MESSAGE, (mav.MAVLINK_MSG_ID_HOME_POSITION,))
    vehicle.wait_until(lambda t: t.home is not None and abs(t.home.lat_deg - got[0].lat_deg) < 1e-6
                       and abs(t.home.lon_deg - got[0].lon_deg) < 1e-6, 10.0,
                       "HOME_POSITION at item 0's point")  # fmt: skip
    assert all(_same(a, b) for a, b in zip(vehicle.download_fence(), plan.fence, strict=True))
    assert all(_same(a, b) for a, b in zip(vehicle.download_rally(), plan.rally, strict=True))
    vehicle.wait_until(lambda t: t.mission_total == 8, 30.0, "MISSION_CURRENT total 8")
    vehicle.set_current(3)
    assert vehicle.telemetry().mission_seq == 3
    with pytest.raises(MissionError, match=r"set_current\(42\) not taken"):
        vehicle.set_current(42)
    vehicle.clear_fence()
    assert vehicle.download_fence() == [] and len(vehicle.download_rally()) == 1
    vehicle.clear_items(mav.MAV_MISSION_TYPE_ALL)
    assert vehicle.download_mission() == vehicle.download_rally() == []


def test_refused_upload_raises_with_its_result_and_keeps_the_old_list(vehicle):
    square = read_mission_file(EXAMPLES / "square.waypoints").mission
    vehicle.upload_mission(square)
    bad = [*square[:3], replace(square[3], command=mav.MAV_CMD_DO_SET_SERVO), *square[4:]]
    with pytest.raises(MissionError) as e:
        vehicle.upload_mission(bad)
    assert e.value.result == mav.MAV_MISSION_UNSUPPORTED and "MAV_MISSION_UNSUPPORTED" in str(e.value)
    got = vehicle.download_mission()
    assert len(got) == len(square) and all(_same(a, b) for a, b in zip(got[1:], square[1:],
                                                                       strict=True))  # fmt: skip


def test_guided_takeoff_goto_and_rtl(vehicle):
    vehicle.wait_ready(WALL_S)
    vehicle.set_mode("GUIDED")
    vehicle.arm()
    vehicle.takeoff(10.0)
    t = vehicle.wait_until(lambda t: t.alt_rel_m > 9.5, WALL_S, "10 m up")
    lat = t.home.lat_deg + 20.0 / M_PER_DEG
    vehicle.goto(lat, t.home.lon_deg, 12.0)

    def there(t) -> bool:  # type: ignore[no-untyped-def]
        n, e = _ne_m(t, t.lat_deg, t.lon_deg)
        return abs(n - 20.0) < 1.0 and abs(e) < 1.0 and abs(t.alt_rel_m - 12.0) < 1.0

    t = vehicle.wait_until(there, WALL_S, "20 m north at 12 m")
    assert t.in_air and t.mode == "GUIDED"
    assert vehicle.rtl().mode == "RTL"
    t = vehicle.wait_until(lambda t: not t.armed and t.on_ground, 2 * WALL_S, "landed, disarmed")
    n, e = _ne_m(t, t.lat_deg, t.lon_deg)
    assert math.hypot(n, e) < 1.5 and abs(t.alt_rel_m) < 0.5
    assert any("Disarming motors: landed" in s for s in t.statustexts)
    with pytest.raises(ClientTimeout, match="never"):
        vehicle.wait_until(lambda t: False, 0.2, "never")


def test_sim_faults_from_a_script(vehicle):
    """The failsafes' causes from the client: the pack reads 4 V low and back, the GPS lost
    (no fix) and back (disarmed: no failsafe action, only the readings)."""
    v0 = vehicle.wait_ready(timeout_s=WALL_S).battery_v  # the sim attached (alone: not yet)
    vehicle.sim_battery_fault(4.0)
    vehicle.wait_until(lambda t: abs(v0 - 4.0 - t.battery_v) < 0.3, 30.0, "the low reading")
    vehicle.sim_battery_fault(0.0)
    vehicle.wait_until(lambda t: abs(v0 - t.battery_v) < 0.3, 30.0, "the true reading")
    vehicle.sim_gps(True)
    vehicle.wait_until(lambda t: t.gps_fix_type < 3, 30.0, "no fix")
    vehicle.sim_gps(False)
    vehicle.wait_until(lambda t: t.gps_fix_type == 3, 30.0, "a fix again")
    vehicle.sim_radio(True)  # on (it is): accepted


def test_a_vehicle_that_stops_answering_is_link_lost(vehicle, sitl):
    """Last: the autopilot process is killed (by PID); the next wait says the link is lost."""
    import os
    import signal

    _proc, _instance, kids = sitl
    (ap,) = [k for k in kids if b"autopilot" in Path(f"/proc/{k}/cmdline").read_bytes()]
    vehicle.heartbeat_timeout_s = 1.0
    os.kill(ap, signal.SIGKILL)
    with pytest.raises(LinkLostError, match="after 1 s waiting for a heartbeat"):
        vehicle.wait_until(lambda t: False, WALL_S, "something")  # not the 120 s timeout
