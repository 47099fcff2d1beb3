"""``quadpilot sim``: the simulator process, the time master of the sim link (DESIGN.md §1, §3).

Lockstep over MAVLink 2 / UDP (default ``udpout:127.0.0.1:4560``, the autopilot binds it):

1. send ``HIL_SENSOR`` for sim time ``t`` (``HIL_GPS`` and ``BATTERY_STATUS`` too every 0.1 s of
   sim time), then ``HIL_STATE_QUATERNION`` — the ground truth at ``t`` (logs and tests only);
2. wait for ``HIL_ACTUATOR_CONTROLS`` with the lockstep flag and ``time_usec >= t``;
3. hold its ``controls[0..3]`` for one control period (:meth:`sim.world.Simulation.step`),
   ``t += period``; repeat.

``--speedup max`` never steps without an answer: before the first one the current sample is
resent every 0.1 s of wall time (the autopilot may start later), mid-run after 0.5 s of silence.
``--speedup N`` paces to the wall clock: step ``k`` is published at ``k·period/N`` after the first
answer and must be answered within ``period/N``; a late step holds the last command and is
counted (``late_steps``). Falling more than one period behind re-anchors the clock (no bursts).

Disturbances on demand: ``COMMAND_LONG`` 31010 (push) and 31011 (wind), see
:data:`protocol.hil.CMD_SIM_PUSH`, arrive on the sim link (the autopilot relays them from the
ground) and are applied before the next step and answered with ``COMMAND_ACK`` (``ACCEPTED``, or
``DENIED`` for NaN/out-of-range parameters). Everything else received is ignored and counted.

Sim identity on the link: ``--sysid`` (default 1, the vehicle's) and component
:data:`SIM_COMPONENT_ID` = 51. ``HIL_STATE_QUATERNION`` accelerations are the true specific force
in body FRD (``R^T·(Δv/Δt − g)`` over the last period) in mG, as an ideal accelerometer; airspeed
is the ground speed minus wind and gust. ``HIL_GPS`` is the true position (flat earth around
``--home``) — no GPS noise.

Speed: the per-step messages (``HIL_SENSOR``, ``HIL_STATE_QUATERNION``) are framed here with
``struct`` + fastcrc rather than pymavlink's ``encode().pack()`` (~2 µs vs ~11 µs), and a
datagram holding exactly one unsigned ``HIL_ACTUATOR_CONTROLS`` is decoded directly (~2 µs vs
~15 µs); everything else goes through pymavlink's parser. The UDP socket is read raw
(``recv`` + ``poll``), not through ``mavfile.recv_match``. Signing is not supported on the sim
link. Tests check both fast paths byte for byte against pymavlink. One message per datagram, as
the autopilot's own fast path expects (putting the truth in the sensor's datagram measured +20 %
on one core, but would push the autopilot onto pymavlink's parser). Measured lockstep RTF with
the raw test responder (``tests/sitl/conftest.py:fast_responder``) on this 2-vCPU VM: 400 Hz
~20x both pinned to one core, ~39x on two cores; 1 kHz ~8x one core, ~16x two cores. Here one
core is *slower*: the per-process cost of a context switch (cold caches) outweighs the loopback
round trip (15 µs one core vs 22 µs across cores).
"""

from __future__ import annotations

import argparse
import math
import os
import select
import signal
import socket
import struct
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, TextIO

from protocol import hil

SIM_COMPONENT_ID = 51
DEFAULT_URL = "udpout:127.0.0.1:4560"
DEFAULT_HOME = (47.397742, 8.545594, 488.0)  # lat deg, lon deg, alt m AMSL: a flat field
GPS_PERIOD_US = 100_000  # HIL_GPS and BATTERY_STATUS: 10 Hz of sim time
FIRST_RESEND_S = 0.1  # before the first answer: resend the sample every 0.1 s of wall time
STALL_RESEND_S = 0.5  # mid-run (lockstep max): resend after 0.5 s without an answer
EARTH_RADIUS_M = 6_378_137.0
GRAVITY_MPS2 = 9.80665
MAV_RESULT_ACCEPTED = 0
MAV_RESULT_DENIED = 2
UINT16_MAX = 65535
RECORD_HEADER = "time_us,x_m,y_m,z_m,qw,qx,qy,qz,p_rps,q_rps,r_rps,rpm1,rpm2,rpm3,rpm4"

