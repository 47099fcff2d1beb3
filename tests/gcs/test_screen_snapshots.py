"""Snapshots of the parameter, tuning and map screens and the mission list
(pytest-textual-snapshot), at 60×20, 80×24 and 160×48, on a GCS fed by hand with frozen clocks
(tests/gcs/fed_app.py, NOW_S).

After a deliberate change of a screen, look at the new SVGs
(``pytest tests/gcs/test_screen_snapshots.py --snapshot-report``) and accept them with
``--snapshot-update``. What must be on screen is checked as text before each snapshot
(tests/gcs/screen_checks.py: the footer at every size, armed state, mode, altitude, battery,
link and the last message at 60×20), so an update made without looking still fails."""

from __future__ import annotations

import math
from typing import Any

import pytest
from rich.text import Text
from textual.pilot import Pilot
from textual.widgets import DataTable

from autopilot.params import ParamDecl, all_declarations
from gcs.flight_screen import FlightScreen
from gcs.map_screen import MapScreen
from gcs.mission_list_screen import MissionListScreen
from gcs.params_screen import ParamsScreen
from gcs.tuning_screen import TuningScreen
from protocol.ground.param_client import PENDING, ParamClient
from tests.gcs.fed_app import NOW_S, fed_app, fed_map_app
from tests.gcs.pilot_helpers import wait_for
from tests.gcs.screen_checks import (
    SIZES,
    assert_essentials,
    assert_footer,
    screen_lines,
    size_id,
)
from tests.gcs.screen_checks import settled as _settle

REAL32 = 9
STEP_AT_S = NOW_S - 5.0  # the roll step: 0 → 10° at t = 995 s
STEP_DEG = 10.0
SAMPLE_HZ = 50.0

# ~15 of our parameters as the vehicle reports them: None = at the default.
PARAMS: dict[str, float | None] = {
    "ANG_RLL_P": 20.0,
    "ANG_PIT_P": None,
    "ANG_YAW_P": None,
    "ANG_RP_RATE_MAX": None,
    "RAT_RLL_P": 3.4,
    "RAT_RLL_I": None,
    "RAT_RLL_D": 0.05,
    "RAT_RLL_FLTD": None,
    "RAT_PIT_P": None,
    "RAT_PIT_I": None,
    "RAT_PIT_D": None,
    "RAT_YAW_P": None,
    "ALT_VEL_P": None,
    "MOT_THST_HOVER": 0.41,
    "ANGLE_MAX": None,
}
PENDING_SET = ("RAT_PIT_P", 3.2)  # sent, no echo yet
ROLL_GAINS = ("ANG_RLL_P", "RAT_RLL_P", "RAT_RLL_I", "RAT_RLL_D")


def declarations() -> dict[str, ParamDecl]:
    return {d.name: d for d in all_declarations()}


def fed_params(values: dict[str, float | None]) -> ParamClient:
    """A complete download of ``values`` (None: the declared default) with our declarations."""
    decls = declarations()
    client = ParamClient(known=decls)
    client.start_download(NOW_S)
    for i, (name, value) in enumerate(values.items()):
        v = float(decls[name].default) if value is None else value
        client.on_param_value(name.encode(), v, REAL32, len(values), i, NOW_S)
    assert client.complete
    return client


def params_screen_client() -> ParamClient:
    client = fed_params(PARAMS)
    name, value = PENDING_SET
    reqs, reason = client.set(name, value, NOW_S)
    assert reason is None and reqs
    last = client.last_change()
    assert last is not None and last.state is PENDING
    return client


def tuning_client() -> ParamClient:
    client = fed_params({n: PARAMS[n] for n in ROLL_GAINS})
    _, reason = client.set("RAT_RLL_P", 3.6, NOW_S - 20.0)  # confirmed by the vehicle's echo
    assert reason is None
    client.on_param_value(b"RAT_RLL_P", 3.6, REAL32, len(ROLL_GAINS), 65535, NOW_S - 19.9)
    return client


def step_response(t_s: float, wn: float = 7.0, zeta: float = 0.45) -> float:
    """A second-order response (natural frequency ``wn`` rad/s, damping ``zeta``) to the step."""
    tau = t_s - STEP_AT_S
    if tau < 0:
        return 0.0
    wd = wn * math.sqrt(1 - zeta * zeta)
    phi = math.acos(zeta)
    return STEP_DEG * (1 - math.exp(-zeta * wn * tau) / math.sqrt(1 - zeta * zeta)
                       * math.sin(wd * tau + phi))  # fmt: skip


