"""The simulated RC receiver over real sockets: ``python -m sim`` sends the pilot's transmitter as
``HIL_RC_INPUTS_RAW`` (the test playing the autopilot), and with the real autopilot any client
arms the vehicle without sending sticks; overrides take precedence; a cut radio is RC loss.

Every wait is bounded and counted on the vehicle's or the sim's clock; every process is killed
by PID in teardown (``procs``).
"""

from __future__ import annotations

import math
from pathlib import Path

from protocol.hil import CMD_SIM_RC
from protocol.link import mavutil
from tests.sitl.conftest import FakeAutopilot, Procs, free_udp_port, sim_command

ML = mavutil.mavlink
STARTUP_S = 30.0
WAIT_S = 15.0
KEEP = 65535


def _fly(procs: Procs, ap: FakeAutopilot, *flags: str, until=None):
    p = procs.start(sim_command(ap.port, "--speedup", "max", *flags), name="sim")
    ap.pump(until or (lambda: p.popen.poll() is not None), timeout=STARTUP_S)
    return p


def _rc(ap: FakeAutopilot) -> list:
    return ap.received.get("HIL_RC_INPUTS_RAW", [])


def test_transmitter_at_its_rate_on_sim_time(procs: Procs, autopilot: FakeAutopilot) -> None:
    p = _fly(procs, autopilot, "--duration", "1", "--rc-mode-slot", "3")
    assert p.wait(timeout=10) == 0, p.stderr()
    rc = _rc(autopilot)
    assert [m.time_usec for m in rc] == [k * 20_000 for k in range(51)]  # 50 Hz of sim time
    m = rc[0]
    chans = [getattr(m, f"chan{i}_raw") for i in range(1, 9)]
    assert chans == [1500, 1500, 1000, 1500, 1425, 1500, 1500, 1500] and m.rssi == 255


def test_no_transmitter_and_another_rate(procs: Procs, tmp_path: Path) -> None:
    none, fast = FakeAutopilot(), FakeAutopilot()
    try:
        p = _fly(procs, none, "--duration", "0.5", "--rc", "none")
        assert p.wait(timeout=10) == 0 and not _rc(none)
        p = _fly(procs, fast, "--duration", "0.5", "--rc-hz", "100")
        assert p.wait(timeout=10) == 0 and len(_rc(fast)) == 51  # t = 0 .. 0.5 s
    finally:
        none.close()
        fast.close()


def test_the_sim_command_moves_sticks_and_cuts_the_radio(procs, autopilot) -> None:
    ap = autopilot
    sent = {"done": False}

    def answer(m) -> bool:
        if m.time_usec == 200_000 and not sent["done"]:  # applied before the next step
            sent["done"] = True
            for params in ([0, 0, 1300, 0, 1815, 0], [0, 0, 5000, 0, 0, 0],  # bad: DENIED
                           [math.nan] * 5 + [2.0], [0, 0, 0, 0, 0, 1]):  # fmt: skip
                ap.send(ap.link.mav.command_long_encode(1, 1, CMD_SIM_RC, 0, *params, 0))
        return True

    ap.answer = answer
    p = _fly(procs, ap, "--duration", "0.6")
    assert p.wait(timeout=10) == 0, p.stderr()
    acks = [(a.command, a.result) for a in ap.received["COMMAND_ACK"]]
    assert acks == [(CMD_SIM_RC, 0), (CMD_SIM_RC, 2), (CMD_SIM_RC, 2), (CMD_SIM_RC, 0)]
    rc = _rc(ap)
    assert [m.time_usec for m in rc] == [k * 20_000 for k in range(11)]  # silent after 0.2 s
    assert (rc[-1].chan3_raw, rc[-1].chan5_raw) == (1000, 1165)  # sent before the command