_HDR = struct.Struct("<BBBBBBBHB")  # MAVLink 2: magic len incompat compat seq sys comp id16 id8
_CRC = struct.Struct("<H")

try:
    from fastcrc.crc16 import mcrf4xx as _crc16
except ImportError:  # pragma: no cover - fastcrc is a declared dependency

    def _crc16(data: bytes) -> int:
        from pymavlink.generator.mavcrc import x25crc_slow

        return x25crc_slow(data).crc


# ---- MAVLink 2 framing for the hot messages ------------------------------------------------
class Framer:
    """Frames one message type from its fields in *wire order* (``cls.ordered_fieldnames``,
    arrays flattened), byte for byte what pymavlink's ``pack`` gives (unsigned MAVLink 2).

    ``mav`` is the link's pymavlink ``MAVLink`` object: its ``seq``, ``srcSystem`` and
    ``srcComponent`` are used and ``seq`` is advanced, so frames interleave with pymavlink's own.
    """

    def __init__(self, mav: Any, msg_class: Any) -> None:
        self.mav = mav
        self._pack = msg_class.unpacker.pack
        self._extra = bytes([msg_class.crc_extra])
        self._id = msg_class.id

    def frame(self, *fields: Any) -> bytes:
        payload = self._pack(*fields).rstrip(b"\0") or b"\0"  # MAVLink 2 trims trailing zeros
        mav = self.mav
        seq = mav.seq
        mav.seq = (seq + 1) & 255
        i = self._id
        body = (
            _HDR.pack(
                0xFD, len(payload), 0, 0, seq, mav.srcSystem, mav.srcComponent, i & 0xFFFF, i >> 16
            )
            + payload
        )
        return body + _CRC.pack(_crc16(body[1:] + self._extra))


class ActuatorDecoder:
    """Decodes a datagram that is exactly one unsigned MAVLink 2 ``HIL_ACTUATOR_CONTROLS``.

    :meth:`decode` returns ``(time_usec, flags, c0, c1, c2, c3, mode)`` or ``None`` when the
    bytes are anything else (or fail the CRC); the caller then uses pymavlink's parser.
    """

    def __init__(self, msg_class: Any) -> None:
        self._struct = msg_class.unpacker
        self._size = msg_class.unpacker.size
        self._extra = bytes([msg_class.crc_extra])
        self._id = msg_class.id
        self._pads = [bytes(self._size - k) for k in range(self._size + 1)]

    def decode(self, data: bytes) -> tuple | None:
        n = len(data) - 12
        if (
            n < 1
            or n > self._size
            or data[0] != 0xFD
            or data[1] != n
            or data[2] != 0
            or data[7] != self._id
            or data[8] != 0
            or data[9] != 0
        ):
            return None
        if _crc16(data[1 : 10 + n] + self._extra) != _CRC.unpack_from(data, 10 + n)[0]:
            return None
        v = self._struct.unpack(data[10 : 10 + n] + self._pads[n])
        return (v[0], v[1], v[2], v[3], v[4], v[5], v[18])


# ---- transports --------------------------------------------------------------------------
class UdpTransport:
    """Raw datagrams on a pymavlink ``mavudp``'s socket.

    ``udpout`` (the default): the socket is connected to the destination (faster ``send``,
    only the peer's datagrams arrive). ``udpin``: replies go to the last sender; nothing is sent
    before one has been heard from.
    """

    def __init__(self, link: Any) -> None:
        self.sock: socket.socket = link.port
        self.sock.setblocking(False)
        self.server = bool(getattr(link, "udp_server", False))
        self.peer: tuple | None = None
        if not self.server:
            host, port = link.destination_addr
            self.peer = (socket.gethostbyname(host), int(port))
            self.sock.connect(self.peer)
        self._poll = select.poll()
        self._poll.register(self.sock.fileno(), select.POLLIN)
        self.send_errors = 0

    def send(self, data: bytes) -> None:
        try:
            if self.server:
                if self.peer is not None:
                    self.sock.sendto(data, self.peer)
            else:
                self.sock.send(data)
        except OSError:  # no one listening yet (ICMP refused) or buffer full: a lost datagram
            self.send_errors += 1

    def recv(self) -> bytes | None:
        try:
            if self.server:
                data, self.peer = self.sock.recvfrom(4096)
                return data
            return self.sock.recv(4096)
        except (BlockingIOError, InterruptedError, ConnectionRefusedError):
            return None

    def wait(self, timeout_s: float) -> bool:
        """Block until readable or ``timeout_s``; True if readable. Sub-millisecond precise."""
        if timeout_s <= 0.0:
            return False
        if timeout_s >= 0.02:  # poll is cheaper; its 1 ms granularity does not matter here
            return bool(self._poll.poll(timeout_s * 1000.0))
        return bool(select.select((self.sock,), (), (), timeout_s)[0])

    def close(self) -> None:
        self.sock.close()


