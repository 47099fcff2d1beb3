"""Failsafes for every loss, in process: the pure monitor (GCS, position, battery, RC bits on the
vehicle clock), what the vehicle does for each (ArduCopter's FS_GCS_ENABLE, BATT_FS_*_ACT,
FS_EKF_ACTION), and the timing of each over ≥ 10 trials on the sim clock (Vehicle +
Simulation closed loop, the sim's GPS and battery; the fault injected as the sim-control
commands do it)."""

from __future__ import annotations

import random
import statistics

from autopilot import nav_modes as nm
from autopilot.failsafe import Failsafe, FailsafeMonitor, failsafe_messages
from autopilot.modes import ALT_HOLD, STABILIZE
from autopilot.params import make_registry
from sim.scenarios.runner import ClosedLoop, ScenarioConfig
from sim.world import SimConfig

GCS = int(Failsafe.GCS)
GPS = int(Failsafe.GPS)
RC = int(Failsafe.RC)
CRT = int(Failsafe.BATTERY_CRITICAL)
LOW = int(Failsafe.BATTERY_LOW)
TRIALS = 10
TOLERANCE_S = 0.1  # the goal: median and worst within 0.1 s of the timeout


def _monitor(**params: float) -> FailsafeMonitor:
    reg = make_registry()
    assert not reg.set_many(params)
    fs = FailsafeMonitor()
    fs.configure(reg)
    return fs


def _update(fs: FailsafeMonitor, t_us: int, pos_ok: bool = True, volts: float = 16.0) -> int:
    return fs.update(t_us, True, t_us, True, volts, pos_ok)


# ---------------------------------------------------------------------------- the monitor
def test_gcs_loss_needs_a_heartbeat_first_and_counts_only_the_gcs_sysid() -> None:
    fs = _monitor(FS_GCS_ENABLE=1)
    assert not _update(fs, 60_000_000) & GCS  # never heard: no GCS to lose (ArduCopter)
    assert not fs.gcs_heartbeat(1, 0) and not fs.gcs_heartbeat(245, 0)  # a vehicle, MAVSDK
    assert fs.gcs_heartbeat(255, 1_000_000)
    assert not _update(fs, 6_000_000) & GCS  # 5 s exactly: not yet (strictly more)
    assert _update(fs, 6_000_001) & GCS
    fs.gcs_heartbeat(255, 6_100_000)
    assert not _update(fs, 6_100_000) & GCS  # cleared by the next heartbeat


def test_gcs_failsafe_off_by_default_and_sysid_and_timeout_are_parameters() -> None:
    fs = _monitor()
    fs.gcs_heartbeat(255, 0)
    assert not _update(fs, 100_000_000) & GCS  # FS_GCS_ENABLE 0, as ArduCopter
    fs = _monitor(FS_GCS_ENABLE=5, FS_GCS_TIMEOUT=2.0, SYSID_MYGCS=200)
    assert not fs.gcs_heartbeat(255, 0) and fs.gcs_heartbeat(200, 0)
    assert not _update(fs, 2_000_000) & GCS and _update(fs, 2_000_001) & GCS
    reg = make_registry()
    for name, bad in (("FS_GCS_ENABLE", 6), ("BATT_FS_CRT_ACT", 5), ("FS_EKF_ACTION", 0),
                      ("FS_GCS_TIMEOUT", 1.0), ("SYSID_MYGCS", 0)):  # fmt: skip
        assert not reg.set(name, bad).ok, name  # 5 = terminate: refused


def test_a_clock_that_goes_back_restarts_the_gcs_count() -> None:
    fs = _monitor(FS_GCS_ENABLE=1)
    fs.gcs_heartbeat(255, 50_000_000)
    assert not _update(fs, 1_000_000) & GCS  # a new sim's clock: not "lost" for 49 s either
    assert not _update(fs, 6_000_000) & GCS and _update(fs, 6_000_001) & GCS


def test_position_loss_only_after_a_usable_estimate() -> None:
    fs = _monitor()
    assert not _update(fs, 1, pos_ok=False) & GPS  # no GPS yet: nothing lost
    assert not _update(fs, 2, pos_ok=True) & GPS
    assert _update(fs, 3, pos_ok=False) & GPS
    assert not _update(fs, 4, pos_ok=True) & GPS


