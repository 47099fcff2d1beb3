"""What the sim sends every step (docs/architecture.md §2, §3): one datagram, ``HIL_SENSOR`` for
sim time ``t`` first (the autopilot steps on it), then ``HIL_STATE_QUATERNION`` — the ground
truth of the *previous* sample (stamped with its own time; logs and tests only, the autopilot
skips it unparsed; the last one goes out alone on :meth:`Publisher.flush`) — then, when due,
``HIL_GPS`` (a fix as it arrives), ``BATTERY_STATUS`` every 0.1 s of sim time and
``HIL_RC_INPUTS_RAW`` from the pilot's transmitter (:mod:`sim.transmitter`) at its rate while it
is on; and the truth CSV (``--record``). The truth is computed after the sample is sent, while the autopilot steps, and
rides with the next sample: one datagram a step instead of two, and the truth off the lockstep's
critical path (measured in the module docstring of :mod:`sim.server`).

``HIL_STATE_QUATERNION`` accelerations are the true specific force in body FRD
(``R^T·(Δv/Δt − g)`` over the last period) in mG, as an ideal accelerometer; airspeed is the
ground speed minus wind and gust. ``HIL_GPS`` carries the fixes of the sim's receiver
(:mod:`sim.gps`: noise, walk, latency, glitch and loss) as they arrive; the truth's lat/lon are
flat earth around the same home. The per-step messages are framed with
:class:`protocol.fastframe.Framer`.
"""

from __future__ import annotations

import math
import struct
from typing import Any, TextIO

from protocol import hil
from protocol.fastframe import Framer, mavlink
from sim.transmitter import Transmitter

BATTERY_PERIOD_US = 100_000  # BATTERY_STATUS: 10 Hz of sim time
EARTH_RADIUS_M = hil.EARTH_RADIUS_M
GRAVITY_MPS2 = 9.80665
MG_PER_MPS2 = 1000.0 / GRAVITY_MPS2
UINT16_MAX = 65535
RC_UNUSED = (UINT16_MAX,) * 4  # HIL_RC_INPUTS_RAW channels 9..12
RECORD_HEADER = "time_us,x_m,y_m,z_m,qw,qx,qy,qz,p_rps,q_rps,r_rps,rpm1,rpm2,rpm3,rpm4"


