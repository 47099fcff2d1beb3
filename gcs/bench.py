"""GCS speed figures for ``quadpilot bench`` (medians; the machine is shared and noisy).

* ``gcs_ingest_msgs_per_s`` — messages one core parses and applies to the state (pymavlink
  parse + :meth:`protocol.ground.state.GroundState.on_message`), a telemetry mix, in-process.
* ``gcs_key_to_command_ms`` — a key press (``A``) to its COMMAND_LONG arriving at the vehicle's
  socket while the vehicle floods the GCS at ``FLOOD_HZ`` messages/s (the UI stays responsive).
* ``gcs_refresh_hz_flooded`` — screen refreshes per second achieved during that flood (asked:
  10 Hz).
* ``gcs_cpu_pct`` — CPU of the GCS (one core = 100 %) at the default rates of our vehicle
  (76 messages/s, docs/architecture.md §3), headless, over ``CPU_WINDOW_S``.
* ``gcs_plot_fps`` — tuning screen plot redraws per second, flooded.
* ``gcs_stick_hz`` — stick messages (RC_CHANNELS_OVERRIDE) per second arriving at the vehicle
  while the sticks are active, flooded (asked: 25 Hz).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import select
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Mapping
from pathlib import Path

from pymavlink.dialects.v20 import all as m

FLOOD_HZ = 600.0
CPU_WINDOW_S = 5.0
DEFAULT_MIX_HZ = {  # our vehicle's default telemetry (docs/architecture.md §3), messages/s
    "ATTITUDE": 20, "ATTITUDE_TARGET": 20, "SERVO_OUTPUT_RAW": 10, "GLOBAL_POSITION_INT": 5,
    "LOCAL_POSITION_NED": 5, "RC_CHANNELS": 5, "VFR_HUD": 4, "SYS_STATUS": 2, "HEARTBEAT": 1,
    "BATTERY_STATUS": 1, "EXTENDED_SYS_STATE": 1, "GPS_RAW_INT": 2,
}  # fmt: skip


def _messages() -> dict[str, m.MAVLink_message]:
    base = m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    return {
        "HEARTBEAT": m.MAVLink_heartbeat_message(2, 3, base, 0, 3, 3),
        "ATTITUDE": m.MAVLink_attitude_message(1, 0.1, -0.05, 1.0, 0.01, 0.02, 0.0),
        "ATTITUDE_TARGET": m.MAVLink_attitude_target_message(1, 0, [1, 0, 0, 0], 0, 0, 0, 0.5),
        "SERVO_OUTPUT_RAW": m.MAVLink_servo_output_raw_message(
            1, 0, 1500, 1500, 1500, 1500, 0, 0, 0, 0
        ),
        "GLOBAL_POSITION_INT": m.MAVLink_global_position_int_message(
            1, 0, 0, 0, 2000, 0, 0, 0, 100
        ),
        "LOCAL_POSITION_NED": m.MAVLink_local_position_ned_message(1, 0, 0, -2, 0, 0, 0),
        "RC_CHANNELS": m.MAVLink_rc_channels_message(1, 8, *([1500] * 18), 255),
        "VFR_HUD": m.MAVLink_vfr_hud_message(0, 0, 90, 50, 2.0, 0.0),
        "SYS_STATUS": m.MAVLink_sys_status_message(1, 1, 1, 100, 16000, 500, 90, 0, 0, 0, 0, 0, 0),
        "BATTERY_STATUS": m.MAVLink_battery_status_message(
            0, 0, 1, 32767, [16000] + [65535] * 9, 500, -1, -1, 90
        ),
        "EXTENDED_SYS_STATE": m.MAVLink_extended_sys_state_message(0, 1),
        "GPS_RAW_INT": m.MAVLink_gps_raw_int_message(
            1, 3, 473977420, 85455940, 488000, 100, 100, 0, 65535, 10
        ),
    }


def _mix(rates_hz: Mapping[str, float]) -> list[bytes]:
    """One second of the mix, framed, interleaved."""
    mav = m.MAVLink(None, srcSystem=1, srcComponent=1)
    msgs = _messages()
    slots: list[tuple[float, str]] = []
    for name, hz in rates_hz.items():
        slots += [((i + 0.5) / hz, name) for i in range(int(hz))]
    return [bytes(msgs[name].pack(mav)) for _, name in sorted(slots)]


def ingest_msgs_per_s(n: int = 20000) -> float:
    from protocol.ground.state import GroundState

    frames = _mix(DEFAULT_MIX_HZ)
    parser = m.MAVLink(None)
    state = GroundState()
    t0 = time.perf_counter()
    for i in range(n):
        for msg in parser.parse_buffer(frames[i % len(frames)]) or ():
            state.on_message(msg, t0)
    return n / (time.perf_counter() - t0)


class FloodVehicle:
    """Sends ``rate_hz`` messages/s of the mix to ``port`` and notes when commands arrive."""

    def __init__(self, port: int, rate_hz: float) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.connect(("127.0.0.1", port))
        self.sock.setblocking(False)
        scale = rate_hz / sum(DEFAULT_MIX_HZ.values())
        self.frames = _mix({k: max(1.0, v * scale) for k, v in DEFAULT_MIX_HZ.items()})
        self.rate_hz = rate_hz
        self.commands: list[tuple[float, int]] = []  # (perf_counter, command)
        self.sticks: list[float] = []  # perf_counter of each stick message
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._parser = m.MAVLink(None)

    def start(self) -> FloodVehicle:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=3)
        self.sock.close()

    def _run(self) -> None:
        period = 1.0 / self.rate_hz
        nxt = time.perf_counter()
        i = 0
        while not self._stop.is_set():
            now = time.perf_counter()
            while nxt <= now:
                with contextlib.suppress(OSError):
                    self.sock.send(self.frames[i % len(self.frames)])
                i += 1
                nxt += period
            try:
                data = self.sock.recv(4096)
            except (BlockingIOError, ConnectionRefusedError):
                data = b""
            if data:
                for msg in self._parser.parse_buffer(data) or ():
                    kind = msg.get_type()
                    if kind == "COMMAND_LONG":
                        self.commands.append((time.perf_counter(), msg.command))
                    elif kind in ("RC_CHANNELS_OVERRIDE", "MANUAL_CONTROL"):
                        self.sticks.append(time.perf_counter())
                continue
            time.sleep(min(0.001, max(0.0, nxt - time.perf_counter())))


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


async def _cpu(app, window_s: float) -> float:  # type: ignore[no-untyped-def]
    async with app.run_test(size=(80, 24)) as pilot:
        t_end = time.perf_counter() + 10.0
        while app.link.state.vehicle is None and time.perf_counter() < t_end:
            await pilot.pause(0.05)
        c0, w0 = time.process_time(), time.perf_counter()
        await pilot.pause(window_s)
        return 100.0 * (time.process_time() - c0) / (time.perf_counter() - w0)


class ChildVehicle:
    """A :class:`FloodVehicle` in a process of its own (its CPU is not the GCS's), run for
    ``duration_s``; :meth:`heard` gives its (CLOCK_MONOTONIC time, command) arrivals and the
    times stick messages arrived."""

    def __init__(self, port: int, rate_hz: float, duration_s: float) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "gcs.bench", str(port), str(rate_hz), str(duration_s)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
        )  # fmt: skip

    def heard(self) -> tuple[list[tuple[float, int]], list[float]]:
        """Stop the flood now (closing its stdin) and read what it heard."""
        out, _ = self.proc.communicate(timeout=60)
        got = json.loads(out or "{}")
        return [tuple(x) for x in got.get("commands", [])], got.get("sticks", [])

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(timeout=10)


async def _flooded_child(
    app, presses: int, fps_window_s: float = 2.0
) -> tuple[list[float], float, float, tuple]:  # type: ignore[no-untyped-def]
    """Sticks active, then press A ``presses`` times (0.3 s apart) while flooded; (press
    times, refresh Hz, fps, the window the sticks were active in)."""
    from gcs.tuning_screen import TuningScreen

    pressed: list[float] = []
    async with app.run_test(size=(80, 24)) as pilot:
        t_end = time.perf_counter() + 10.0
        while app.link.state.vehicle is None and time.perf_counter() < t_end:
            await pilot.pause(0.05)
        calls = {"n": 0}
        screen = app.screen
        inner = screen.update_view

        def counted(*args: object) -> None:
            calls["n"] += 1
            inner(*args)

        screen.update_view = counted  # the app looks it up on every refresh
        await pilot.press("s")  # sticks active (at idle throttle)
        t0, n0 = time.perf_counter(), calls["n"]
        for _ in range(presses):
            pressed.append(time.perf_counter())
            app.simulate_key("A")  # as a terminal delivers it (a Pilot press then waits for an
            await pilot.pause(0.3)  # idle process, which a flooded GCS never is: 2 s a key)
        t_end = time.perf_counter()
        refresh_hz = (calls["n"] - n0) / (t_end - t0)
        app.push_screen(TuningScreen())
        await pilot.pause(0.5)
        screen = app.screen
        frames0 = getattr(screen, "plot_frames", 0)
        t1 = time.perf_counter()
        await pilot.pause(fps_window_s)
        fps = (getattr(screen, "plot_frames", 0) - frames0) / (time.perf_counter() - t1)
    return pressed, refresh_hz, fps, (t0, t_end)


def _latencies_ms(pressed: list[float], arrivals: list[tuple[float, int]]) -> list[float]:
    arms = sorted(t for t, cmd in arrivals if cmd == m.MAV_CMD_COMPONENT_ARM_DISARM)
    out = []
    for t in pressed:
        later = [a for a in arms if a >= t]
        if later and later[0] - t < 1.0:
            out.append((later[0] - t) * 1e3)
    return out


GOALS = {
    "gcs_cpu_pct": ("<=", 20.0),
    "gcs_plot_fps": (">=", 20.0),
    "gcs_refresh_hz_flooded": (">=", 9.0),
    "gcs_stick_hz": (">=", 24.0),
}


def gcs_figures(quick: bool = False) -> dict[str, float]:
    """The figures above (``quick``: fewer key presses, shorter CPU window)."""
    from gcs.app import build_app

    window_s = 1.0 if quick else CPU_WINDOW_S
    figures: dict[str, float] = {
        "gcs_ingest_msgs_per_s": ingest_msgs_per_s(5000 if quick else 20000)
    }
    with tempfile.TemporaryDirectory() as tmp:
        port = _free_port()
        app = build_app(f"udpin:127.0.0.1:{port}", Path(tmp))
        child = ChildVehicle(port, FLOOD_HZ, 90.0)  # ends when commands() closes its stdin
        try:
            pressed, refresh_hz, fps, (t0, t1) = asyncio.run(
                _flooded_child(app, 3 if quick else 9, 1.0 if quick else 2.0)
            )
            commands, sticks = child.heard()
            lat = _latencies_ms(pressed, commands)
        finally:
            child.kill()
        figures["gcs_key_to_command_ms"] = statistics.median(lat) if lat else math.nan
        figures["gcs_refresh_hz_flooded"] = refresh_hz
        figures["gcs_plot_fps"] = fps
        figures["gcs_stick_hz"] = sum(t0 <= t <= t1 for t in sticks) / (t1 - t0)
        port = _free_port()
        app = build_app(f"udpin:127.0.0.1:{port}", Path(tmp))
        child = ChildVehicle(port, sum(DEFAULT_MIX_HZ.values()), window_s + 4.0)
        try:
            figures["gcs_cpu_pct"] = asyncio.run(_cpu(app, window_s))
        finally:
            child.kill()
    return {k: round(v, 3) for k, v in figures.items()}


def _child_main(argv: list[str]) -> None:
    port, rate_hz, duration_s = int(argv[0]), float(argv[1]), float(argv[2])
    v = FloodVehicle(port, rate_hz).start()
    select.select([sys.stdin], [], [], duration_s)  # until the parent closes stdin, at most this
    v.stop()
    print(json.dumps({"commands": v.commands, "sticks": v.sticks}))


if __name__ == "__main__":
    _child_main(sys.argv[1:])
