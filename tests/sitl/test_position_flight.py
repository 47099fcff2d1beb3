"""Position flight end to end: ``quadpilot sitl --no-gcs --speedup max`` and a client that
speaks only standard MAVLink (pymavlink), as a mission script would — and MAVSDK-Python.

Every wait is bounded on the wall clock (generous: a loaded machine slows the lockstep clock, it
never changes the flight) and judged on what the vehicle reports.
"""

from __future__ import annotations

import math
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from protocol.hil import CMD_SIM_GPS, CMD_SIM_RC
from protocol.link import open_link
from tests.sitl import clients
from tests.sitl.clients import stop_mavsdk_server
from tests.sitl.conftest import SITL_BASES, free_tcp_port, launch_sitl

_SIM, _GCS, API_BASE = SITL_BASES
M_PER_DEG_LAT = 6378137.0 * math.pi / 180.0
WALL_S = 120.0


class Script:
    """A minimal pymavlink mission script (what a user writes), on the scripts port."""

    def __init__(self, instance: int) -> None:
        self.sysid = 1 + instance
        self.link = open_link(f"udpin:127.0.0.1:{API_BASE + 10 * instance}", 255, 190)
        self.last: dict[str, object] = {}
        self.texts: list[str] = []
        self.landed_states: set[int] = set()

    def close(self) -> None:
        self.link.close()

    def pump(self, timeout_s: float = 0.2) -> object | None:
        m = self.link.recv_match(blocking=True, timeout=timeout_s)
        if m is not None:
            self.last[m.get_type()] = m
            if m.get_type() == "EXTENDED_SYS_STATE":
                self.landed_states.add(m.landed_state)
            if m.get_type() == "STATUSTEXT":  # MAVLink 2 chunks (id, chunk_seq) joined
                if m.id and m.chunk_seq > 0 and self.texts:
                    self.texts[-1] += m.text
                else:
                    self.texts.append(m.text)
        return m

    def wait(self, cond, what: str, timeout_s: float = WALL_S) -> None:  # type: ignore[no-untyped-def]
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.pump()
            if cond():
                return
        raise AssertionError(f"timed out waiting for {what}; texts: {self.texts[-10:]}")

    def command(self, cmd: int, *p: float, retries: int = 1) -> int:
        params = list(p) + [0.0] * (7 - len(p))
        for _ in range(retries):
            self.link.mav.command_long_send(self.sysid, 1, cmd, 0, *params)
            deadline = time.monotonic() + 5.0
            while time.monotonic() < deadline:
                m = self.pump()
                if m is not None and m.get_type() == "COMMAND_ACK" and m.command == cmd:
                    if m.result == mav.MAV_RESULT_ACCEPTED:
                        return m.result
                    break
            self.pump(0.1)  # a retry interval, bounded in count
        return m.result if m is not None and m.get_type() == "COMMAND_ACK" else -1

    def wait_home(self) -> object:
        """HOME_POSITION: the vehicle has a settled position estimate (REQUEST_MESSAGE)."""
        deadline = time.monotonic() + WALL_S
        while "HOME_POSITION" not in self.last and time.monotonic() < deadline:
            self.link.mav.command_long_send(self.sysid, 1, mav.MAV_CMD_REQUEST_MESSAGE, 0, 242,
                                            0, 0, 0, 0, 0, 0)  # fmt: skip
            self.pump(0.2)
        assert "HOME_POSITION" in self.last, f"no home; texts: {self.texts[-10:]}"
        return self.last["HOME_POSITION"]

    def gpi(self) -> object:
        return self.last.get("GLOBAL_POSITION_INT")

    def armed(self) -> bool:
        hb = self.last.get("HEARTBEAT")
        return hb is not None and bool(hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)


def _ne_from(home: object, g: object) -> tuple[float, float]:
    dn = (g.lat - home.latitude) * 1e-7 * M_PER_DEG_LAT
    de = (g.lon - home.longitude) * 1e-7 * M_PER_DEG_LAT * math.cos(math.radians(g.lat * 1e-7))
    return dn, de