class Publisher:
    """Publishes a :class:`sim.world.Simulation`'s samples over ``transport`` (``send(bytes)``),
    framed with ``mav`` (the link's pymavlink ``MAVLink``); writes the truth CSV to ``record``.

    :attr:`sensor_bytes` is the last ``HIL_SENSOR`` datagram (for resends); :attr:`wind` is the
    steady wind (NED m/s) the airspeed is computed against — set it when the wind changes.
    """

    def __init__(
        self,
        sim: Any,
        transport: Any,
        mav: Any,
        record: TextIO | None = None,
        transmitter: Transmitter | None = None,
    ) -> None:
        from sim import dynamics as dyn

        self.sim = sim
        self.transport = transport
        self.mav = mav
        self.period_s = sim.control_period_s
        self._per_period = 1.0 / self.period_s
        self.home = home = sim.gps.home
        self.record = record
        self._sensor = Framer(mav, mavlink.MAVLink_hil_sensor_message)
        self._state = Framer(mav, mavlink.MAVLink_hil_state_quaternion_message)
        self._rc = Framer(mav, mavlink.MAVLink_hil_rc_inputs_raw_message)
        self._coslat0 = math.cos(math.radians(home[0]))
        self._next_battery_us = 0
        self.transmitter = transmitter  # None: no radio at all (``--rc none``)
        self._next_rc_us = 0
        self._ix = (dyn.S_POS, dyn.S_VEL, dyn.S_QUAT, dyn.S_RATE, dyn.S_RPM, dyn.S_GUST)
        self._i_used_ah = dyn.S_USED_AH
        self.wind = sim.environment.wind_ned_mps
        self._prev_vel: tuple[float, float, float] | None = None
        self.sensor_bytes = b""
        self._truth = b""
        if record is not None:
            record.write(RECORD_HEADER + "\n")

    def publish(self, frame: hil.SensorFrame) -> None:
        """Send the sample, with the previous sample's truth and the GPS fix, battery and
        transmitter frames due now after it, in one datagram; then compute, keep and record
        this sample's truth (while the autopilot steps)."""
        f = frame
        t = f.time_us
        self.sensor_bytes = data = self._sensor.frame(
            t, f.accel_x_mps2, f.accel_y_mps2, f.accel_z_mps2, f.gyro_x_rps, f.gyro_y_rps,
            f.gyro_z_rps, f.mag_x_gauss, f.mag_y_gauss, f.mag_z_gauss, f.abs_pressure_hpa, 0.0,
            f.pressure_alt_m, f.temperature_c, f.fields_updated, 0,
        )  # fmt: skip
        extras = b""
        fix = self.sim.gps_fix
        if fix is not None and fix.time_us == t:
            extras = hil.gps_fix_to_hil_gps(self.mav, fix).pack(self.mav)
        if t >= self._next_battery_us:
            self._next_battery_us += BATTERY_PERIOD_US
            extras += self._battery_frame(f)
        tx = self.transmitter
        if tx is not None and t >= self._next_rc_us:
            self._next_rc_us = t + tx.period_us
            if tx.on:  # wire order: time, chan1..12, rssi
                extras += self._rc.frame(t, *tx.channels_us, *RC_UNUSED, tx.rssi)
        # One datagram a step: the autopilot steps on the sample at its front, then reads the
        # rest (the truth it skips; the others, as if they came right after the sample).
        self.transport.send(data + self._truth + extras)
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
        # true specific force, body FRD, from the velocity change over the last period
        pv = self._prev_vel
        if pv is None:
            an = ae = ad = 0.0
        else:
            k = self._per_period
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
        mg = MG_PER_MPS2
        bx = (r00 * an + r10 * ae + r20 * ad) * mg
        by = (r01 * an + r11 * ae + r21 * ad) * mg
        bz = (r02 * an + r12 * ae + r22 * ad) * mg
        wn, we, wd = self.wind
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
        self._truth = truth  # sent with the next sample, or by flush()
        if self.record is not None:
            self.record.write(
                f"{t},{x!r},{y!r},{z!r},{qw!r},{qx!r},{qy!r},{qz!r},{p!r},{q!r},{r!r},"
                f"{s[irpm]!r},{s[irpm + 1]!r},{s[irpm + 2]!r},{s[irpm + 3]!r}\n"
            )

    def flush(self) -> None:
        """Send the last sample's truth now (at the end of a run: nothing follows it)."""
        if self._truth:
            self.transport.send(self._truth)
            self._truth = b""

    def _battery_frame(self, f: hil.SensorFrame) -> bytes:
        mav = self.mav
        sim = self.sim
        used_mah = float(sim._s[self._i_used_ah]) * 1000.0
        cap = sim.battery_spec.capacity_mah
        remaining = round(100.0 * min(max(1.0 - used_mah / cap, 0.0), 1.0))
        volts = [min(round(f.battery_voltage_v * 1000.0), UINT16_MAX - 1)] + [UINT16_MAX] * 9
        bat = mav.battery_status_encode(
            hil.SIM_BATTERY_ID, 0, 1, 32767, volts, _i16(f.battery_current_a * 100.0),
            round(used_mah), -1, remaining,
        )  # fmt: skip
        return bytes(bat.pack(mav))


def _i16(v: float) -> int:
    if v != v:  # NaN
        return 0
    return max(-32767, min(32767, round(v)))


def _u16(v: float) -> int:
    if v != v:  # NaN
        return 0
    return max(0, min(UINT16_MAX, round(v)))