class LinkTransport:
    """Any other pymavlink link (tcp, serial): bytes through the mavfile, select on its fd."""

    def __init__(self, link: Any) -> None:
        self.link = link
        self.send_errors = 0

    def send(self, data: bytes) -> None:
        try:
            self.link.write(data)
        except OSError:
            self.send_errors += 1

    def recv(self) -> bytes | None:
        try:
            data = self.link.recv(4096)
        except OSError:
            return None
        return bytes(data) if data else None

    def wait(self, timeout_s: float) -> bool:
        if timeout_s <= 0.0:
            return False
        fd = getattr(self.link, "fd", None)
        if fd is None:  # no selectable descriptor: short sleep, then try
            time.sleep(min(timeout_s, 0.001))
            return True
        return bool(select.select((fd,), (), (), timeout_s)[0])

    def close(self) -> None:
        self.link.close()


def transport_for(link: Any) -> UdpTransport | LinkTransport:
    from pymavlink import mavutil

    if isinstance(link, mavutil.mavudp):
        return UdpTransport(link)
    return LinkTransport(link)


# ---- the loop ------------------------------------------------------------------------------
@dataclass
class ServerStats:
    steps: int = 0
    late_steps: int = 0
    resends: int = 0
    stale_answers: int = 0  # actuator controls without lockstep flag or for an older sample
    ignored: int = 0  # other messages received
    commands: int = 0  # sim commands accepted
    denied: int = 0  # sim commands refused
    wall_s: float = 0.0