def test_pymavlink_script_takes_off_flies_out_returns_and_lands(tmp_path):
    """Arm in GUIDED (no sticks: the sim's radio), NAV_TAKEOFF to 10 m, a
    SET_POSITION_TARGET_GLOBAL_INT 30 m north, DO_CHANGE_SPEED, RTL: back at home, landed,
    disarmed — with STATUSTEXT for each step and refusals that say why."""
    with launch_sitl(tmp_path, "--speedup", "max") as (_proc, instance, _kids):
        s = Script(instance)
        try:
            s.wait(lambda: "HEARTBEAT" in s.last, "a heartbeat")
            # Before take-off: a refused take-off says why (STABILIZE is not GUIDED).
            assert s.command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10) == mav.MAV_RESULT_DENIED
            s.wait(lambda: any("not GUIDED" in t for t in s.texts), "the refusal's reason")
            home = s.wait_home()
            assert abs(home.latitude - 473977420) < 200 and home.altitude > 0
            assert s.command(mav.MAV_CMD_DO_SET_MODE, 1, 4, retries=20) == 0  # GUIDED
            assert s.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1, retries=40) == 0
            assert s.command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10) == 0
            s.wait(lambda: s.gpi() is not None and s.gpi().relative_alt > 9700, "10 m up")
            s.wait(lambda: s.last["EXTENDED_SYS_STATE"].landed_state == mav.MAV_LANDED_STATE_IN_AIR,
                   "IN_AIR once the take-off is done")  # fmt: skip
            assert s.command(mav.MAV_CMD_DO_CHANGE_SPEED, 1, 4, -1) == 0
            lat = home.latitude + round(30.0 / M_PER_DEG_LAT * 1e7)
            s.link.mav.set_position_target_global_int_send(
                0, s.sysid, 1, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 0b110111111000,
                lat, home.longitude, 10.0, 0, 0, 0, 0, 0, 0, 0, 0,
            )  # fmt: skip

            def out_there() -> bool:
                n, e = _ne_from(home, s.gpi())
                return abs(n - 30.0) < 1.0 and abs(e) < 1.0

            s.wait(out_there, "30 m north")
            lpn = s.last["LOCAL_POSITION_NED"]
            assert 28.0 < lpn.x - home.x < 32.0 and abs(lpn.z + 10.0) < 1.0
            # Bad targets: refused with the reason, the vehicle keeps holding where it is.
            s.link.mav.set_position_target_local_ned_send(
                0, s.sysid, 1, mav.MAV_FRAME_GLOBAL_TERRAIN_ALT, 0b110111111000,
                0, 0, -10, 0, 0, 0, 0, 0, 0, 0, 0,
            )  # fmt: skip
            s.link.mav.set_position_target_local_ned_send(
                0, s.sysid, 1, mav.MAV_FRAME_LOCAL_NED, 0b110111111000,
                math.nan, 0, -10, 0, 0, 0, 0, 0, 0, 0, 0,
            )  # fmt: skip
            s.wait(lambda: any("frame 10 not supported" in t for t in s.texts), "frame refusal")
            s.wait(lambda: any("position not finite" in t for t in s.texts), "NaN refusal")
            # The other position modes, in the air, each holding where it is. The sim's
            # transmitter goes to mid-throttle first (MAVProxy: `rc 3 1500`): in LOITER and
            # POSHOLD the throttle stick is a climb rate, and low means down (as ArduCopter).
            assert s.command(CMD_SIM_RC, 0, 0, 1500) == 0
            for mode in (5, 16, 17, 4):  # LOITER, POSHOLD, BRAKE, GUIDED
                assert s.command(mav.MAV_CMD_DO_SET_MODE, 1, mode) == 0, mode
                t0 = s.last["HEARTBEAT"]
                s.wait(lambda m=mode: s.last["HEARTBEAT"].custom_mode == m, f"mode {mode}")
                t_end = s.gpi().time_boot_ms + 3000
                s.wait(lambda e=t_end: s.gpi().time_boot_ms > e, "3 s of vehicle time")
                n, e = _ne_from(home, s.gpi())
                assert abs(n - 30.0) < 1.5 and abs(e) < 1.5 and s.gpi().relative_alt > 9000, mode
                del t0
            assert s.command(mav.MAV_CMD_NAV_RETURN_TO_LAUNCH) == 0
            s.wait(lambda: s.last["HEARTBEAT"].custom_mode == 6, "RTL in the heartbeat")
            s.wait(lambda: not s.armed(), "landed and disarmed", 2 * WALL_S)
            n, e = _ne_from(home, s.gpi())
            assert math.hypot(n, e) < 1.5, (n, e)
            assert abs(s.gpi().relative_alt) < 500
            assert any("Takeoff to 10.0 m" in t for t in s.texts)
            assert any("Disarming motors: landed" in t for t in s.texts)
            assert {mav.MAV_LANDED_STATE_TAKEOFF, mav.MAV_LANDED_STATE_IN_AIR,
                    mav.MAV_LANDED_STATE_LANDING, mav.MAV_LANDED_STATE_ON_GROUND} <= s.landed_states  # fmt: skip
        finally:
            s.close()