def test_the_texts_name_the_action_and_pair_with_cleared() -> None:
    assert failsafe_messages(0, GCS, True, {GCS: "RTL"}) == [(2, "Failsafe: GCS lost: RTL")]
    assert failsafe_messages(GCS, 0, True) == [(5, "Failsafe cleared: GCS")]
    assert failsafe_messages(0, GPS, True, {GPS: "ALT_HOLD"}) == [
        (2, "Failsafe: GPS lost: ALT_HOLD")
    ]
    assert failsafe_messages(GPS, 0, True) == [(5, "Failsafe cleared: GPS")]
    assert failsafe_messages(0, LOW, True, {LOW: ""}) == [(4, "Failsafe: battery low")]
    assert failsafe_messages(0, GCS, False) == []  # disarmed: not announced


# ---------------------------------------------------------------------------- closed loop
class Loop(ClosedLoop):
    """The closed loop with a GCS sending HEARTBEATs at 1 Hz of sim time while ``gcs_on``."""

    def __init__(self, **params: float) -> None:
        super().__init__(ScenarioConfig(params=dict(params)), SimConfig())
        self.record_every = 0
        self.gcs_on = False
        self.last_hb_us = -1

    def step(self) -> None:
        t = self.sim.time_us
        if self.gcs_on and t - self.last_hb_us >= 1_000_000:
            self.vehicle.failsafe.gcs_heartbeat(255, t)
            self.last_hb_us = t
        super().step()

    def fs(self) -> int:
        return self.vehicle.failsafe.active

    def texts(self) -> str:
        return "\n".join(self.events)


def _airborne(loop: Loop, mode: int = nm.LOITER, alt_m: float = 8.0) -> Loop:
    loop.run_until(loop.position_ready, 10.0, "a position")
    loop.set_mode(nm.GUIDED)
    loop.arm()
    loop.guided_takeoff(alt_m)
    loop.run_until(lambda: loop.true_alt_m() > alt_m - 0.2, 30.0, "take-off")
    loop.sticks(0.0, 0.0, 0.0, 0.5)  # mid-throttle: the climb-rate modes hold the height
    loop.set_mode(mode)
    return loop


def _judge(latencies_s: list[float], timeout_s: float) -> tuple[float, float]:
    """(median, worst) distance from the timeout, s; both within the goal."""
    errors = [abs(x - timeout_s) for x in latencies_s]
    median, worst = statistics.median(errors), max(errors)
    print(
        f"failsafe timing ({len(errors)} trials, {timeout_s:g} s timeout): median "
        f"{median * 1e3:.1f} ms, worst {worst * 1e3:.1f} ms from it"
    )
    assert len(latencies_s) >= TRIALS
    assert median <= TOLERANCE_S and worst <= TOLERANCE_S, latencies_s
    return median, worst


def test_gcs_loss_returns_home_on_time_and_stays_in_rtl_when_cleared() -> None:
    """FS_GCS_ENABLE 1: 10 trials in LOITER, the GCS silent from a random moment: RTL after
    FS_GCS_TIMEOUT (5 s) of vehicle time, measured from the last heartbeat; cleared when the
    heartbeats return, still in RTL until the pilot changes mode."""
    loop = _airborne(Loop(FS_GCS_ENABLE=1))
    rng = random.Random(12)
    latencies = []
    for _ in range(TRIALS):
        loop.gcs_on = True
        loop.run_for(rng.uniform(0.5, 2.5))
        loop.gcs_on = False
        loop.run_until(lambda: loop.fs() & GCS, 10.0, "GCS failsafe")
        latencies.append((loop.vehicle.t_us - loop.last_hb_us) * 1e-6)
        assert loop.mode() == nm.RTL
        loop.gcs_on = True
        loop.run_until(lambda: not loop.fs() & GCS, 2.0, "GCS back")
        loop.run_for(0.2)
        assert loop.mode() == nm.RTL  # ArduCopter: the failsafe's mode stays
        loop.set_mode(nm.LOITER)
    _judge(latencies, 5.0)
    text = loop.texts()
    assert text.count("Failsafe: GCS lost: RTL") == TRIALS
    assert text.count("Failsafe cleared: GCS") == TRIALS
    # FS_GCS_ENABLE 5: LAND; 2: RTL outside AUTO
    loop.set_param("FS_GCS_ENABLE", 5)
    loop.gcs_on = False
    loop.run_until(lambda: loop.mode() == nm.LAND, 6.0, "LAND")
    assert "Failsafe: GCS lost: LAND" in loop.texts()
    loop.run_until(lambda: not loop.armed(), 60.0, "landed")
    assert "Disarming motors: landed" in loop.texts()