def feed_roll_step(app: Any) -> None:
    """The last 10 s of roll target and actual: a step at STEP_AT_S, the actual following."""
    v = app.link.state.vehicle
    assert v is not None
    target, actual = v.history["roll_target_deg"], v.history["roll_deg"]
    target.clear()
    actual.clear()
    n = int(10.0 * SAMPLE_HZ)
    for i in range(n + 1):
        t = NOW_S - 10.0 + i / SAMPLE_HZ
        target.add(t, STEP_DEG if t >= STEP_AT_S else 0.0)
        actual.add(t, step_response(t))


@pytest.fixture
def frozen_tuning_clock() -> None:
    """The tuning screen runs on the link's clock: the fed app's is frozen at NOW_S."""


@pytest.fixture(autouse=True)
def frozen_stamps(monkeypatch: pytest.MonkeyPatch) -> None:
    """The message line's vehicle messages are stamped with FlightScreen.stamp."""
    monkeypatch.setattr(FlightScreen, "stamp", staticmethod(lambda t_s: "12:00:00"))


def checked(opener: Any, size: tuple[int, int], last_message: str = "Battery low: 14.0") -> Any:
    """``opener``, then the text checks (tests/gcs/screen_checks.py) for ``size``; the
    snapshot's own message line is as the opener left it."""

    async def before(pilot: Pilot[Any]) -> None:
        await opener(pilot)
        lines = screen_lines(pilot.app)
        assert_footer(lines, size[0])
        if size == (60, 20):
            app: Any = pilot.app
            shown, app._message = app._message, Text("")  # the vehicle's message shows
            app.refresh_view()
            await pilot.pause()
            assert_essentials("\n".join(screen_lines(app)), last_message)
            app._message = shown
            app.refresh_view()
            await pilot.pause()

    return before




async def _open_params(pilot: Pilot[Any]) -> None:
    app: Any = pilot.app
    await pilot.press("p")
    for _ in range(40):  # bounded: the screen and its columns
        screen = app.screen
        if isinstance(screen, ParamsScreen) and screen.query_one(DataTable).columns:
            break
        await pilot.pause(0.05)
    else:
        raise AssertionError("the parameter screen did not open")
    # the parameters arrive once the screen is up (opening it with them already there can
    # crash: see tests/gcs/test_params_screen.py::test_open_after_download_does_not_crash)
    app.params = params_screen_client()
    app._message = Text("")  # the start-up note would hide the change line
    await _settle(pilot)


async def _open_tuning(pilot: Pilot[Any]) -> None:
    await pilot.press("t")
    for _ in range(40):
        if isinstance(pilot.app.screen, TuningScreen):
            break
        await pilot.pause(0.05)
    else:
        raise AssertionError("the tuning screen did not open")
    await _settle(pilot)


@pytest.mark.parametrize("size", SIZES, ids=size_id)
def test_params_screen(snap_compare: Any, size: tuple[int, int]) -> None:
    assert snap_compare(fed_app(), terminal_size=size, run_before=checked(_open_params, size))


@pytest.mark.parametrize("size", SIZES, ids=size_id)
def test_tuning_screen_roll_step(
    snap_compare: Any, frozen_tuning_clock: None, size: tuple[int, int]
) -> None:
    app = fed_app()
    app.params = tuning_client()
    feed_roll_step(app)
    assert snap_compare(app, terminal_size=size, run_before=checked(_open_tuning, size))


async def _open_map(pilot: Pilot[Any]) -> None:
    await pilot.press("g")
    for _ in range(40):
        if isinstance(pilot.app.screen, MapScreen):
            break
        await pilot.pause(0.05)
    else:
        raise AssertionError("the map screen did not open")
    await _settle(pilot)


@pytest.mark.parametrize("size", SIZES, ids=size_id)
def test_map_screen(snap_compare: Any, size: tuple[int, int]) -> None:
    """A vehicle on the leg to item 3 of a box mission inside a fence (fed_map_app)."""
    assert snap_compare(fed_map_app(), terminal_size=size, run_before=checked(_open_map, size))


async def _open_wp_list(pilot: Pilot[Any]) -> None:
    app: Any = pilot.app
    app.runner.run_line("wp list")  # as typed on the command line
    await wait_for(pilot, lambda: isinstance(app.screen, MissionListScreen), 2.0, "wp list")
    await _settle(pilot)


@pytest.mark.parametrize("size", SIZES, ids=size_id)
def test_mission_list(snap_compare: Any, size: tuple[int, int]) -> None:
    """``:wp list`` over the flight screen: the box keeps the vehicle line, the message line
    and the footer in view."""
    assert snap_compare(fed_map_app(), terminal_size=size,
                        run_before=checked(_open_wp_list, size))  # fmt: skip
