"""The GCS over a real serial line (pyserial): our autopilot on one pseudo-terminal, the GCS on
another, a byte bridge between the two masters playing the radio pair. The vehicle is seen,
its parameters download, and a command is answered."""

from __future__ import annotations

import contextlib
import os
import select
import sys
import threading
import tty
from pathlib import Path

from protocol.ground.link import GcsLink, mavlink
from protocol.ground.param_client import ParamClient
from tests.sitl.conftest import Procs, free_udp_port, wait_until


class PtyBridge:
    """Two pty pairs; what one slave's user writes, the other slave's user reads."""

    def __init__(self) -> None:
        self.a_master, a_slave = os.openpty()
        self.b_master, b_slave = os.openpty()
        for fd in (a_slave, b_slave):
            tty.setraw(fd)  # pyserial sets raw mode too; no echo before it has opened the port
        self.a_name, self.b_name = os.ttyname(a_slave), os.ttyname(b_slave)
        self._slaves = (a_slave, b_slave)  # kept open: a pty with no slave open reads EIO
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        peer = {self.a_master: self.b_master, self.b_master: self.a_master}
        while not self._stop.is_set():
            ready, _, _ = select.select(list(peer), [], [], 0.05)
            for fd in ready:
                try:
                    data = os.read(fd, 4096)
                    os.write(peer[fd], data)
                except OSError:  # nobody on that side (yet): the bytes are lost, as on a radio
                    continue

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=3)
        for fd in (self.a_master, self.b_master, *self._slaves):
            with contextlib.suppress(OSError):
                os.close(fd)


def test_gcs_over_a_serial_line(tmp_path: Path, procs: Procs) -> None:
    bridge = PtyBridge()
    try:
        link = GcsLink(url=f"{bridge.b_name},57600")
        client = ParamClient()
        link.listeners.append(
            lambda m, now: client.on_param_value(m.param_id, m.param_value, m.param_type,
                                                 m.param_count, m.param_index, now)
            if m.get_type() == "PARAM_VALUE" else None
        )  # fmt: skip
        try:
            procs.start([sys.executable, "-m", "autopilot.service", "--sim",
                         f"udpin:127.0.0.1:{free_udp_port()}", "--out", f"{bridge.a_name},57600",
                         "--state-dir", str(tmp_path)], "autopilot")  # fmt: skip
            link.start()
            wait_until(lambda: link.state.vehicle is not None, "the vehicle's heartbeat", 20.0)
            v = link.state.vehicle
            assert v.mav_type == mavlink.MAV_TYPE_QUADROTOR
            link.send(lambda mav: mav.param_request_list_send(v.sysid, v.compid))
            wait_until(lambda: client.complete, "the parameter download over serial", 20.0)
            assert len(client) > 50
            link.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                         label="version")  # fmt: skip
            wait_until(lambda: link.result_count > 0, "the command's ACK", 10.0)
            assert link.results[-1].ok and v.version_known
            assert link.state.link.loss_pct < 5.0
        finally:
            try:
                with contextlib.suppress(RuntimeError):  # a link thread never started
                    link.stop()
            finally:
                procs.kill_all()  # before the ptys go away under the service
    finally:
        bridge.close()