def test_gcs_loss_on_the_ground_disarms_and_disarmed_does_nothing() -> None:
    loop = Loop(FS_GCS_ENABLE=2)
    loop.run_until(loop.position_ready, 10.0, "a position")
    loop.gcs_on = True
    loop.run_for(1.0)
    loop.gcs_on = False
    loop.run_for(6.0)
    assert loop.fs() & GCS and not loop.armed() and "GCS" not in loop.texts()  # disarmed
    loop.gcs_on = True
    loop.run_for(0.1)
    loop.set_mode(nm.GUIDED)
    loop.arm()
    loop.gcs_on = False
    loop.run_until(lambda: not loop.armed(), 7.0, "the disarm")
    assert "Failsafe: GCS lost: disarmed (landed)" in loop.texts()


def test_gcs_loss_in_auto_carries_on_with_2_and_returns_home_outside_it() -> None:
    from protocol import mission as pm
    from sim.gps import DEFAULT_HOME

    C = pm.mavlink
    lat, lon, amsl = DEFAULT_HOME
    loop = Loop(FS_GCS_ENABLE=2)
    loop.run_until(loop.position_ready, 10.0, "a position")
    loop.upload([pm.nav_item(0, C.MAV_CMD_NAV_WAYPOINT, lat, lon, amsl, frame=C.MAV_FRAME_GLOBAL),
                 pm.nav_item(1, C.MAV_CMD_NAV_TAKEOFF, lat, lon, 4.0),
                 pm.nav_item(2, C.MAV_CMD_NAV_LOITER_UNLIM, lat, lon, 4.0)])  # fmt: skip
    loop.gcs_on = True
    loop.set_mode(nm.GUIDED)
    loop.arm()
    loop.mission_start()
    loop.run_until(lambda: loop.true_alt_m() > 3.5, 20.0, "the mission's take-off")
    loop.gcs_on = False
    loop.run_until(lambda: loop.fs() & GCS, 7.0, "GCS failsafe")
    loop.run_for(0.5)
    assert loop.mode() == nm.AUTO and "Failsafe: GCS lost: AUTO continues" in loop.texts()
    loop.set_param("FS_RC_ENABLE", 2)  # the same for RC loss
    loop.pilot.present = False
    loop.run_for(0.5)
    assert loop.mode() == nm.AUTO and "Failsafe: RC lost: AUTO continues" in loop.texts()
    loop.pilot.present = True
    loop.gcs_on = True
    loop.run_for(0.1)
    loop.set_mode(nm.LOITER)
    loop.gcs_on = False
    loop.run_until(lambda: loop.mode() == nm.RTL, 7.0, "RTL outside AUTO")


def test_rc_loss_actions_follow_fs_rc_enable() -> None:
    """ArduCopter's FS_THR_ENABLE values: 3 lands from LOITER; 1 returns home; and what the
    GCS's hand-back question says each will do."""
    from gcs.handback import failsafe_action

    loop = _airborne(Loop(FS_RC_ENABLE=3))
    loop.pilot.present = False  # the receiver and every override gone
    loop.run_until(lambda: loop.mode() == nm.LAND, 1.0, "LAND on RC loss")
    assert "Failsafe: RC lost: LAND" in loop.texts() and "LOITER: RC lost, switching to LAND" in (
        loop.texts()
    )
    loop.pilot.present = True
    loop.run_for(0.1)  # the RC back (cleared)
    loop.set_param("FS_RC_ENABLE", 1)
    loop.set_mode(nm.LOITER)
    loop.pilot.present = False
    loop.run_until(lambda: loop.mode() == nm.RTL, 1.0, "RTL on RC loss")
    assert "Failsafe: RC lost: RTL" in loop.texts()
    assert "LAND in the position modes" in failsafe_action({"FS_RC_ENABLE": 3.0})
    assert "AUTO carries on" in failsafe_action({"FS_RC_ENABLE": 2.0})
    assert "(RTL in the position modes)" in failsafe_action({"FS_RC_ENABLE": 1.0})
    assert not make_registry().set("FS_RC_ENABLE", 6).ok