class SimServer:
    """Drives a :class:`sim.world.Simulation` in lockstep with an autopilot over a transport.

    ``transport`` has ``send(bytes)``, ``recv() -> bytes | None`` (non-blocking) and
    ``wait(timeout_s) -> bool``; ``mav`` is a pymavlink ``MAVLink`` (the link's ``.mav``) used
    to frame and parse. ``speedup`` None = as fast as the loop goes; N > 0 paces to the wall
    clock. ``record`` is a text file for the truth CSV (or None). ``clock`` is the wall clock.
    """

    def __init__(
        self,
        sim: Any,
        transport: Any,
        mav: Any,
        *,
        speedup: float | None = None,
        duration_s: float | None = None,
        home: tuple[float, float, float] = DEFAULT_HOME,
        record: TextIO | None = None,
        clock: Callable[[], float] = time.perf_counter,
    ) -> None:
        from sim import dynamics as dyn

        self.sim = sim
        self.transport = transport
        self.mav = mav
        self.speedup = speedup
        self.period_s = sim.control_period_s
        self.end_us = None if duration_s is None else round(duration_s * 1e6)
        self.home = home
        self.record = record
        self.clock = clock
        self.stats = ServerStats()
        self.stop_requested = False
        self.last_cmd = [0.0, 0.0, 0.0, 0.0]
        m = _messages()
        self._sensor = Framer(mav, m.MAVLink_hil_sensor_message)
        self._state = Framer(mav, m.MAVLink_hil_state_quaternion_message)
        self._actuator = ActuatorDecoder(m.MAVLink_hil_actuator_controls_message)
        self._lat0 = math.radians(home[0])
        self._coslat0 = math.cos(self._lat0)
        self._next_gps_us = 0
        self._ix = (dyn.S_POS, dyn.S_VEL, dyn.S_QUAT, dyn.S_RATE, dyn.S_RPM, dyn.S_GUST)
        self._wind = sim.environment.wind_ned_mps  # steady wind (updated by the wind command)
        self._prev_vel: tuple[float, float, float] | None = None
        self._answered = False
        self._sensor_bytes = b""
        if record is not None:
            record.write(RECORD_HEADER + "\n")

    # -- messages out ----------------------------------------------------------------------
    def _publish(self, frame: hil.SensorFrame) -> None:
        """Send the sample (first: the autopilot can start), GPS/battery when due, the truth
        (one message per datagram); record the truth."""
        f = frame
        t = f.time_us
        self._sensor_bytes = data = self._sensor.frame(
            t, f.accel_x_mps2, f.accel_y_mps2, f.accel_z_mps2, f.gyro_x_rps, f.gyro_y_rps,
            f.gyro_z_rps, f.mag_x_gauss, f.mag_y_gauss, f.mag_z_gauss, f.abs_pressure_hpa, 0.0,
            f.pressure_alt_m, f.temperature_c, f.fields_updated, 0,
        )  # fmt: skip
        send = self.transport.send
        send(data)
        s = self.sim._s.tolist()  # the kernel's state vector (read-only use)
        ip, iv, iq, ir, irpm, ig = self._ix
        x, y, z = s[ip], s[ip + 1], s[ip + 2]
        vn, ve, vd = s[iv], s[iv + 1], s[iv + 2]
        qw, qx, qy, qz = s[iq], s[iq + 1], s[iq + 2], s[iq + 3]
        p, q, r = s[ir], s[ir + 1], s[ir + 2]
        lat = self.home[0] + math.degrees(x / EARTH_RADIUS_M)
        lon = self.home[1] + math.degrees(y / (EARTH_RADIUS_M * self._coslat0))
        alt_mm = round((self.home[2] - z) * 1000.0)
        lat_e7, lon_e7 = round(lat * 1e7), round(lon * 1e7)
        if t >= self._next_gps_us:
            self._next_gps_us += GPS_PERIOD_US
            self._send_gps_battery(t, lat_e7, lon_e7, alt_mm, vn, ve, vd, f)
        # true specific force, body FRD, from the velocity change over the last period
        pv = self._prev_vel
        if pv is None:
            an = ae = ad = 0.0
        else:
            k = 1.0 / self.period_s
            an, ae, ad = (vn - pv[0]) * k, (ve - pv[1]) * k, (vd - pv[2]) * k
        self._prev_vel = (vn, ve, vd)
        ad -= GRAVITY_MPS2
        # R^T (body ← NED) of the quaternion body → NED
        r00 = 1 - 2 * (qy * qy + qz * qz)
        r01 = 2 * (qx * qy - qw * qz)
        r02 = 2 * (qx * qz + qw * qy)
        r10 = 2 * (qx * qy + qw * qz)
        r11 = 1 - 2 * (qx * qx + qz * qz)
        r12 = 2 * (qy * qz - qw * qx)
        r20 = 2 * (qx * qz - qw * qy)
        r21 = 2 * (qy * qz + qw * qx)
        r22 = 1 - 2 * (qx * qx + qy * qy)
        mg = 1000.0 / GRAVITY_MPS2
        bx = (r00 * an + r10 * ae + r20 * ad) * mg
        by = (r01 * an + r11 * ae + r21 * ad) * mg
        bz = (r02 * an + r12 * ae + r22 * ad) * mg
        wn, we, wd = self._wind
        wn, we, wd = vn - wn - s[ig], ve - we - s[ig + 1], vd - wd - s[ig + 2]
        air = round(math.sqrt(wn * wn + we * we + wd * wd) * 100.0)
        try:  # ints out of range (a diverged flight) fail here: clamp on the slow path
            truth = self._state.frame(
                t, qw, qx, qy, qz, p, q, r, lat_e7, lon_e7, alt_mm,
                round(vn * 100.0), round(ve * 100.0), round(vd * 100.0), air, air,
                round(bx), round(by), round(bz),
            )  # fmt: skip
        except (struct.error, ValueError, OverflowError):
            truth = self._state.frame(
                t, qw, qx, qy, qz, p, q, r, lat_e7, lon_e7, alt_mm,
                _i16(vn * 100.0), _i16(ve * 100.0), _i16(vd * 100.0), _u16(air), _u16(air),
                _i16(bx), _i16(by), _i16(bz),
            )  # fmt: skip
        send(truth)
        if self.record is not None:
            self.record.write(
                f"{t},{x!r},{y!r},{z!r},{qw!r},{qx!r},{qy!r},{qz!r},{p!r},{q!r},{r!r},"
                f"{s[irpm]!r},{s[irpm + 1]!r},{s[irpm + 2]!r},{s[irpm + 3]!r}\n"
            )

    def _send_gps_battery(
        self, t: int, lat_e7: int, lon_e7: int, alt_mm: int, vn: float, ve: float, vd: float,
        f: hil.SensorFrame,
    ) -> None:  # fmt: skip
        mav = self.mav
        ground = math.hypot(vn, ve)
        cog = round(math.degrees(math.atan2(ve, vn)) * 100.0) % 36000 if ground > 0.05 else 0
        gps = mav.hil_gps_encode(
            t, 3, lat_e7, lon_e7, alt_mm, 100, 100, min(round(ground * 100.0), UINT16_MAX - 1),
            _i16(vn * 100.0), _i16(ve * 100.0), _i16(vd * 100.0), cog, 10,
        )  # fmt: skip
        self.transport.send(gps.pack(mav))
        sim = self.sim
        used_mah = float(sim._s[_dyn().S_USED_AH]) * 1000.0
        cap = sim.battery_spec.capacity_mah
        remaining = round(100.0 * min(max(1.0 - used_mah / cap, 0.0), 1.0))
        volts = [min(round(f.battery_voltage_v * 1000.0), UINT16_MAX - 1)] + [UINT16_MAX] * 9
        bat = mav.battery_status_encode(
            hil.SIM_BATTERY_ID, 0, 1, 32767, volts, _i16(f.battery_current_a * 100.0),
            round(used_mah), -1, remaining,
        )  # fmt: skip
        self.transport.send(bat.pack(mav))

    # -- messages in -----------------------------------------------------------------------
    def _handle(self, data: bytes, t_us: int) -> bool:
        """Process one datagram; True if it holds the lockstep answer for sample ``t_us``."""
        a = self._actuator.decode(data) if self.mav.buf_len() == 0 else None
        if a is not None:
            return self._actuator_in(a[0], a[1], a[2], a[3], a[4], a[5], t_us)
        answered = False
        try:
            msgs = self.mav.parse_buffer(data) or ()
        except Exception:  # a malformed frame: pymavlink raises MAVError
            self.stats.ignored += 1
            return False
        for m in msgs:
            kind = m.get_type()
            if kind == "HIL_ACTUATOR_CONTROLS":
                c = m.controls
                answered |= self._actuator_in(m.time_usec, m.flags, c[0], c[1], c[2], c[3], t_us)
            elif kind == "COMMAND_LONG" and m.command in (hil.CMD_SIM_PUSH, hil.CMD_SIM_WIND):
                self._command(m)
            else:
                self.stats.ignored += 1
        return answered

    def _actuator_in(
        self, time_usec: int, flags: int, c0: float, c1: float, c2: float, c3: float, t_us: int
    ) -> bool:
        cmd = self.last_cmd
        cmd[0], cmd[1], cmd[2], cmd[3] = c0, c1, c2, c3
        if flags & hil.ACTUATOR_FLAG_LOCKSTEP and time_usec >= t_us:
            return True
        self.stats.stale_answers += 1
        return False

    def _command(self, m: Any) -> None:
        target = m.target_system
        if target not in (0, self.mav.srcSystem):
            self.stats.ignored += 1
            return
        p = (m.param1, m.param2, m.param3, m.param4, m.param5, m.param6, m.param7)
        ok = True
        try:
            if m.command == hil.CMD_SIM_PUSH:
                if not all(math.isfinite(v) for v in p) or p[3] < 0.0:
                    raise ValueError("push needs finite params 1..7 and a duration >= 0")
                self.sim.push(p[0:3], p[4:7], p[3])
            else:
                if not all(math.isfinite(v) for v in p[:3]):
                    raise ValueError("wind needs finite params 1..3")
                self.sim.set_wind(p[0], p[1], p[2])
                self._wind = self.sim.environment.wind_ned_mps
        except ValueError:
            ok = False
        if ok:
            self.stats.commands += 1
        else:
            self.stats.denied += 1
        mav = self.mav
        ack = mav.command_ack_encode(
            m.command, MAV_RESULT_ACCEPTED if ok else MAV_RESULT_DENIED, 0, 0,
            m.get_srcSystem(), m.get_srcComponent(),
        )  # fmt: skip
        self.transport.send(ack.pack(mav))

    def _poll_until(self, t_us: int, deadline: float | None, resend_s: float) -> bool:
        """Wait for the answer to sample ``t_us`` until wall ``deadline`` (None: forever,
        resending the sample every ``resend_s`` of silence). True if answered."""
        tr, handle, clock = self.transport, self._handle, self.clock
        recv, wait = tr.recv, tr.wait
        quiet_since = clock()
        while True:
            data = recv()
            if data is not None:
                if handle(data, t_us):
                    return True
                continue
            if self.stop_requested:
                return False
            now = clock()
            if deadline is None:
                left = quiet_since + resend_s - now
                if left <= 0.0:
                    tr.send(self._sensor_bytes)
                    self.stats.resends += 1
                    quiet_since = now
                    left = resend_s
                wait(min(left, 0.1))  # bounded: stop requests are seen within 0.1 s
            else:
                left = deadline - now
                if left <= 0.0:
                    return False
                wait(min(left, 0.1))

    def _drain_until(self, deadline: float, t_us: int) -> None:
        """Paced mode: handle what arrives (commands, late answers) until wall ``deadline``."""
        tr, clock = self.transport, self.clock
        while not self.stop_requested:
            data = tr.recv()
            if data is not None:
                self._handle(data, t_us)
                continue
            left = deadline - clock()
            if left <= 0.0:
                return
            tr.wait(min(left, 0.1))

    def run(self) -> ServerStats:
        """Run until ``duration_s`` of sim time, or :attr:`stop_requested`."""
        sim, stats, clock = self.sim, self.stats, self.clock
        step, publish, poll_until = sim.step, self._publish, self._poll_until
        end_us, cmd = self.end_us, self.last_cmd
        frame = sim.sensors()
        publish(frame)
        # first answer: wait as long as it takes (resending every 0.1 s)
        t0 = clock()
        if not poll_until(frame.time_us, None, FIRST_RESEND_S):
            stats.wall_s = clock() - t0
            return stats
        t0 = clock()
        paced = self.speedup is not None
        period_wall = self.period_s / self.speedup if paced else 0.0
        slot = t0
        answered = True
        while True:
            if end_us is not None and sim.time_us >= end_us:
                break
            if not answered:
                stats.late_steps += 1
            frame = step(cmd)
            stats.steps += 1
            if self.stop_requested or (end_us is not None and frame.time_us >= end_us):
                publish(frame)  # the final state goes out (and into the record)
                break
            if paced:
                slot += period_wall
                now = clock()
                if now > slot + period_wall:  # more than a period behind: re-anchor
                    slot = now
                elif now < slot:
                    self._drain_until(slot, frame.time_us)
                publish(frame)
                answered = poll_until(frame.time_us, slot + period_wall, 0.0)
            else:
                publish(frame)
                answered = poll_until(frame.time_us, None, STALL_RESEND_S)
            if self.stop_requested:
                break
        stats.wall_s = clock() - t0
        return stats

    def summary(self) -> str:
        st, t = self.stats, self.sim.time_us / 1e6
        rtf = t / st.wall_s if st.wall_s > 0 else 0.0
        return (
            f"sim: t={t:.3f} s steps={st.steps} late_steps={st.late_steps} rtf={rtf:.1f}x "
            f"resends={st.resends} commands={st.commands} denied={st.denied} "
            f"ignored={st.ignored} stale={st.stale_answers}"
        )


