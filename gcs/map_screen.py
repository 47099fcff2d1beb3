"""The map screen: the mission map (:mod:`gcs.widgets.map`) of the selected vehicle, with the
link line, a line of what it is doing (mode, height, the item it flies to and how far, home),
the message line (transfer progress, results) and the ":" command line, so ``:wp load``,
``:guided`` and the rest run while the map is watched. The flight keys (arm, modes, sticks)
are the app's and work here too; the map's own: ``+``/``-`` zoom, ``f`` follow the vehicle /
centre on home, ``z`` fit everything, ``g`` or ``esc`` back to the flight screen.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, ClassVar

from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.screen import Screen
from textual.widgets import Input

from gcs.flight_screen import FlightScreen, last_message, vehicle_line
from gcs.layout import TooSmall
from gcs.widgets.footer import KeyFooter
from gcs.widgets.map import MapScene, MissionMap, Viewport
from gcs.widgets.map_geometry import Projection, distance_label, known, waypoints
from gcs.widgets.panel import TextPanel
from gcs.widgets.typed_input import TypedInput
from protocol.ground.state import GroundState, VehicleView
from protocol.mission import FENCE, MISSION, RALLY

if TYPE_CHECKING:
    from protocol.ground.param_client import ParamClient

FENCE_TYPE_ALT_MAX = 1  # FENCE_TYPE bits (ArduPilot's): 1 ceiling, 2 circle, 4 polygons
FENCE_TYPE_CIRCLE = 2


def _param(params: ParamClient | None, name: str) -> float:
    p = params.get(name) if params is not None else None
    return float(p.value) if p is not None else math.nan


def fence_params(params: ParamClient | None) -> tuple[float, float, bool | None]:
    """(FENCE_RADIUS m, FENCE_ALT_MAX m, FENCE_ENABLE) as the vehicle reports them; NaN /
    None for what it does not have; FENCE_TYPE, when there, says which of the two apply."""
    radius, ceiling = _param(params, "FENCE_RADIUS"), _param(params, "FENCE_ALT_MAX")
    kind, enable = _param(params, "FENCE_TYPE"), _param(params, "FENCE_ENABLE")
    if math.isfinite(kind):
        radius = radius if int(kind) & FENCE_TYPE_CIRCLE else math.nan
        ceiling = ceiling if int(kind) & FENCE_TYPE_ALT_MAX else math.nan
    return radius, ceiling, (bool(enable) if math.isfinite(enable) else None)


def scene_for(v: VehicleView | None, params: ParamClient | None = None) -> MapScene:
    """What the map shows of ``v``: home from HOME_POSITION, else item 0 of its mission."""
    if v is None:
        return MapScene()
    nav = v.nav
    mission = tuple(nav.lists[MISSION])
    home = nav.home
    if home is None and mission and known((mission[0].lat_deg, mission[0].lon_deg)):
        home = (mission[0].lat_deg, mission[0].lon_deg)
    radius, ceiling, enabled = fence_params(params)
    return MapScene(
        vehicle=nav.position, heading_deg=v.heading_deg, home=home, track=tuple(nav.track),
        mission=mission, current_seq=nav.mission_seq, fence=tuple(nav.lists[FENCE]),
        rally=tuple(nav.lists[RALLY]), fence_radius_m=radius, fence_ceiling_m=ceiling,
        fence_enabled=enabled,
        guided_target=nav.guided_target if v.mode_name == "GUIDED" else None,
    )  # fmt: skip


def _metres_between(a: tuple[float, float], b: tuple[float, float]) -> float:
    east, north = Projection(a, 1.0, 0, 0).metres(b)
    return math.hypot(east, north)


def map_info(v: VehicleView | None, scene: MapScene, follow: bool, view: Viewport | None) -> Text:
    """One line: the target item and its distance, home, the view (armed, mode, height: the
    line above, :func:`gcs.flight_screen.vehicle_line`)."""
    t = Text()
    if v is None:
        t.append("waiting for a heartbeat…", style="yellow")
        return t
    targets = dict(waypoints(scene.mission))
    seq = scene.current_seq
    if seq in targets:
        t.append("→ wp ")
        t.append(f"{seq}", style="reverse bold")
        if known(scene.vehicle):
            t.append(f" {distance_label(round(_metres_between(scene.vehicle, targets[seq])))}")  # type: ignore[arg-type]
    elif scene.mission:
        t.append(f"{len(scene.mission) - 1} items")
    if not known(scene.vehicle):
        t.append(" · no GPS", style="yellow")
    elif known(scene.home):
        t.append(f" · home {distance_label(round(_metres_between(scene.vehicle, scene.home)))}")  # type: ignore[arg-type]
    t.append(" · follow" if follow else " · home", style="dim")
    if view is not None:
        t.append(f" {distance_label(view.scale_m_per_cell)}/col", style="dim")
    return t[3:] if t.plain.startswith(" · ") else t


class MapScreen(Screen):
    """See module."""

    AUTO_FOCUS = ""  # nothing focused: the keys go to the map's and the app's bindings
    DEFAULT_CSS = """
    MapScreen { layout: vertical; }
    MapScreen #vehicle { height: 1; background: $boost; }
    MapScreen #mapinfo { height: 1; }
    MapScreen #map { height: 1fr; }
    MapScreen #message { height: 1; color: $warning; }
    MapScreen #cmdline { height: 1; border: none; display: none; }
    MapScreen #cmdline.open { display: block; }
    """
    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("plus,equals_sign", "zoom(1)", "zoom", key_display="+/-"),
        Binding("minus", "zoom(-1)", "zoom", show=False),
        Binding("f", "follow", "follow"),
        Binding("z", "fit", "fit"),
        Binding("g,escape", "back", "back", key_display="g"),
    ]

    def compose(self) -> ComposeResult:
        yield TextPanel(id="vehicle")
        yield TextPanel(id="mapinfo")
        yield MissionMap(id="map")
        yield TextPanel(id="message")
        yield TypedInput(placeholder=": command (help lists them, esc closes)", id="cmdline")
        yield KeyFooter()
        yield TooSmall()

    @property
    def map(self) -> MissionMap:
        return self.query_one(MissionMap)

    def update_view(self, state: GroundState, url: str, status: str, sticks: tuple, now_s: float,
                    message: Text | str) -> None:  # fmt: skip
        """Copy what the map shows from ``state`` (the caller holds the link's lock)."""
        if not self.is_mounted or not self.query("#mapinfo"):
            return  # being torn down
        v = state.vehicle
        scene = scene_for(v, getattr(self.app, "params", None))
        m = self.map
        m.show(scene)
        self.query_one("#vehicle", TextPanel).update(vehicle_line(state, url, status, now_s))
        self.query_one("#mapinfo", TextPanel).update(map_info(v, scene, m.follow, m.viewport()))
        shown = last_message(message, state, FlightScreen.stamp)
        self.query_one("#message", TextPanel).update(shown)

    def on_mission_map_picked(self, event: MissionMap.Picked) -> None:
        """A click on the map: a ``:guided`` to that point, at the height flown now (10 m on
        the ground), typed on the command line for the operator to check and send (Enter)."""
        link = self.app.link  # type: ignore[attr-defined]
        with link.lock:
            v = link.state.vehicle
            alt_m = v.alt_m if v is not None else math.nan
        alt = alt_m if math.isfinite(alt_m) and alt_m > 2.0 else 10.0
        self.app.open_command_line(  # type: ignore[attr-defined]
            f"guided {event.lat_deg:.7f} {event.lon_deg:.7f} {alt:.0f}"
        )

    def action_zoom(self, steps: int) -> None:
        self.map.zoom(steps)

    def action_fit(self) -> None:
        self.map.fit()

    def action_follow(self) -> None:
        follow = self.map.toggle_follow()
        self.app.say("map: following the vehicle" if follow else "map: centred on home")  # type: ignore[attr-defined]

    def action_back(self) -> None:
        box = self.query_one("#cmdline", Input)
        if box.has_class("open") or self.focused is box:  # esc closes the command line first
            box.remove_class("open")
            self.set_focus(None)
            return
        self.app.pop_screen()