def test_battery_failsafe_on_time_on_the_ground_and_its_actions_in_the_air() -> None:
    """A battery fault (the pack reads 4 V low, as CMD_SIM_BATTERY does): critical after
    BATT_FS_TIME (3 s) of vehicle time — 10 trials armed on the ground, each disarming
    (ArduCopter: a failsafe on the ground disarms). Then in the air: low with
    BATT_FS_LOW_ACT 2 returns home, critical (BATT_FS_CRT_ACT 1, the default) lands from RTL."""
    loop = Loop()
    loop.run_until(loop.position_ready, 10.0, "a position")
    sim, v = loop.sim, loop.vehicle
    rng = random.Random(3)
    latencies = []
    for _ in range(TRIALS):
        loop.set_mode(STABILIZE)
        loop.arm()
        loop.run_for(rng.uniform(0.0, 1.0))
        sim.battery_fault(4.0)
        loop.step()  # the next sample is the first to read low
        t_fault = sim.time_us
        loop.run_until(lambda: loop.fs() & CRT or not loop.armed(), 5.0, "critical")
        latencies.append((v.t_us - t_fault) * 1e-6)
        assert not loop.armed()
        sim.battery_fault(0.0)
        loop.run_for(0.2)
    _judge(latencies, 3.0)
    assert loop.texts().count("Failsafe: battery critical: disarmed (landed)") == TRIALS
    assert loop.texts().count("Failsafe: battery low\n") == TRIALS  # BATT_FS_LOW_ACT 0
    loop.set_param("BATT_FS_LOW_ACT", 2)
    _airborne(loop)
    volts = v._battery_v
    sim.battery_fault(volts - 13.6)  # between BATT_CRT_VOLT 13.2 and BATT_LOW_VOLT 14
    loop.run_until(lambda: loop.mode() == nm.RTL, 4.0, "RTL on battery low")
    assert loop.fs() & LOW and not loop.fs() & CRT
    assert "Failsafe: battery low: RTL" in loop.texts()
    sim.battery_fault(volts - 12.0)
    loop.run_until(lambda: loop.mode() == nm.LAND, 4.0, "LAND on battery critical")
    assert "Failsafe: battery critical: LAND" in loop.texts()
    loop.run_until(lambda: not loop.armed(), 60.0, "landing and disarm")


def test_gps_loss_on_time_to_alt_hold_and_back() -> None:
    """FS_EKF_ACTION 2: the sim's GPS cut in LOITER (as CMD_SIM_GPS does), 10 trials: ALT_HOLD
    EST_GPS_TIMEOUT (3 s) after the last fix the vehicle fused; cleared when fixes return, the
    vehicle stays in ALT_HOLD."""
    loop = _airborne(Loop(FS_EKF_ACTION=2))
    rng = random.Random(5)
    v = loop.vehicle
    latencies = []
    for _ in range(TRIALS):
        loop.run_for(rng.uniform(0.3, 1.0))
        loop.sim.gps.set_lost(True)
        loop.run_until(lambda: loop.fs() & GPS, 5.0, "GPS failsafe")
        latencies.append((v.t_us - v.pos.last_fused_us) * 1e-6)
        assert loop.mode() == ALT_HOLD
        loop.sim.gps.set_lost(False)
        loop.run_until(lambda: not loop.fs() & GPS, 2.0, "the position back")
        assert loop.mode() == ALT_HOLD
        loop.set_mode(nm.LOITER)
    _judge(latencies, 3.0)
    assert loop.texts().count("Failsafe: GPS lost: ALT_HOLD") == TRIALS
    assert loop.texts().count("Failsafe cleared: GPS") == TRIALS
    assert abs(loop.true_alt_m() - 8.0) < 1.0  # it held the height throughout


def test_gps_loss_outside_the_position_modes_acts_only_with_action_3() -> None:
    loop = Loop()
    loop.run_until(loop.position_ready, 10.0, "a position")
    loop.arm()  # STABILIZE, on the ground
    loop.sim.gps.set_lost(True)
    loop.run_until(lambda: loop.fs() & GPS, 5.0, "GPS failsafe")
    loop.run_for(0.1)
    assert loop.armed() and "Failsafe: GPS lost\n" in loop.texts() + "\n"  # announced only
    loop.vehicle.disarm()
    loop.sim.gps.set_lost(False)
    loop.set_param("FS_EKF_ACTION", 3)
    loop.run_until(loop.position_ready, 10.0, "a position")
    loop.arm()
    loop.sim.gps.set_lost(True)
    loop.run_until(lambda: not loop.armed(), 5.0, "the disarm")
    assert "Failsafe: GPS lost: disarmed (landed)" in loop.texts()


def test_rc_loss_on_time() -> None:
    """The receiver falls silent in ALT_HOLD, 10 trials: the failsafe FS_RC_TIMEOUT (3 s) of
    vehicle time after its last frame; cleared when it is back."""
    loop = _airborne(Loop(), mode=ALT_HOLD)
    rng = random.Random(7)
    p = loop.pilot
    latencies = []
    for _ in range(TRIALS):
        loop.run_for(rng.uniform(0.3, 1.0))
        loop.pilot_live = False
        loop.run_until(lambda: loop.fs() & RC, 5.0, "RC failsafe")
        latencies.append((loop.vehicle.t_us - p.time_us) * 1e-6)
        loop.pilot_live = True
        loop.run_until(lambda: not loop.fs() & RC, 1.0, "RC back")
    _judge(latencies, 3.0)
    assert loop.texts().count("Failsafe: RC lost: level and descend") == TRIALS