def _i16(v: float) -> int:
    if v != v:  # NaN
        return 0
    return max(-32767, min(32767, round(v)))


def _u16(v: float) -> int:
    if v != v:  # NaN
        return 0
    return max(0, min(UINT16_MAX, round(v)))


def _messages() -> Any:
    from protocol.link import mavutil

    return mavutil.mavlink


def _dyn() -> Any:
    from sim import dynamics

    return dynamics


# ---- command line --------------------------------------------------------------------------
def _url(text: str) -> str:
    u = text.strip()
    scheme, sep, rest = u.partition(":")
    if sep and scheme in ("udpout", "udpin", "udp", "tcp", "tcpin", "udpbcast"):
        host, sep2, port = rest.rpartition(":")
        if not sep2 or not host or not port.isdigit() or not 0 <= int(port) <= 65535:
            raise argparse.ArgumentTypeError(f"expected {scheme}:HOST:PORT, got {text!r}")
        return u
    if "," in u:  # serial DEVICE,BAUD
        dev, _, baud = u.partition(",")
        if dev and baud.isdigit():
            return u
    raise argparse.ArgumentTypeError(
        f"not a connection string: {text!r} (udpout:HOST:PORT, udpin:…, tcp:…, DEVICE,BAUD)"
    )


def _speedup(text: str) -> float | None:
    if text.strip().lower() == "max":
        return None
    v = _finite(text)
    if not v > 0.0:
        raise argparse.ArgumentTypeError(f"speedup must be > 0 or 'max', got {text!r}")
    return v


