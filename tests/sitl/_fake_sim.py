"""A small lockstep sim driver for tests: a real :class:`sim.world.Simulation` speaking HIL over
UDP in a background thread.

Per step: send ``HIL_SENSOR`` (+ ``BATTERY_STATUS``, and ``HIL_GPS`` at 10 Hz), wait for the
``HIL_ACTUATOR_CONTROLS`` with the same ``time_usec`` (resending the sample after
``RESEND_S`` of silence, counted in ``resends``), step the physics on its controls. Lockstep,
as ``quadpilot sim`` runs: a slow machine slows the clock, never changes the flight. Paced to
``speedup`` × real time, never catching up in a burst. ``pause()`` stops it sending (the "sim
stopped" case), ``resume()`` goes on with the sample it was waiting on.
"""

from __future__ import annotations

import threading
import time

from pymavlink import mavutil

import protocol.link  # noqa: F401
from protocol.hil import CMD_SIM_PUSH, CMD_SIM_WIND, SIM_BATTERY_ID, sensor_frame_to_hil_sensor
from sim.world import SimConfig, Simulation

RESEND_S = 0.5  # as quadpilot sim's STALL_RESEND_S


class FakeSim:
    def __init__(self, port: int, speedup: float = 1.0, seed: int = 0) -> None:
        self.sim = Simulation(SimConfig(seed=seed))
        self.link = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{port}",
            source_system=1,
            source_component=200,
            dialect="ardupilotmega",
        )
        self.link.mav.WIRE_PROTOCOL_VERSION = "2.0"
        self.speedup = speedup
        self.cmd = [0.0, 0.0, 0.0, 0.0]
        self.armed_flag = False
        self.steps = 0
        self.resends = 0
        self.relayed: list[tuple[int, list[float]]] = []
        self.lock = threading.Lock()
        self._run = threading.Event()
        self._stop = threading.Event()
        self._run.set()
        self.thread = threading.Thread(target=self._loop, name="fake-sim", daemon=True)

    def start(self) -> FakeSim:
        self.thread.start()
        return self

    def pause(self) -> None:
        self._run.clear()

    def resume(self) -> None:
        self._run.set()

    def stop(self) -> None:
        self._stop.set()
        self._run.set()
        self.thread.join(timeout=5)
        self.link.close()

    def truth(self):
        with self.lock:
            return self.sim.truth()

    def _send_frame(self) -> int:
        mav = self.link.mav
        with self.lock:
            f = self.sim.sensors()
            tr = self.sim.truth()
        mav.send(
            mav.battery_status_encode(
                SIM_BATTERY_ID, 0, 1, 32767, [round(tr.battery_voltage_v * 1000)] + [65535] * 9,
                round(tr.battery_current_a * 100), -1, -1, round(tr.battery_remaining_pct),
            )
        )  # fmt: skip
        if self.steps % 40 == 0:
            lat = round((47.0 + tr.x_m / 111_320.0) * 1e7)
            lon = round((8.0 + tr.y_m / 75_900.0) * 1e7)
            mav.send(
                mav.hil_gps_encode(
                    f.time_us, 3, lat, lon, round((400.0 - tr.z_m) * 1000), 100, 100,
                    0, round(tr.vn_mps * 100), round(tr.ve_mps * 100), round(tr.vd_mps * 100),
                    65535, 10,
                )
            )  # fmt: skip
        mav.send(sensor_frame_to_hil_sensor(mav, f))
        return f.time_us

    def _loop(self) -> None:
        t0 = time.monotonic()
        sim_t0 = 0.0
        period_s = self.sim.control_period_s
        while not self._stop.is_set():
            if not self._run.is_set():
                self._run.wait(0.1)
                t0, sim_t0 = time.monotonic(), self.sim.time_us * 1e-6
                continue
            if not self._exchange():
                continue  # paused or stopped while waiting: the same sample goes out again
            with self.lock:
                self.sim.step(self.cmd)
            self.steps += 1
            ahead = (self.sim.time_us * 1e-6 - sim_t0) / self.speedup - (time.monotonic() - t0)
            if ahead > 0:
                time.sleep(ahead)  # pacing to the wall clock
            elif ahead < -period_s:  # behind: go on from here, no burst to catch up
                t0, sim_t0 = time.monotonic(), self.sim.time_us * 1e-6

    def _exchange(self) -> bool:
        """Send the current sample and wait for its answer (into :attr:`cmd`), resending it
        every ``RESEND_S`` of silence; False if paused or stopped first."""
        t_us = self._send_frame()
        quiet_since = time.monotonic()
        while self._run.is_set() and not self._stop.is_set():
            m = self.link.recv_match(blocking=True, timeout=0.01)
            if m is None:
                if time.monotonic() - quiet_since > RESEND_S:
                    self._send_frame()
                    self.resends += 1
                    quiet_since = time.monotonic()
                continue
            t = m.get_type()
            if t == "HIL_ACTUATOR_CONTROLS" and m.time_usec == t_us:
                self.cmd = [min(max(c, 0.0), 1.0) for c in m.controls[:4]]
                self.armed_flag = bool(m.mode & 128)
                return True
            if t == "COMMAND_LONG" and m.command in (CMD_SIM_PUSH, CMD_SIM_WIND):
                self.relayed.append((m.command, [m.param1, m.param2, m.param3]))
        return False
