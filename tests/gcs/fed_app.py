"""A GCS app fed by hand (no network, frozen clocks): for snapshots and screen tests."""

from __future__ import annotations

from pymavlink.dialects.v20 import all as m

from gcs.app import GcsApp
from protocol.ground.link import GcsLink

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
        m.MAVLink_gps_raw_int_message(
            123456000, 3, 473977420, 85455940, 490000, 80, 65535, 0, 65535, 12
        ),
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


# --- the map: a vehicle flying a mission inside a fence ------------------------------------
HOME_E7 = (473977420, 85455940)
M_PER_E7 = 0.011132  # metres per 1e-7 degree of latitude (longitude: × cos 47.4°)


def offset_e7(north_m: float, east_m: float) -> tuple[int, int]:
    """HOME_E7 moved ``north_m`` / ``east_m``."""
    return (HOME_E7[0] + round(north_m / M_PER_E7),
            HOME_E7[1] + round(east_m / (M_PER_E7 * 0.67697)))  # fmt: skip


def mission_items() -> tuple[list, list]:
    """(mission, fence): home, take-off, a 4-leg box, RTL; a square fence with a no-fly circle."""
    from protocol.mission import FENCE, MissionItem

    rel = m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT

    def it(seq: int, n: float, e: float, cmd: int = 16, mtype: int = 0, p1: float = 0.0,
           at: bool = True) -> MissionItem:  # fmt: skip
        x, y = offset_e7(n, e) if at else (0, 0)
        return MissionItem(seq, rel, cmd, 0, 1, p1, 0.0, 0.0, 0.0, x, y, 15.0, mtype)

    mission = [it(0, 0, 0), it(1, 0, 0, m.MAV_CMD_NAV_TAKEOFF, at=False), it(2, 60, 0),
               it(3, 60, 80), it(4, -30, 80), it(5, -30, -40),
               it(6, 0, 0, m.MAV_CMD_NAV_RETURN_TO_LAUNCH, at=False)]  # fmt: skip
    vertex = m.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
    fence = [it(k, n, e, vertex, FENCE, 4.0)
             for k, (n, e) in enumerate([(100, -70), (100, 130), (-70, 130), (-70, -70)])]  # fmt: skip
    fence.append(it(4, 20, 40, m.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, FENCE, 12.0))
    return mission, fence


def map_messages() -> list[m.MAVLink_message]:
    """The hovering vehicle (vehicle_messages) out on the mission: from home up to item 2, now
    on the leg to item 3 (MISSION_CURRENT 3), heading east; home where it armed."""
    msgs = vehicle_messages()
    msgs.append(m.MAVLink_home_position_message(*HOME_E7, 488_000, 0, 0, 0, [1, 0, 0, 0], 0, 0, 0))
    track = [(n, 0.0) for n in range(0, 61, 3)] + [(60.0, e) for e in range(3, 40, 3)]
    for i, (n, e) in enumerate(track):
        lat, lon = offset_e7(n, e)
        msgs.append(m.MAVLink_global_position_int_message(200_000 + 200 * i, lat, lon, 503_000,
                                                          15_000, 500, 0, 0, 9000))  # fmt: skip
    msgs.append(m.MAVLink_mission_current_message(3, 7))
    return msgs


def fed_map_app() -> GcsApp:
    from protocol.mission import FENCE, MISSION

    app = fed_app(map_messages())
    v = app.link.state.vehicle
    assert v is not None
    mission, fence = mission_items()
    v.nav.set_list(MISSION, mission, NOW_S)  # as the download on connect leaves them
    v.nav.set_list(FENCE, fence, NOW_S)
    return app
