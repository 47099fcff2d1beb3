"""``connect(url) -> Vehicle`` and what a script flies with: readiness, arming, modes, GUIDED
take-off / go-to, land, RTL (what the vehicle takes: README "Position flight and scripts")."""

from __future__ import annotations

import math
import time

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from protocol.client.errors import ConnectTimeout, LinkLostError, NotReadyError
from protocol.client.missions import MissionsMixin
from protocol.client.params import ParamsMixin
from protocol.client.reader import Reader
from protocol.client.telemetry import Telemetry
from protocol.hil import CMD_SIM_BATTERY, CMD_SIM_GPS, CMD_SIM_RC
from protocol.link import open_link
from protocol.modes import FlightMode, mode_number
from protocol.signing import allow_unsigned, guard_stream_timestamps

FORCE_CODE = 21196.0  # COMPONENT_ARM_DISARM p2: arm/disarm whatever the checks say
HOME_POSITION_ID = mavlink.MAVLINK_MSG_ID_HOME_POSITION
GPS_3D = mavlink.GPS_FIX_TYPE_3D_FIX
GCS_SYSID = 255
GCS_COMPID = 190  # MAV_COMP_ID_MISSIONPLANNER, as MAVProxy and the quadpilot GCS use


def connect(
    url: str, *, sysid: int | None = None, timeout_s: float = 10.0,
    source_system: int = GCS_SYSID, source_component: int = GCS_COMPID,
    heartbeat_timeout_s: float = 5.0, signing_key: bytes | None = None,
) -> Vehicle:  # fmt: skip
    """Open ``url`` (any pymavlink connection string; the SITL scripts port is
    ``udpin:127.0.0.1:14540``, +10 per instance) and wait up to ``timeout_s`` for the heartbeat
    of vehicle ``sysid`` (None: the first vehicle heard). Raises :class:`ConnectTimeout`, or
    ``ValueError`` / ``OSError`` for a URL that cannot be opened. ``heartbeat_timeout_s``: a
    longer silence during a wait is :class:`LinkLostError` (the vehicle sends 1 Hz of its clock,
    so give a vehicle run slower than real time more). ``signing_key``: MAVLink 2 signing with
    it (:mod:`protocol.signing`: e.g. ``passphrase_to_key(TEXT)``), as a signed vehicle needs."""
    link = open_link(url, source_system, source_component, dialect="all")
    link.mav.robust_parsing = True
    if signing_key is not None:
        link.setup_signing(signing_key, sign_outgoing=True, allow_unsigned_callback=allow_unsigned)
        guard_stream_timestamps(link.mav)
    reader = Reader(link, sysid)
    reader.start()
    vehicle = Vehicle(reader, heartbeat_timeout_s)
    who = f"vehicle {sysid}" if sysid is not None else "a vehicle"
    try:
        vehicle.wait_until(lambda t: math.isfinite(t.heartbeat_age_s), timeout_s)
    except TimeoutError:
        vehicle.close()
        raise ConnectTimeout(f"a heartbeat from {who} on {url}", timeout_s) from None
    return vehicle


