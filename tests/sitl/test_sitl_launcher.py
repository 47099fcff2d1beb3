"""``quadpilot sitl --no-gcs``: both processes with matching ports, armable fast, no orphans."""

from __future__ import annotations

import os
import signal
import time

import pytest

from protocol.link import open_link
from tests.sitl.clients import MAVPROXY, mavproxy, stop_mavsdk_server
from tests.sitl.conftest import SITL_BASES, alive, free_tcp_port, poll_until

SIM_BASE, GCS_BASE, API_BASE = SITL_BASES


def test_starts_both_armable_within_3_s_and_stops_everything(sitl):
    """Armable within 3 s of the vehicle's clock (which starts with the sim's first sample);
    how long that takes on the wall clock is a figure of ``quadpilot bench``
    (``armable_after_start_s``), not of this test."""
    proc, instance, kids = sitl
    link = open_link(f"udpin:127.0.0.1:{GCS_BASE + 10 * instance}", 255, 190)
    try:
        hb = link.recv_match(type="HEARTBEAT", blocking=True, timeout=30)
        assert hb is not None and hb.get_srcSystem() == 1 + instance
        armed = False
        deadline = time.monotonic() + 60
        while not armed and time.monotonic() < deadline:  # no sticks: the sim's radio
            link.mav.command_long_send(1 + instance, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
            ack = link.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.3)
            armed = ack is not None and ack.command == 400 and ack.result == 0
        assert armed, "never armable"
        att = link.recv_match(type="ATTITUDE", blocking=True, timeout=10)  # sent after the ACK
        assert att is not None and att.time_boot_ms < 3000, att  # ArduCopter SITL: ~23 s
    finally:
        link.close()
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=15) == 0
    assert poll_until(lambda: not any(alive(k) for k in kids), 10.0), "orphans left"


def test_children_die_with_a_killed_launcher(sitl):
    proc, _instance, kids = sitl
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=10)
    assert poll_until(lambda: not any(alive(k) for k in kids), 10.0), "orphans left"


def test_a_dying_child_stops_the_launcher(sitl):
    proc, _instance, kids = sitl
    os.kill(kids[-1], signal.SIGKILL)
    assert proc.wait(timeout=15) == 1  # it exits, reporting the failure
    assert poll_until(lambda: not any(alive(k) for k in kids), 10.0), "orphans left"


# --- MAVProxy (from PyPI) as a real ground station against `quadpilot sitl --no-gcs` -----------




@pytest.mark.skipif(not MAVPROXY.exists(), reason="MAVProxy not installed (.ci/run installs it)")
def test_mavproxy_drives_the_vehicle(sitl, tmp_path):
    _proc, instance, _kids = sitl
    with mavproxy(GCS_BASE + 10 * instance, tmp_path) as con:
        con.expect(rf"Detected vehicle {1 + instance}:1", 20)
        con.expect(r"STABILIZE>", 10)  # the mode name from our heartbeat, in the prompt
        con.expect(r"Received (\d+) parameters", 40)  # MAVProxy tries MAVFTP first, then the list
        count = int(con.seen[-1].split("Received")[1].split()[0])
        from autopilot.params import make_registry

        assert count == len(make_registry())
        for mode in ("ACRO", "ALT_HOLD", "STABILIZE"):
            con.send(f"mode {mode}")
            con.expect(r"DO_SET_MODE: ACCEPTED", 10)
            con.expect(rf"{mode}>|Mode {mode}", 10)
        for _ in range(10):  # no sticks sent: the sim's transmitter is the vehicle's radio
            con.send("arm throttle")
            if "ACCEPTED" in con.expect(r"COMPONENT_ARM_DISARM: (ACCEPTED|FAILED)", 15):
                break
        else:
            raise AssertionError("MAVProxy could not arm")
        con.expect(r"ARMED", 10)
        con.send("disarm")
        con.expect(r"DISARMED", 10)
        for _ in range(5):  # `param set` + `param fetch` round trip (MAVProxy may drop a
            con.send("param set RAT_RLL_P 2.5")  # set typed in the same instant as another)
            con.send("param fetch RAT_RLL_P")
            if "2.5" in con.expect(r"RAT_RLL_P = ", 15):
                break
        else:
            raise AssertionError("param set never took effect")
        con.send("param set RAT_RLL_P nan")  # refused: the old value comes back
        con.expect(r"RAT_RLL_P: NaN refused|RAT_RLL_P = 2\.5", 15)


async def _first(stream):  # type: ignore[no-untyped-def]
    """The first item of an async stream (MAVSDK's telemetry)."""
    async for item in stream:
        return item
    return None


def test_mavsdk_arms_without_sticks_and_reads_the_mode(sitl):
    """MAVSDK-Python (the gRPC API with its bundled mavsdk_server), unmodified, on the scripts
    port: arms with no stick input (the sim's transmitter is the vehicle's radio), reads the
    flight mode and the landed state, disarms. Its mavsdk_server is killed by PID at the end."""
    mavsdk = pytest.importorskip("mavsdk_grpc", reason="mavsdk-grpc not installed (.ci/run does)")
    import asyncio

    _proc, instance, _kids = sitl
    drone = mavsdk.System(port=free_tcp_port())

    async def script() -> dict[str, object]:
        await drone.connect(system_address=f"udpin://127.0.0.1:{API_BASE + 10 * instance}")
        async for state in drone.core.connection_state():
            if state.is_connected:
                break
        armed_after = None
        for attempt in range(60):  # the estimator calibrates first (~0.5 s of vehicle time)
            try:
                await drone.action.arm()
                armed_after = attempt
                break
            except mavsdk.action.ActionError:
                await asyncio.sleep(0.5)  # a retry interval, bounded in count
        mode = await _first(drone.telemetry.flight_mode())
        in_air = await _first(drone.telemetry.in_air())
        await drone.action.disarm()
        return {"armed_after": armed_after, "mode": str(mode), "in_air": in_air}

    try:
        got = asyncio.run(asyncio.wait_for(script(), 90))
    finally:
        stop_mavsdk_server(drone)  # started by connect(); stopped here whatever happened
    assert got["armed_after"] is not None, "MAVSDK could not arm"
    assert got["mode"] == "STABILIZED" and got["in_air"] is False
