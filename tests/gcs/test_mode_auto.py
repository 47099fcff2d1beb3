"""``:mode AUTO``: sent to a vehicle that has AUTO, by the name the vehicle gives it — from
ArduCopter's table (an ArduPilot test vehicle, tests/gcs/vehicles.py) or from the vehicle's own
AVAILABLE_MODES (ours lists the modes it implements; AUTO is mode 3, protocol/modes.py)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import all as mav

from protocol.ground.mode_tables import assign_keys, find_mode
from protocol.ground.state import VehicleView
from protocol.modes import FlightMode
from tests.gcs.pilot_helpers import run, wait_for
from tests.gcs.vehicles import TestVehicle

SET_MODE = mav.MAV_CMD_DO_SET_MODE


def test_mode_auto_on_an_arducopter(make_vehicle: Callable[..., TestVehicle],
                                    make_app: Callable[[], Any], tmp_path: Path) -> None:  # fmt: skip
    async def body() -> None:
        app = make_app()
        async with app.run_test(size=(80, 24)) as pilot:
            veh = make_vehicle("ardupilot", arm_after_s=0.0)
            await wait_for(pilot, lambda: app.link.state.vehicle is not None, 10.0, "vehicle")
            v = app.link.state.vehicle
            await pilot.press("colon", *"mode AUTO", "enter")
            await wait_for(pilot, lambda: v.mode_name == "AUTO", 10.0, "AUTO")
            assert veh.commands_of(SET_MODE)[-1][:2] == (1.0, float(FlightMode.AUTO))
            assert veh.mode_name == "AUTO"

    run(body)


def test_mode_auto_from_the_vehicles_own_mode_list() -> None:
    """The modes as our vehicle announces them (name, standard mode MISSION for AUTO)."""
    offered = [(FlightMode.STABILIZE, 0), (FlightMode.GUIDED, 0),
               (FlightMode.AUTO, mav.MAV_STANDARD_MODE_MISSION)]  # fmt: skip
    v = VehicleView(1)
    for i, (mode, std) in enumerate(offered, 1):
        v.modes.add(mav.MAVLink_available_modes_message(len(offered), i, std, int(mode), 0,
                                                        mode.name.encode()))  # fmt: skip
    assert v.modes.complete
    entry = find_mode(assign_keys(v.modes.entries()), "auto")
    assert entry is not None and entry.custom_mode == 3 and entry.standard_mode == 6
    without = VehicleView(1)
    without.modes.add(mav.MAVLink_available_modes_message(1, 1, 0, 0, 0, b"STABILIZE"))
    assert find_mode(without.modes.entries(), "AUTO") is None  # not offered: not sent
