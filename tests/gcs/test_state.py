"""The GCS's model of the link and the vehicles (pure: messages in, state out)."""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import all as m

from protocol.ground.state import GroundState, LinkHealth

T0 = 100.0


def _from(sysid: int, compid: int, msg: m.MAVLink_message, seq: int) -> m.MAVLink_message:
    mav = m.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    mav.seq = seq % 256
    return mav.decode(bytearray(msg.pack(mav)))


def _hb(autopilot: int = m.MAV_AUTOPILOT_ARDUPILOTMEGA, mav_type: int = m.MAV_TYPE_QUADROTOR,
        base: int = m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode: int = 0) -> m.MAVLink_message:  # fmt: skip
    return m.MAVLink_heartbeat_message(mav_type, autopilot, base, mode, m.MAV_STATE_STANDBY, 3)


def test_loss_from_sequence_gaps_per_sender() -> None:
    h = LinkHealth()
    for i, seq in enumerate((0, 1, 2, 5, 6)):  # 3 and 4 lost
        h.on_message(1, 1, seq, T0 + 0.01 * i)
    for i, seq in enumerate((10, 11, 12)):  # another sender, its own sequence
        h.on_message(1, 191, seq, T0 + 0.01 * i)
    assert h.lost == 2 and h.received == 8
    assert math.isclose(h.loss_pct, 100 * 2 / 10)
    h.on_message(1, 1, 6, T0 + 0.1)  # a duplicate / reordering: not loss
    assert h.lost == 2


def test_a_restarted_sender_is_not_loss() -> None:
    h = LinkHealth()
    for i in range(200):
        h.on_message(1, 1, i, T0 + 0.01 * i)
    h.on_message(1, 1, 0, T0 + 10.0)  # 8 s of silence, then it counts from 0 again
    assert h.lost == 0


def test_rate_over_the_window() -> None:
    h = LinkHealth()
    for i in range(100):
        h.on_message(1, 1, i, T0 + 0.02 * i)  # 50 Hz for 2 s
    assert 45 <= h.rate_hz(T0 + 2.0) <= 55
    assert h.rate_hz(T0 + 10.0) == 0.0


def test_vehicles_are_known_by_their_flight_controller_heartbeat() -> None:
    g = GroundState()
    assert g.on_message(_from(1, 1, m.MAVLink_attitude_message(0, 0, 0, 0, 0, 0, 0), 0), T0) is None
    gcs_hb = _hb(m.MAV_AUTOPILOT_INVALID, m.MAV_TYPE_GCS)
    assert g.on_message(_from(255, 190, gcs_hb, 0), T0) is None  # another GCS
    v = g.on_message(_from(1, 1, _hb(mode=2), 1), T0)
    assert v is not None and g.selected == 1 and v.mode_name == "ALT_HOLD"
    camera = _hb(m.MAV_AUTOPILOT_INVALID, m.MAV_TYPE_CAMERA)
    g.on_message(_from(1, 100, camera, 0), T0)  # a camera on the same system: not the vehicle
    assert v.mav_type == m.MAV_TYPE_QUADROTOR and v.compid == 1


def test_prearm_reasons_armed_and_in_air() -> None:
    g = GroundState()
    v = g.on_message(_from(1, 1, _hb(), 0), T0)
    assert v is not None and v.prearm_ok is None  # not reported yet
    prearm = m.MAV_SYS_STATUS_PREARM_CHECK
    gyro = m.MAV_SYS_STATUS_SENSOR_3D_GYRO
    st = m.MAVLink_sys_status_message(prearm | gyro, prearm | gyro, 0, 0, 16000, 100, 90,
                                      0, 0, 0, 0, 0, 0)  # fmt: skip
    g.on_message(_from(1, 1, st, 1), T0)
    assert v.prearm_ok is False and v.unhealthy_sensors() == gyro
    text = m.MAVLink_statustext_message(m.MAV_SEVERITY_CRITICAL, b"PreArm: Gyros not healthy", 0, 0)
    g.on_message(_from(1, 1, text, 2), T0)
    assert v.recent_prearm(T0 + 1.0) == ["PreArm: Gyros not healthy"]
    assert v.recent_prearm(T0 + 60.0) == []  # old reasons fade
    assert g.log[-1].text == "PreArm: Gyros not healthy" and g.log_count == 1
    assert not v.in_air
    armed = _hb(base=m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | m.MAV_MODE_FLAG_SAFETY_ARMED)
    g.on_message(_from(1, 1, armed, 3), T0)
    g.on_message(_from(1, 1, m.MAVLink_extended_sys_state_message(0, 2), 4), T0)
    assert v.armed and v.in_air
    g.on_message(_from(1, 1, m.MAVLink_extended_sys_state_message(0, 1), 5), T0)
    assert not v.in_air