def test_gps_loss_in_loiter_falls_back_to_land_and_says_so(tmp_path):
    """LOITER at 5 m; the sim's GPS is cut (sim-control MAV_CMD_USER_4, relayed by the
    autopilot): the vehicle loses its position, switches to LAND (FS_EKF_ACTION 1: "Failsafe:
    GPS lost: LAND"), lands and disarms; LOITER is
    then refused with the reason. (Cut by command, not at a set sim time: at --speedup max a
    script cannot know how far the vehicle's clock has run.)"""
    with launch_sitl(tmp_path, "--speedup", "max") as (_p, instance, _k):
        s = Script(instance)
        try:
            s.wait(lambda: "HEARTBEAT" in s.last, "a heartbeat")
            s.wait_home()
            assert s.command(mav.MAV_CMD_DO_SET_MODE, 1, 4, retries=40) == 0
            assert s.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1, retries=40) == 0
            assert s.command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5) == 0
            assert s.command(CMD_SIM_RC, 0, 0, 1500) == 0  # mid-throttle: LOITER holds height
            s.wait(lambda: s.gpi() is not None and s.gpi().relative_alt > 4700, "5 m up")
            assert s.command(mav.MAV_CMD_DO_SET_MODE, 1, 5) == 0
            assert s.command(CMD_SIM_GPS, 1) == 0
            s.wait(lambda: s.last["HEARTBEAT"].custom_mode == 9, "the fallback to LAND")
            assert any("Failsafe: GPS lost: LAND" in t for t in s.texts)  # FS_EKF_ACTION 1
            s.wait(lambda: s.last["GPS_RAW_INT"].fix_type < 3, "GPS_RAW_INT without a fix")
            s.wait(lambda: not s.armed(), "landed and disarmed")
            assert s.command(mav.MAV_CMD_DO_SET_MODE, 1, 5) == mav.MAV_RESULT_DENIED
            s.wait(lambda: any("LOITER refused: no position estimate" in t for t in s.texts),
                   "the reason")  # fmt: skip
            assert s.command(CMD_SIM_GPS, 0) == 0  # back: a position again, LOITER possible
            s.wait(lambda: s.last["GPS_RAW_INT"].fix_type == 3, "a fix again")
            assert s.command(mav.MAV_CMD_DO_SET_MODE, 1, 5, retries=40) == 0
        finally:
            s.close()


async def _first(stream):  # type: ignore[no-untyped-def]
    async for item in stream:
        return item
    return None


def test_mavsdk_arms_takes_off_goes_to_holds_returns_lands(tmp_path):
    """MAVSDK-Python unmodified: arm, takeoff, goto_location, hold, return_to_launch; then a
    second flight: arm, takeoff, land. Its telemetry (position, in_air, landed_state,
    flight_mode, home) follows the flights."""
    mavsdk = pytest.importorskip("mavsdk_grpc", reason="mavsdk-grpc not installed (.ci/run does)")
    import asyncio

    with launch_sitl(tmp_path, "--speedup", "max") as (_proc, instance, _kids):
        drone = mavsdk.System(port=free_tcp_port())

        def until(stream, cond, timeout_s: float = WALL_S):  # type: ignore[no-untyped-def]
            return clients.until(stream, cond, timeout_s)

        async def arm_and_take_off(alt_m: float) -> None:
            await drone.action.set_takeoff_altitude(alt_m)
            await clients.arm_with_retries(drone, mavsdk.action.ActionError)
            await drone.action.takeoff()
            await until(drone.telemetry.position(), lambda p: p.relative_altitude_m > alt_m - 0.5)

        async def script() -> dict[str, object]:
            await drone.connect(system_address=f"udpin://127.0.0.1:{API_BASE + 10 * instance}")
            await until(drone.core.connection_state(), lambda s: s.is_connected)
            await until(drone.telemetry.health(), lambda h: h.is_global_position_ok)
            home = await _first(drone.telemetry.home())
            await arm_and_take_off(8.0)
            in_air = await _first(drone.telemetry.in_air())
            flying = await until(drone.telemetry.landed_state(), lambda st: str(st) == "IN_AIR")
            lat = home.latitude_deg + 20.0 / M_PER_DEG_LAT
            await drone.action.goto_location(lat, home.longitude_deg,
                                             home.absolute_altitude_m + 8.0, 0)  # fmt: skip
            await until(
                drone.telemetry.position(),
                lambda p: abs(p.latitude_deg - lat) * M_PER_DEG_LAT < 1.0,
            )
            await drone.action.hold()
            hold_mode = await until(drone.telemetry.flight_mode(), lambda m: str(m) == "HOLD", 30)
            await drone.action.return_to_launch()
            await until(drone.telemetry.flight_mode(), lambda m: str(m) == "RETURN_TO_LAUNCH", 30)
            await until(drone.telemetry.armed(), lambda a: not a, 2 * WALL_S)
            landed = await _first(drone.telemetry.landed_state())
            pos = await _first(drone.telemetry.position())
            await arm_and_take_off(5.0)
            await drone.action.land()
            await until(drone.telemetry.flight_mode(), lambda m: str(m) == "LAND", 30)
            await until(drone.telemetry.armed(), lambda a: not a, 2 * WALL_S)
            after_land = await _first(drone.telemetry.position())
            return {
                "in_air": in_air, "flying": str(flying), "hold": str(hold_mode),
                "landed": str(landed), "home_dist_m": math.hypot(
                    (pos.latitude_deg - home.latitude_deg) * M_PER_DEG_LAT,
                    (pos.longitude_deg - home.longitude_deg) * M_PER_DEG_LAT
                    * math.cos(math.radians(home.latitude_deg)),
                ), "after_land_alt_m": after_land.relative_altitude_m,
            }  # fmt: skip

        try:
            got = asyncio.run(asyncio.wait_for(script(), 4 * WALL_S))
        finally:
            stop_mavsdk_server(drone)
    assert got["in_air"] is True and got["flying"] == "IN_AIR" and got["hold"] == "HOLD", got
    assert got["landed"] == "ON_GROUND" and got["home_dist_m"] < 1.5, got
    assert abs(got["after_land_alt_m"]) < 0.5, got