def _finite(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be finite: {text!r}")
    return v


def _positive(text: str) -> float:
    v = _finite(text)
    if not v > 0.0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
    return v


def _non_negative(text: str) -> float:
    v = _finite(text)
    if v < 0.0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text!r}")
    return v


def _rate(text: str) -> float:
    v = _positive(text)
    if not 10.0 <= v <= 10_000.0:
        raise argparse.ArgumentTypeError(f"control rate must be 10..10000 Hz, got {text!r}")
    return v


def _sysid(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if not 1 <= v <= 255:
        raise argparse.ArgumentTypeError(f"sysid must be 1..255, got {v}")
    return v


def _seed(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"seed must be >= 0, got {v}")
    return v


def _triple(text: str) -> tuple[float, float, float]:
    parts = text.split(",")
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"expected three comma-separated numbers, got {text!r}")
    a, b, c = (_finite(p) for p in parts)
    return a, b, c


def _home(text: str) -> tuple[float, float, float]:
    lat, lon, alt = _triple(text)
    if not (-90.0 < lat < 90.0 and -180.0 <= lon <= 180.0):
        raise argparse.ArgumentTypeError(f"home LAT,LON out of range: {text!r}")
    return lat, lon, alt


def _start_ned(text: str) -> tuple[float, float, float]:
    n, e, d = _triple(text)
    if d > 0.0:
        raise argparse.ArgumentTypeError(f"start D must be <= 0 (the ground is D = 0): {text!r}")
    return n, e, d


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The ``sim`` flags (shared by ``quadpilot sim`` and ``python -m sim``)."""
    p.add_argument(
        "--out",
        type=_url,
        default=DEFAULT_URL,
        metavar="URL",
        help=f"sim link, pymavlink syntax (default {DEFAULT_URL}; the autopilot binds udpin on it)",
    )
    p.add_argument(
        "--sysid",
        type=_sysid,
        default=1,
        metavar="N",
        help=f"system id of the vehicle (default 1); the sim is component {SIM_COMPONENT_ID}",
    )
    p.add_argument(
        "--rate-hz",
        type=_rate,
        default=400.0,
        metavar="HZ",
        help="control rate: one HIL_SENSOR ↔ HIL_ACTUATOR_CONTROLS exchange per "
        "period (default 400; physics runs at >= 1 kHz)",
    )
    p.add_argument(
        "--speedup",
        type=_speedup,
        default=1.0,
        metavar="N|max",
        help="N > 0 paces to the wall clock (1 = real time; a late answer steps on "
        "the last command and is counted); 'max' runs as fast as the loop goes, "
        "strictly in lockstep (default 1)",
    )
    p.add_argument("--seed", type=_seed, default=0, help="random seed (default 0)")
    p.add_argument(
        "--wind",
        type=_non_negative,
        default=0.0,
        metavar="SPEED",
        help="steady wind speed, m/s (default 0)",
    )
    p.add_argument(
        "--wind-from",
        type=_finite,
        default=0.0,
        metavar="DEG",
        help="direction the wind blows from, deg (0 = north, 90 = east; default 0)",
    )
    p.add_argument(
        "--gust",
        type=_non_negative,
        default=0.0,
        metavar="M/S",
        help="gust RMS per axis, m/s (default 0)",
    )
    p.add_argument(
        "--battery-mah",
        type=_positive,
        default=2200.0,
        metavar="MAH",
        help="pack capacity, mAh (default 2200; also sets the pack mass)",
    )
    p.add_argument(
        "--home",
        type=_home,
        default=DEFAULT_HOME,
        metavar="LAT,LON,ALT",
        help="position of NED origin: deg, deg, m AMSL (default "
        f"{DEFAULT_HOME[0]},{DEFAULT_HOME[1]},{DEFAULT_HOME[2]:g})",
    )
    p.add_argument(
        "--start-ned",
        type=_start_ned,
        default=(0.0, 0.0, 0.0),
        metavar="N,E,D",
        help="initial position from home, m (D <= 0; default 0,0,0 on the ground)",
    )
    p.add_argument(
        "--no-noise", action="store_true", help="sensors without noise, bias and vibration"
    )
    p.add_argument(
        "--duration",
        type=_positive,
        default=None,
        metavar="S",
        help="stop after S seconds of sim time (default: run until Ctrl-C/SIGTERM)",
    )
    p.add_argument(
        "--record",
        metavar="FILE.csv",
        default=None,
        help="write the true trajectory every step (time_us, NED position, "
        "quaternion, body rates, motor rpm; repr floats)",
    )


DESCRIPTION = (
    "The simulator process: 6-DOF physics in lockstep with an autopilot over MAVLink "
    "(HIL_SENSOR + HIL_GPS 10 Hz + HIL_STATE_QUATERNION out, HIL_ACTUATOR_CONTROLS in). "
    f"Accepts COMMAND_LONG {hil.CMD_SIM_PUSH} (push: p1..3 force N NED, p4 duration s, p5..7 "
    f"torque N·m body) and {hil.CMD_SIM_WIND} (wind: p1 speed m/s, p2 from deg, p3 gust m/s) on "
    "the link. Prints a one-line summary on exit (also on Ctrl-C / SIGTERM)."
)


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``sim`` subcommand to a ``quadpilot`` subparsers object."""
    p = subparsers.add_parser(
        "sim", help="run the simulator process (lockstep over MAVLink)", description=DESCRIPTION
    )
    add_arguments(p)
    p.set_defaults(func=run)
    return p