class Vehicle(ParamsMixin, MissionsMixin):
    """One vehicle on a link. A context manager (``with connect(url) as v:``); every call
    waits at most its ``timeout_s`` (wall clock) and raises rather than returning an error."""

    def __enter__(self) -> Vehicle:
        return self

    def wait_ready(self, timeout_s: float = 60.0) -> Telemetry:
        """Wait until the vehicle has sent a heartbeat and its attitude and has a settled
        position: a 3D GPS fix and a home (HOME_POSITION, asked for with REQUEST_MESSAGE every
        second). Raises :class:`NotReadyError` listing what is still missing."""
        deadline = time.monotonic() + timeout_s
        next_ask = 0.0
        cond = self._reader.cond
        while True:
            t = self.telemetry()
            missing = []
            if not math.isfinite(t.heartbeat_age_s):
                missing.append("no HEARTBEAT")
            elif t.heartbeat_age_s > self.heartbeat_timeout_s:
                raise LinkLostError("a heartbeat (while waiting for the vehicle to be ready)",
                                    self.heartbeat_timeout_s)  # fmt: skip
            if not t.attitude_seen:
                missing.append("no ATTITUDE")
            if t.gps_fix_type < GPS_3D:
                missing.append(f"GPS fix type {t.gps_fix_type} (3 = 3D needed)")
            if t.home is None:
                missing.append("no HOME_POSITION (position estimate not settled)")
            if not missing:
                return t
            now = time.monotonic()
            if now >= deadline:
                raise NotReadyError(missing, timeout_s)
            if t.home is None and now >= next_ask and self.sysid:
                next_ask = now + 1.0
                self.send(mavlink.MAVLink_command_long_message(
                    *self.target, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, HOME_POSITION_ID,
                    0, 0, 0, 0, 0, 0))  # fmt: skip
            with cond:
                cond.wait(min(deadline - now, 0.1))

    # ---- arming and modes ----------------------------------------------------------------
    def arm(self, force: bool = False, *, timeout_s: float = 10.0) -> Telemetry:
        """Arm (MAV_CMD_COMPONENT_ARM_DISARM; ``force`` skips the pre-arm checks) and wait for
        the heartbeat to say armed. A refusal raises :class:`CommandError` whose ``reason`` is
        the vehicle's ``PreArm: …``."""
        self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1, FORCE_CODE if force else 0),
                     timeout_s=timeout_s)  # fmt: skip
        return self.wait_until(lambda t: t.armed, timeout_s, "the heartbeat to say armed")

    def disarm(self, force: bool = False, *, timeout_s: float = 10.0) -> Telemetry:
        """Disarm (in the air only with ``force``: the motors stop) and wait for the heartbeat
        to say so."""
        self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (0, FORCE_CODE if force else 0),
                     timeout_s=timeout_s)  # fmt: skip
        return self.wait_until(lambda t: not t.armed, timeout_s, "the heartbeat to say disarmed")

    def set_mode(self, mode: str | int, *, timeout_s: float = 10.0) -> Telemetry:
        """Switch to ``mode`` — a name from protocol/modes.py (``"GUIDED"``, ``"loiter"``) or an
        ArduCopter ``custom_mode`` number — with MAV_CMD_DO_SET_MODE, and wait until the vehicle
        reports it. Raises ``KeyError`` for an unknown name, :class:`CommandError` with the
        vehicle's reason (``Mode change to LOITER refused: …``) when refused."""
        number = mode_number(mode) if isinstance(mode, str) else int(mode)
        self.command(mavlink.MAV_CMD_DO_SET_MODE,
                     (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, number), timeout_s=timeout_s)  # fmt: skip
        return self.wait_until(lambda t: t.custom_mode == number, timeout_s,
                               f"the vehicle to report mode {number}")  # fmt: skip

    # ---- GUIDED and the way home ---------------------------------------------------------
    def takeoff(self, alt_m: float, *, timeout_s: float = 5.0) -> None:
        """MAV_CMD_NAV_TAKEOFF to ``alt_m`` above home (GUIDED, armed, on the ground). Returns
        on acceptance; the climb follows (wait on ``alt_rel_m``)."""
        self.command(mavlink.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, math.nan, 0, 0, alt_m),
                     timeout_s=timeout_s)  # fmt: skip

    def goto(
        self, lat_deg: float, lon_deg: float, alt_rel_m: float, *,
        speed_mps: float | None = None, yaw_deg: float | None = None,
        switch_to_guided: bool = False, timeout_s: float = 5.0,
    ) -> None:  # fmt: skip
        """Fly a straight leg to ``lat_deg``/``lon_deg`` at ``alt_rel_m`` above home:
        DO_REPOSITION as COMMAND_INT in GLOBAL_RELATIVE_ALT_INT (degE7), at ``speed_mps``
        (None: WPNAV_SPEED), facing ``yaw_deg`` (None: as it is). In GUIDED, or from any mode
        with ``switch_to_guided``. Returns on acceptance."""
        flags = mavlink.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE if switch_to_guided else 0
        params = (-1.0 if speed_mps is None else speed_mps, flags, 0.0,
                  math.nan if yaw_deg is None else yaw_deg, round(lat_deg * 1e7),
                  round(lon_deg * 1e7), alt_rel_m)  # fmt: skip
        self.command(mavlink.MAV_CMD_DO_REPOSITION, params,
                     frame=mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, timeout_s=timeout_s)  # fmt: skip

    def land(self, *, timeout_s: float = 5.0) -> Telemetry:
        """MAV_CMD_NAV_LAND: LAND where it is (it disarms on the ground)."""
        self.command(mavlink.MAV_CMD_NAV_LAND, timeout_s=timeout_s)
        return self.wait_until(lambda t: t.custom_mode == FlightMode.LAND, timeout_s, "LAND")

    def rtl(self, *, timeout_s: float = 5.0) -> Telemetry:
        """MAV_CMD_NAV_RETURN_TO_LAUNCH: RTL (climb to RTL_ALT, fly home, land, disarm)."""
        self.command(mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, timeout_s=timeout_s)
        return self.wait_until(lambda t: t.custom_mode == FlightMode.RTL, timeout_s, "RTL")

    # ---- our SITL's simulator: the faults the failsafes answer (README "Failsafes") ---------
    def sim_radio(self, on: bool, *, timeout_s: float = 5.0) -> None:
        """Switch the sim's transmitter (the vehicle's receiver) on or off: off is RC loss."""
        self.command(CMD_SIM_RC, (0, 0, 0, 0, 0, 0.0 if on else 1.0), timeout_s=timeout_s)

    def sim_gps(self, lost: bool, *, timeout_s: float = 5.0) -> None:
        """Drop the sim's GPS (no fix) or bring it back: position loss."""
        self.command(CMD_SIM_GPS, (1.0 if lost else 0.0,), timeout_s=timeout_s)

    def sim_battery_fault(self, drop_v: float, *, timeout_s: float = 5.0) -> None:
        """Make the pack read ``drop_v`` volts low (0: no fault): the battery failsafes."""
        self.command(CMD_SIM_BATTERY, (drop_v,), timeout_s=timeout_s)
