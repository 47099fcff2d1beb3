"""Each failsafe over real processes on loopback: a real ``quadpilot autopilot`` process whose
GCS (this test, system 255) falls silent — timed on the sim clock with this process as the
lockstep sim (``UdpLoop``: a heartbeat sent before a sample is served before that sample, so
its arrival on the vehicle clock is known to the step) — and ``quadpilot sitl --no-gcs
--speedup max`` flown by a pymavlink script through GCS loss, a cut radio and a battery fault,
each caused by the documented sim-control commands relayed by the autopilot. (GPS loss over
the same processes: ``test_position_flight.py``.)

Every wait is bounded on the wall clock and judged on what the vehicle reports; every process
is killed by PID (``launch_sitl``, ``UdpLoop.close``).
"""

from __future__ import annotations

import time

from pymavlink.dialects.v20 import ardupilotmega as mav

from protocol.hil import CMD_SIM_BATTERY, CMD_SIM_RC
from sim.scenarios.runner import ScenarioConfig
from sim.scenarios.udp_loop import UdpLoop
from tests.sitl.conftest import FakeAutopilot, Procs, launch_sitl, sim_command
from tests.sitl.test_position_flight import Script

RTL, LAND, LOITER, GUIDED = 6, 9, 5, 4


class GcsLoop(UdpLoop):
    """The lockstep loop whose ground link is the vehicle's GCS: a HEARTBEAT every second of
    sim time while ``gcs_on``, sent just before a sample (so the vehicle stamps it with the
    previous sample's time, ``last_hb_us``)."""

    gcs_on = False
    last_hb_us = -1

    def step(self) -> None:
        t = self.sim.time_us
        if self.gcs_on and t - self.last_hb_us >= 1_000_000:
            self.ground.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0,
                                           mav.MAV_STATE_ACTIVE)  # fmt: skip
            self.last_hb_us = t - self._period_us  # the vehicle's clock when it is served
        super().step()


def _event_time_s(events: list[str], text: str, after_s: float) -> float:
    for e in events:
        t, _, what = e.strip().partition(" ")
        if what == text and float(t) > after_s:
            return float(t)
    raise AssertionError(f"no {text!r} after {after_s:.3f} s in {events[-8:]}")


def test_gcs_loss_over_a_real_autopilot_process_on_time() -> None:
    """FS_GCS_ENABLE 1, FS_GCS_TIMEOUT 2 s, in ALT_HOLD at 2 m: 2 trials, the GCS silent →
    RTL 2 s of vehicle time after its last heartbeat arrived (+ a step, and up to 2 more until
    its STATUSTEXT, sent after the step's answer, is read); heartbeats again → cleared, still
    RTL."""
    params = {"FS_GCS_ENABLE": 1.0, "FS_GCS_TIMEOUT": 2.0}
    loop = GcsLoop(ScenarioConfig(params=params, transport="udp"))
    try:
        loop.record_every = 0
        loop.run_until(loop.position_ready, 20.0, "a home")
        loop.arm()
        loop.takeoff(2.0, settle_s=0.5)
        latencies = []
        for trial in range(2):
            loop.gcs_on = True
            loop.run_for(1.2 + 0.3 * trial)
            loop.gcs_on = False
            last = loop.last_hb_us * 1e-6
            loop.run_until(lambda: loop.mode() == RTL, 4.0, "RTL")
            latencies.append(_event_time_s(loop.events, "Failsafe: GCS lost: RTL", last) - last)
            loop.gcs_on = True
            loop.run_for(0.3)
            assert loop.mode() == RTL
            _event_time_s(loop.events, "Failsafe cleared: GCS", last + 2.0)
            loop.set_mode(2)  # ALT_HOLD: the pilot takes it back
        print(f"GCS failsafe over UDP, s after the last heartbeat: {latencies}")
        # the step it fires in is 2.0025 s on; its text is read at most 2 steps later, stamped
        # to the ms (UdpLoop.events)
        assert all(2.0 < x <= 2.0105 for x in latencies), latencies
    finally:
        loop.close()


def _param(s: Script, name: str, value: float) -> None:
    s.link.mav.param_set_send(s.sysid, 1, name.encode(), value, mav.MAV_PARAM_TYPE_REAL32)
    s.wait(lambda: getattr(s.last.get("PARAM_VALUE"), "param_id", "") == name
           and s.last["PARAM_VALUE"].param_value == value, f"the {name} echo")  # fmt: skip