def build_parser(prog: str = "python -m sim") -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=prog, description=DESCRIPTION)
    add_arguments(p)
    return p


def run(args: argparse.Namespace) -> int:
    """Run the simulator; 0 on a clean end (duration, SIGINT, SIGTERM), 1 if the link fails."""
    from protocol.link import open_link
    from sim.world import SimConfig, Simulation

    try:
        cfg = SimConfig(
            seed=args.seed,
            battery_mah=args.battery_mah,
            control_rate_hz=args.rate_hz,
            noise=not args.no_noise,
            wind_speed_mps=args.wind,
            wind_from_deg=args.wind_from,
            gust_mps=args.gust,
            initial_position_ned_m=tuple(args.start_ned),
        )
        sim = Simulation(cfg)
    except ValueError as exc:
        print(f"sim: {exc}", file=sys.stderr)
        return 2
    try:
        link = open_link(args.out, args.sysid, SIM_COMPONENT_ID)
        transport = transport_for(link)
    except (OSError, ValueError) as exc:
        print(f"sim: cannot open {args.out}: {exc}", file=sys.stderr)
        return 1
    record = None
    if args.record:
        try:
            record = open(args.record, "w", encoding="ascii", buffering=1 << 16)  # noqa: SIM115
        except OSError as exc:
            print(f"sim: cannot write {args.record}: {exc}", file=sys.stderr)
            transport.close()
            return 1
    server = SimServer(
        sim, transport, link.mav, speedup=args.speedup, duration_s=args.duration,
        home=tuple(args.home), record=record,
    )  # fmt: skip

    def _stop(signum: int, _frame: object) -> None:
        server.stop_requested = True

    old = {s: signal.signal(s, _stop) for s in (signal.SIGINT, signal.SIGTERM)}
    mode = "max" if args.speedup is None else f"{args.speedup:g}x"
    print(
        f"sim: {args.out} sysid {args.sysid} comp {SIM_COMPONENT_ID}, {args.rate_hz:g} Hz, "
        f"speedup {mode}, seed {args.seed}, pid {os.getpid()}",
        flush=True,
    )
    try:
        server.run()
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        if record is not None:
            record.close()
        transport.close()
    print(server.summary(), flush=True)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return run(args)