# ---------------------------------------------------------------------------- with the vehicle
class Ground:
    """A pymavlink GCS on a udpin socket: the autopilot's ``--out`` peer."""

    def __init__(self) -> None:
        self.conn = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=255,
                                               source_component=190, dialect="ardupilotmega")  # fmt: skip
        self.conn.mav.WIRE_PROTOCOL_VERSION = "2.0"
        self.port = self.conn.port.getsockname()[1]
        self.texts: list[str] = []

    def wait(self, pred, timeout: float, what: str):
        import time

        end = time.monotonic() + timeout
        while (left := end - time.monotonic()) > 0:
            m = self.conn.recv_match(blocking=True, timeout=min(left, 0.1))
            if m is None or m.get_srcSystem() != 1:
                continue
            if m.get_type() == "STATUSTEXT":
                self.texts.append(m.text)
            if pred(m):
                return m
        raise AssertionError(f"timed out ({timeout} s) waiting for {what}")

    def command(self, cmd: int, *params: float):
        p = [*params, *([0.0] * (7 - len(params)))]
        self.conn.mav.command_long_send(1, 1, cmd, 0, *p)
        return self.wait(lambda m: m.get_type() == "COMMAND_ACK" and m.command == cmd, 10,
                         f"ACK {cmd}")  # fmt: skip

    def rc_channels(self, pred, what: str):
        return self.wait(lambda m: m.get_type() == "RC_CHANNELS" and pred(m), WAIT_S, what)


def test_any_client_arms_without_sticks_overrides_win_a_cut_radio_is_rc_loss(
    procs: Procs, tmp_path: Path
) -> None:
    g = Ground()
    sim_port = free_udp_port()
    try:
        procs.start([*sim_command(sim_port)[:2], "autopilot.service", "--sim",
                     f"udpin:127.0.0.1:{sim_port}", "--out", f"udpout:127.0.0.1:{g.port}",
                     "--state-dir", str(tmp_path)], name="autopilot")  # fmt: skip
        procs.start(sim_command(sim_port, "--speedup", "1"), name="sim")
        g.wait(lambda m: m.get_type() == "HEARTBEAT", STARTUP_S, "a heartbeat")
        # the receiver alone: RC_CHANNELS reports it, and the vehicle arms on a bare command
        rc = g.rc_channels(lambda m: m.rssi == 255, "the receiver in RC_CHANNELS")
        assert (rc.chan1_raw, rc.chan2_raw, rc.chan3_raw, rc.chan4_raw) == (1500, 1500, 1000, 1500)
        assert rc.chan5_raw == 1165
        for _ in range(100):  # the estimator calibrates on the vehicle clock (~0.5 s of it)
            if g.command(400, 1).result == ML.MAV_RESULT_ACCEPTED:
                break
            g.rc_channels(lambda m: True, "time passing")
        att = g.wait(lambda m: m.get_type() == "ATTITUDE", WAIT_S, "ATTITUDE after the ACK")
        assert att.time_boot_ms < 3000  # armable within 3 s of the vehicle's start
        assert g.command(400, 0).result == ML.MAV_RESULT_ACCEPTED
        # an override takes its channel; releasing it gives it back to the receiver
        g.conn.mav.rc_channels_override_send(1, 1, KEEP, KEEP, 1200, KEEP, KEEP, KEEP, KEEP, KEEP)
        g.rc_channels(lambda m: m.chan3_raw == 1200 and m.chan1_raw == 1500, "the override")
        g.conn.mav.rc_channels_override_send(1, 1, KEEP, KEEP, 0, KEEP, KEEP, KEEP, KEEP, KEEP)
        g.rc_channels(lambda m: m.chan3_raw == 1000, "the receiver's throttle again")
        # the radio cut through the autopilot's relay: no pilot input, arming refused
        assert g.command(CMD_SIM_RC, 0, 0, 0, 0, 0, 1).result == ML.MAV_RESULT_ACCEPTED
        g.rc_channels(lambda m: m.rssi == 0 and m.chan3_raw == 0, "no input (FS_RC_TIMEOUT)")
        g.texts.clear()
        assert g.command(400, 1).result != ML.MAV_RESULT_ACCEPTED
        assert any("No pilot input" in t for t in g.texts), g.texts
        assert g.command(CMD_SIM_RC, 0, 0, 0, 0, 0, 0).result == ML.MAV_RESULT_ACCEPTED  # back on
        g.rc_channels(lambda m: m.rssi == 255 and m.chan3_raw == 1000, "the receiver back")
    finally:
        g.conn.close()