def test_gcs_loss_radio_cut_and_battery_fault_in_sitl() -> None:
    """A pymavlink script (system 255: the vehicle's GCS by SYSID_MYGCS) in LOITER at 3 m:
    FS_GCS_ENABLE 1 and one heartbeat, then silence → RTL, never before FS_GCS_TIMEOUT (2 s)
    of vehicle time; a heartbeat → cleared, still RTL. The radio cut (31012 p6 1) in LOITER → RTL, back →
    cleared. A battery fault (31014: the pack reads 4 V low) → critical → LAND → disarmed."""
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as tmp, launch_sitl(Path(tmp), "--speedup", "max") as (
        _p, instance, _k,
    ):  # fmt: skip
        s = Script(instance)
        try:
            s.wait(lambda: "HEARTBEAT" in s.last, "a heartbeat")
            short = (("RTL_ALT", 200), ("LAND_ALT_LOW", 100), ("LAND_SPEED", 200),
                     ("FS_GCS_TIMEOUT", 2), ("FS_RC_TIMEOUT", 1), ("BATT_FS_TIME", 1))  # fmt: skip
            for name, value in short:  # a short flight: no climb home, quick landing, timeouts
                _param(s, name, value)
            s.wait(lambda: any(t.startswith("Home set") for t in s.texts), "a home")
            assert s.command(mav.MAV_CMD_DO_SET_MODE, 1, GUIDED, retries=40) == 0
            assert s.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1, retries=40) == 0
            assert s.command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 3) == 0
            assert s.command(CMD_SIM_RC, 0, 0, 1500) == 0  # mid-throttle: LOITER holds height
            s.wait(lambda: s.gpi() is not None and s.gpi().relative_alt > 2700, "3 m up")
            assert s.command(mav.MAV_CMD_DO_SET_MODE, 1, LOITER) == 0

            _param(s, "FS_GCS_ENABLE", 1)
            before_ms = s.last["ATTITUDE"].time_boot_ms  # the heartbeat arrives later than this
            s.link.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 4)
            s.wait(lambda: "Failsafe: GCS lost: RTL" in s.texts, "the GCS failsafe")
            s.last.pop("ATTITUDE", None)
            s.wait(lambda: "ATTITUDE" in s.last, "the vehicle clock after it")
            after_ms = s.last["ATTITUDE"].time_boot_ms
            assert after_ms - before_ms >= 2000, (before_ms, after_ms)  # never early
            s.wait(lambda: s.last["HEARTBEAT"].custom_mode == RTL, "RTL")
            s.link.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 4)
            s.wait(lambda: "Failsafe cleared: GCS" in s.texts, "the GCS back")
            s.last.pop("HEARTBEAT")
            s.wait(lambda: "HEARTBEAT" in s.last, "a heartbeat after it")
            assert s.last["HEARTBEAT"].custom_mode == RTL  # stays; the pilot takes over:
            _param(s, "FS_GCS_ENABLE", 0)
            assert s.command(mav.MAV_CMD_DO_SET_MODE, 1, LOITER) == 0

            assert s.command(CMD_SIM_RC, 0, 0, 0, 0, 0, 1) == 0  # the radio off
            s.wait(lambda: "LOITER: RC lost, switching to RTL" in s.texts, "the RC failsafe")
            assert s.command(CMD_SIM_RC, 0, 0, 0, 0, 0, 0) == 0
            s.wait(lambda: "Failsafe cleared: RC lost" in s.texts, "the radio back")
            assert s.command(mav.MAV_CMD_DO_SET_MODE, 1, LOITER) == 0

            assert s.command(CMD_SIM_BATTERY, 4.0) == 0
            s.wait(lambda: "Failsafe: battery critical: LAND" in s.texts, "battery critical")
            assert "Failsafe: battery low" in s.texts
            s.wait(lambda: s.last["HEARTBEAT"].custom_mode == LAND, "LAND")
            s.wait(lambda: not s.armed(), "landed and disarmed")
            t0 = time.monotonic()
            s.wait(lambda: s.last.get("BATTERY_STATUS") is not None
                   and s.last["BATTERY_STATUS"].voltages[0] < 13200, "the low reading")  # fmt: skip
            assert time.monotonic() - t0 < 60
        finally:
            s.close()


def test_the_sim_battery_fault_command(procs: Procs, autopilot: FakeAutopilot) -> None:
    """``quadpilot sim`` with the test as its autopilot: CMD_SIM_BATTERY p1 4 makes the pack
    read 4 V low from the next step (BATTERY_STATUS); a drop outside 0..100 V or NaN is DENIED;
    0 ends the fault."""
    ap = autopilot
    sent: list[int] = []

    def answer(m) -> bool:  # type: ignore[no-untyped-def]
        for t_us, params in ((200_000, (4.0, 200.0, float("nan"))), (400_000, (0.0,))):
            if m.time_usec == t_us and t_us not in sent:
                sent.append(t_us)
                for p1 in params:
                    ap.send(ap.link.mav.command_long_encode(1, 1, CMD_SIM_BATTERY, 0, p1,
                                                            0, 0, 0, 0, 0, 0))  # fmt: skip
        return True

    ap.answer = answer
    p = procs.start(sim_command(ap.port, "--speedup", "max", "--duration", "0.6"), name="sim")
    ap.pump(lambda: p.popen.poll() is not None, timeout=30.0)
    assert p.wait(timeout=10) == 0, p.stderr()
    acks = [(a.command, a.result) for a in ap.received["COMMAND_ACK"]]
    assert acks == [(CMD_SIM_BATTERY, 0), (CMD_SIM_BATTERY, 2), (CMD_SIM_BATTERY, 2),
                    (CMD_SIM_BATTERY, 0)]  # fmt: skip
    v = [b.voltages[0] for b in ap.received["BATTERY_STATUS"]]  # 10 Hz: t = 0, 0.1 … 0.6 s
    assert len(v) == 7, v
    assert abs(v[2] - v[3] - 4000) < 50 and abs(v[3] - v[4]) < 50, v  # low from t = 0.3 s
    assert abs(v[5] - v[2]) < 50, v  # and back from 0.5 s
