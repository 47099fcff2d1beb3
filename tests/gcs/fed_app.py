"""A GCS app fed by hand (no network, frozen clocks): for snapshots and screen tests."""

from __future__ import annotations

from pymavlink.dialects.v20 import all as m

from gcs.app import GcsApp
from gcs.link import GcsLink

NOW_S = 1000.0
MAV = m.MAVLink(None, srcSystem=1, srcComponent=1)


class FrozenClock:
    def __init__(self, t_s: float = NOW_S) -> None:
        self.t_s = t_s

    def __call__(self) -> float:
        return self.t_s


def _msg(msg: m.MAVLink_message, seq: int) -> m.MAVLink_message:
    """Give a built message the header fields a received one has (source, sequence)."""
    MAV.seq = seq % 256
    return MAV.decode(bytearray(msg.pack(MAV)))


def vehicle_messages() -> list[m.MAVLink_message]:
    """One hovering quadpilot-like vehicle in ALT_HOLD, armed."""
    base = m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | m.MAV_MODE_FLAG_SAFETY_ARMED
    return [
        m.MAVLink_heartbeat_message(
            m.MAV_TYPE_QUADROTOR, m.MAV_AUTOPILOT_ARDUPILOTMEGA, base, 2, m.MAV_STATE_ACTIVE, 3
        ),
        m.MAVLink_attitude_message(123456, 0.21, -0.09, 1.2, 0.0, 0.0, 0.0),
        m.MAVLink_global_position_int_message(
            123456, 473977420, 85455940, 490000, 2000, 10, 0, -30, 6900
        ),
        m.MAVLink_vfr_hud_message(0.0, 0.4, 69, 47, 490.0, 0.3),
        m.MAVLink_sys_status_message(
            0x1220FC2F, 0x1220FC2F, 0x1220FC2F, 200, 15800, 1240, 82, 0, 0, 0, 0, 0, 0
        ),
        m.MAVLink_servo_output_raw_message(123456, 0, 1480, 1455, 1510, 1432, 0, 0, 0, 0),
        m.MAVLink_extended_sys_state_message(0, m.MAV_LANDED_STATE_IN_AIR),
        m.MAVLink_statustext_message(m.MAV_SEVERITY_INFO, b"Mode ALT_HOLD", 0, 0),
        m.MAVLink_statustext_message(m.MAV_SEVERITY_WARNING, b"Battery low: 14.0 V", 0, 0),
    ]


def fed_app(messages: list | None = None) -> GcsApp:
    clock = FrozenClock()
    link = GcsLink(url="udpin:0.0.0.0:14550", clock=clock)
    link._thread.start = lambda: None  # type: ignore[method-assign]  # no network here
    link.status = "listening"
    for i, msg in enumerate(messages if messages is not None else vehicle_messages()):
        link.state.on_message(_msg(msg, i), clock())
    app = GcsApp(link, "recording /tmp/logs/2026-12-13/2026-12-13_12-00-00.tlog")
    return app