def test_new_log_lines_past_the_kept_ones() -> None:
    g = GroundState()
    g.on_message(_from(1, 1, _hb(), 0), T0)
    for i in range(400):
        msg = m.MAVLink_statustext_message(6, f"line {i}".encode(), 0, 0)
        g.on_message(_from(1, 1, msg, i + 1), T0)
    lines, seen = g.new_log_lines(390)
    assert [x.text for x in lines] == [f"line {i}" for i in range(390, 400)] and seen == 400
    lines, _ = g.new_log_lines(0)  # more than are kept: the kept ones
    assert len(lines) == len(g.log) < 400


def test_what_the_map_needs() -> None:
    """Position and a track thinned to a metre, no position at 0/0, home, the item flown to,
    the item reached."""
    s = GroundState()
    s.on_message(_from(1, 1, _hb(), 0), T0)
    lat, lon = 473977420, 85455940
    for i, north_e7 in enumerate((0, 30, 60, 200, 400)):  # ≈ 0, 0.33, 0.67, 2.2, 4.5 m north
        gpi = m.MAVLink_global_position_int_message(1000 + i, lat + north_e7, lon, 0, 0, 0, 0,
                                                    0, 9000)  # fmt: skip
        s.on_message(_from(1, 1, gpi, i + 1), T0 + i)
    v = s.vehicle
    assert v is not None
    assert v.nav.position == (lat * 1e-7 + 400e-7, lon * 1e-7)
    assert len(v.nav.track) == 3  # 0, 2.2 and 4.5 m: the points under a metre apart skipped
    assert v.heading_deg == 90.0
    s.on_message(_from(1, 1, m.MAVLink_global_position_int_message(2000, 0, 0, 0, 0, 0, 0, 0,
                                                                   9000), 9), T0 + 9)  # fmt: skip
    assert v.nav.position is None and len(v.nav.track) == 3  # no fix: no position, track kept
    assert v.nav.home is None
    home = m.MAVLink_home_position_message(lat, lon, 488_000, 0, 0, 0, [1, 0, 0, 0], 0, 0, 0)
    s.on_message(_from(1, 1, home, 10), T0 + 10)
    assert v.nav.home == (lat * 1e-7, lon * 1e-7) and v.nav.home_alt_m == 488.0
    s.on_message(_from(1, 1, m.MAVLink_mission_current_message(3, 7), 11), T0 + 11)
    assert (v.nav.mission_seq, v.nav.mission_total) == (3, 7)
    s.on_message(_from(1, 1, m.MAVLink_mission_item_reached_message(2), 12), T0 + 12)
    assert (v.nav.reached_seq, v.nav.reached_s) == (2, T0 + 12)
    other = _from(2, 1, m.MAVLink_mission_current_message(5, 9), 13)  # not a known vehicle
    s.on_message(other, T0 + 13)
    assert v.nav.mission_seq == 3


def test_a_chunked_statustext_is_one_line_and_one_reason() -> None:
    """A text longer than 50 bytes comes in MAVLink 2 chunks (same id, chunk_seq 0, 1, …; the
    last shorter): one line, one reason, never cut at 50 characters."""
    from pymavlink.dialects.v20 import all as mall

    from protocol.ground.state import GroundState

    text = "PreArm: Sensors unhealthy or not calibrated (no valid samples)"
    data = text.encode()
    mav = mall.MAVLink(None, srcSystem=1, srcComponent=1)
    hb = mall.MAVLink_heartbeat_message(2, 3, 1, 0, 3, 3)
    chunks = [mall.MAVLink_statustext_message(2, data[i : i + 50], 7, n)
              for n, i in enumerate(range(0, len(data), 50))]  # fmt: skip
    full = mall.MAVLink_statustext_message(2, b"x" * 50, 8, 0)  # ends on a full chunk
    state = GroundState()
    for k, msg in enumerate([hb, *chunks, full, hb]):
        mav.seq = k
        state.on_message(
            mav.decode(bytearray(msg.pack(mav))), 10.0 + (1.0 if msg is hb and k else 0)
        )
    v = state.vehicle
    assert v is not None
    assert [line.text for line in v.status] == [text, "x" * 50]
    assert [line.text for line in state.log] == [text, "x" * 50]
    assert v.recent_prearm(10.5) == [text]
