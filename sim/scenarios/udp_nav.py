"""The position-flight part of :class:`sim.scenarios.udp_loop.UdpLoop`: what a navigation
scenario asks of the vehicle (a settled position, GUIDED take-off, a leg, its estimate, its
mode), asked over MAVLink as a script would: HOME_POSITION by REQUEST_MESSAGE, NAV_TAKEOFF,
SET_POSITION_TARGET_LOCAL_NED (no ACK: a refusal shows as a STATUSTEXT), LOCAL_POSITION_NED,
HEARTBEAT; mission/fence lists by the mission protocol, MAV_CMD_MISSION_START. State is polled at most every 0.1 s of sim time (``_cached``)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from autopilot.service.telemetry import mavlink
from protocol.mission import MISSION, MissionItem
from protocol.mission_client import MissionError
from protocol.mission_client import upload as upload_items
from sim.scenarios.runner import ScenarioError

RESULT_ACCEPTED = mavlink.MAV_RESULT_ACCEPTED


class UdpNavigation:
    """Mixed into UdpLoop, which provides the link helpers typed below."""

    ground: Any
    events: list[str]
    _replies: list[object]
    _await: Callable[..., object | None]
    _command: Callable[..., int]
    _request: Callable[[str, int], object]
    _cached: Callable[[str, Callable[[], object]], object]
    _last_text: Callable[[], str]
    _set_param: Callable[[str, float], None]
    run_for: Callable[[float], None]

    def set_param(self, name: str, value: float) -> None:
        self._set_param(name, value)

    def upload(self, items: list[MissionItem], mission_type: int = MISSION) -> None:
        """The mission protocol over the ground link, as any client uploads."""
        try:
            upload_items(self.ground, (1, 1), items, mission_type)
        except MissionError as exc:
            raise ScenarioError(f"upload refused: {exc}") from None

    def mission_start(self) -> None:
        if self._command(mavlink.MAV_CMD_MISSION_START, 0, 0) != RESULT_ACCEPTED:
            raise ScenarioError("mission start refused: " + self._last_text())

    def mode(self) -> int:
        hb = self._cached(
            "hb", lambda: self._request("HEARTBEAT", mavlink.MAVLINK_MSG_ID_HEARTBEAT)
        )
        return int(hb.custom_mode)  # type: ignore[attr-defined]

    def _home(self) -> object | None:
        """HOME_POSITION, or None while the vehicle has none (its REQUEST_MESSAGE is DENIED).

        Only a refusal ends the wait: the ACCEPTED ack of an earlier REQUEST_MESSAGE (``_request``
        returns on the message, its ack may still be on the way) must not read as "no home"."""
        self._replies.clear()
        self.ground.mav.command_long_send(1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, 242,
                                          0, 0, 0, 0, 0, 0)  # fmt: skip
        m = self._await(
            lambda m: (
                m.get_type() == "HOME_POSITION"
                or (
                    m.get_type() == "COMMAND_ACK"
                    and m.command == mavlink.MAV_CMD_REQUEST_MESSAGE
                    and m.result != RESULT_ACCEPTED
                )
            )
        )
        if m is None:
            raise ScenarioError("no answer to a HOME_POSITION request")
        return m if m.get_type() == "HOME_POSITION" else None

    def position_ready(self) -> bool:
        """Home is set: the vehicle's position estimate has settled."""
        return self._cached("home", self._home) is not None

    def guided_takeoff(self, alt_m: float) -> None:
        result = self._command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, alt_m)
        if result != RESULT_ACCEPTED:
            raise ScenarioError("takeoff refused: " + self._last_text())

    def goto(self, north_m: float, east_m: float, alt_m: float) -> None:
        """SET_POSITION_TARGET_LOCAL_NED (no ACK: a refusal shows as a STATUSTEXT)."""
        home = self._cached("home", self._home)
        if home is None:
            raise ScenarioError("go to: the vehicle has no home yet")
        z = home.z - alt_m  # type: ignore[attr-defined]
        n_events = len(self.events)
        self.ground.mav.set_position_target_local_ned_send(
            0, 1, 1, mavlink.MAV_FRAME_LOCAL_NED, 0b110111111000, north_m, east_m, z,
            0, 0, 0, 0, 0, 0, 0, 0,
        )  # fmt: skip
        self.run_for(0.1)
        refusals = [e for e in self.events[n_events:] if "refused" in e]
        if refusals:
            raise ScenarioError(refusals[0].strip())

    def position(self) -> tuple[float, float, float]:
        lp = self._cached(
            "lpn",
            lambda: self._request("LOCAL_POSITION_NED", mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED),
        )
        home = self._cached("home", self._home)
        home_alt = -home.z if home is not None else 0.0  # type: ignore[attr-defined]
        return lp.x, lp.y, -lp.z - home_alt  # type: ignore[attr-defined]
