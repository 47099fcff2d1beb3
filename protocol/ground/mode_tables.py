"""Flight-mode tables for any vehicle the GCS talks to: ArduCopter (and quadpilot, which uses
ArduCopter's numbers), PX4, and whatever a vehicle announces with AVAILABLE_MODES."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

from protocol.modes import MODE_TABLE, FlightMode

MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_MODE_FLAG_AUTO_ENABLED = 4
MAV_MODE_FLAG_GUIDED_ENABLED = 8
MAV_MODE_FLAG_STABILIZE_ENABLED = 16
MAV_MODE_FLAG_MANUAL_INPUT_ENABLED = 64

MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_PX4 = 12

# MAV_TYPE values flown by ArduCopter: quad, coaxial, heli, hexa, octo, tri, dodeca, deca,
# generic multirotor.
MULTIROTOR_TYPES: frozenset[int] = frozenset({2, 3, 4, 13, 14, 15, 29, 35, 43})

MAV_MODE_PROPERTY_ADVANCED = 1
MAV_MODE_PROPERTY_NOT_USER_SELECTABLE = 2

STANDARD_MODE_NAMES: dict[int, str] = {
    1: "POSITION_HOLD",
    2: "ORBIT",
    3: "CRUISE",
    4: "ALTITUDE_HOLD",
    5: "SAFE_RECOVERY",
    6: "MISSION",
    7: "LAND",
    8: "TAKEOFF",
}


@dataclass(frozen=True)
class ModeEntry:
    """One selectable mode: what to show and what to send in SET_MODE / DO_SET_MODE."""

    name: str
    custom_mode: int
    base_mode: int = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    standard_mode: int = 0
    advanced: bool = False
    key: str | None = None  # suggested hotkey


# --- ArduCopter ------------------------------------------------------------------------------

# Full ArduCopter list (pymavlink ardupilotmega COPTER_MODE). Modes quadpilot knows take their
# names from protocol.modes so both tables always agree.
_COPTER_NUMBERS: dict[int, str] = {
    0: "STABILIZE",
    1: "ACRO",
    2: "ALT_HOLD",
    3: "AUTO",
    4: "GUIDED",
    5: "LOITER",
    6: "RTL",
    7: "CIRCLE",
    9: "LAND",
    11: "DRIFT",
    13: "SPORT",
    14: "FLIP",
    15: "AUTOTUNE",
    16: "POSHOLD",
    17: "BRAKE",
    18: "THROW",
    19: "AVOID_ADSB",
    20: "GUIDED_NOGPS",
    21: "SMART_RTL",
    22: "FLOWHOLD",
    23: "FOLLOW",
    24: "ZIGZAG",
    25: "SYSTEMID",
    26: "AUTOROTATE",
    27: "AUTO_RTL",
    28: "TURTLE",
}
_COPTER_NUMBERS.update({int(m): m.name for m in FlightMode})
_COPTER_BASIC = frozenset({int(m) for m in FlightMode} | {7, 17, 21})  # + CIRCLE, BRAKE, SMART_RTL

MAV_TYPE_HELICOPTER = 4
# ArduCopter modes built for some frames only (mode number → the MAV_TYPEs that have it):
# AUTOROTATE (26) is a traditional-helicopter mode ("No such mode 26" on a quad).
COPTER_MODE_TYPES: dict[int, frozenset[int]] = {26: frozenset({MAV_TYPE_HELICOPTER})}

ARDUCOPTER_MODES: tuple[ModeEntry, ...] = tuple(
    ModeEntry(name, number, advanced=number not in _COPTER_BASIC)
    for number, name in sorted(_COPTER_NUMBERS.items())
)

ARDUCOPTER_KEY_ORDER: tuple[str, ...] = (
    "STABILIZE",
    "ALT_HOLD",
    "ACRO",
    "LOITER",
    "POSHOLD",
    "GUIDED",
    "AUTO",
    "RTL",
    "LAND",
)


def quadpilot_modes(implemented_only: bool = False) -> list[ModeEntry]:
    """The modes quadpilot itself knows (protocol.modes), optionally only implemented ones."""
    return [
        ModeEntry(info.mode.name, int(info.mode))
        for info in MODE_TABLE
        if info.implemented or not implemented_only
    ]


# --- PX4 -------------------------------------------------------------------------------------

# px4_custom_mode.h: union { struct { uint16 reserved; uint8 main_mode; uint8 sub_mode; };
# uint32 data; } on a little-endian wire → custom_mode = main_mode << 16 | sub_mode << 24.
PX4_MAIN_MANUAL = 1
PX4_MAIN_ALTCTL = 2
PX4_MAIN_POSCTL = 3
PX4_MAIN_AUTO = 4
PX4_MAIN_ACRO = 5
PX4_MAIN_OFFBOARD = 6
PX4_MAIN_STABILIZED = 7
PX4_MAIN_RATTITUDE = 8  # legacy

PX4_AUTO_READY = 1
PX4_AUTO_TAKEOFF = 2
PX4_AUTO_LOITER = 3
PX4_AUTO_MISSION = 4
PX4_AUTO_RTL = 5
PX4_AUTO_LAND = 6
PX4_AUTO_RTGS = 7  # legacy (now reserved)
PX4_AUTO_FOLLOW_TARGET = 8
PX4_AUTO_PRECLAND = 9


def px4_custom_mode(main_mode: int, sub_mode: int = 0) -> int:
    return ((main_mode & 0xFF) << 16) | ((sub_mode & 0xFF) << 24)


def px4_split(custom_mode: int) -> tuple[int, int]:
    """(main_mode, sub_mode) of a PX4 custom_mode."""
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


def _px4(name: str, main: int, sub: int = 0, advanced: bool = False) -> ModeEntry:
    return ModeEntry(name, px4_custom_mode(main, sub), advanced=advanced)


PX4_MODES: tuple[ModeEntry, ...] = (
    _px4("Manual", PX4_MAIN_MANUAL),
    _px4("Stabilized", PX4_MAIN_STABILIZED),
    _px4("Acro", PX4_MAIN_ACRO),
    _px4("Rattitude", PX4_MAIN_RATTITUDE, advanced=True),
    _px4("Altitude", PX4_MAIN_ALTCTL),
    _px4("Position", PX4_MAIN_POSCTL),
    _px4("Offboard", PX4_MAIN_OFFBOARD, advanced=True),
    _px4("Ready", PX4_MAIN_AUTO, PX4_AUTO_READY, advanced=True),
    _px4("Takeoff", PX4_MAIN_AUTO, PX4_AUTO_TAKEOFF),
    _px4("Hold", PX4_MAIN_AUTO, PX4_AUTO_LOITER),
    _px4("Mission", PX4_MAIN_AUTO, PX4_AUTO_MISSION),
    _px4("Return", PX4_MAIN_AUTO, PX4_AUTO_RTL),
    _px4("Land", PX4_MAIN_AUTO, PX4_AUTO_LAND),
    _px4("Return to Groundstation", PX4_MAIN_AUTO, PX4_AUTO_RTGS, advanced=True),
    _px4("Follow Me", PX4_MAIN_AUTO, PX4_AUTO_FOLLOW_TARGET, advanced=True),
    _px4("Precision Land", PX4_MAIN_AUTO, PX4_AUTO_PRECLAND, advanced=True),
)

PX4_KEY_ORDER: tuple[str, ...] = (
    "Position",
    "Altitude",
    "Manual",
    "Stabilized",
    "Hold",
    "Mission",
    "Return",
    "Land",
    "Takeoff",
)


# --- lookup ----------------------------------------------------------------------------------


def table_for(autopilot: int, vehicle_type: int) -> list[ModeEntry]:
    """The known mode table for a HEARTBEAT's (autopilot, type); [] when none is known. Used
    when the vehicle does not list its modes (AVAILABLE_MODES): ArduCopter builds a mode only
    for the frames that fly it, so the table leaves out what the type cannot have."""
    if autopilot == MAV_AUTOPILOT_ARDUPILOTMEGA and vehicle_type in MULTIROTOR_TYPES:
        return [e for e in ARDUCOPTER_MODES
                if vehicle_type in COPTER_MODE_TYPES.get(e.custom_mode, MULTIROTOR_TYPES)]  # fmt: skip
    if autopilot == MAV_AUTOPILOT_PX4:
        return list(PX4_MODES)
    return []


def flag_mode_name(base_mode: int) -> str:
    """A name from the MAV_MODE_FLAG bits alone (vehicles without custom modes)."""
    if base_mode & MAV_MODE_FLAG_AUTO_ENABLED:
        return "AUTO"
    if base_mode & MAV_MODE_FLAG_GUIDED_ENABLED:
        return "GUIDED"
    if base_mode & MAV_MODE_FLAG_STABILIZE_ENABLED:
        return "STABILIZE"
    if base_mode & MAV_MODE_FLAG_MANUAL_INPUT_ENABLED:
        return "MANUAL"
    return "—"


def mode_name(
    autopilot: int,
    vehicle_type: int,
    custom_mode: int,
    base_mode: int = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
) -> str:
    """Display name of a HEARTBEAT's mode: from the table, else ``MODE(n)`` (PX4:
    ``MODE(0x…)``, since its numbers are bit fields), else from the base_mode flags when the
    custom-mode flag is clear."""
    if not base_mode & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        return flag_mode_name(base_mode)
    for entry in table_for(autopilot, vehicle_type):
        if entry.custom_mode == custom_mode:
            return entry.name
    if autopilot == MAV_AUTOPILOT_PX4:
        return f"MODE(0x{custom_mode:08X})"
    return f"MODE({custom_mode})"


def find_mode(entries: Iterable[ModeEntry], name: str) -> ModeEntry | None:
    """The entry called ``name`` (case-, space-, '-' and '_'-insensitive), or None."""

    def norm(s: str) -> str:
        return s.strip().upper().replace("-", "").replace("_", "").replace(" ", "")

    want = norm(name)
    return next((e for e in entries if norm(e.name) == want), None)


# --- AVAILABLE_MODES -------------------------------------------------------------------------


def c_text(raw: object) -> str:
    """A MAVLink ``char[]`` field as text: bytes decoded as UTF-8, cut at the first NUL."""
    if raw is None:
        return ""
    if isinstance(raw, bytes | bytearray):
        raw = raw.decode("utf-8", "replace")
    return str(raw).split("\x00", 1)[0]


@dataclass(frozen=True)
class _AvailableMode:
    standard_mode: int
    custom_mode: int
    properties: int
    name: str


@dataclass
class AvailableModes:
    """Collects a vehicle's AVAILABLE_MODES messages (one per mode, ``mode_index`` 1-based)."""

    number_modes: int = 0
    monitor_seq: int | None = None
    _by_index: dict[int, _AvailableMode] = field(default_factory=dict)

    def reset(self) -> None:
        self.number_modes = 0
        self._by_index.clear()

    def on_monitor(self, seq: int) -> bool:
        """Feed AVAILABLE_MODES_MONITOR.seq; True (and a reset) when the set changed."""
        changed = self.monitor_seq is not None and seq != self.monitor_seq
        self.monitor_seq = seq
        if changed:
            self.reset()
        return changed

    def add(self, msg: Any) -> None:
        """Take one AVAILABLE_MODES (any object with its fields); bad indices are ignored."""
        number = int(msg.number_modes)
        index = int(msg.mode_index)
        if number != self.number_modes:
            self.reset()
            self.number_modes = number
        if not 1 <= index <= number:
            return
        self._by_index[index] = _AvailableMode(
            int(msg.standard_mode),
            int(msg.custom_mode),
            int(msg.properties),
            c_text(msg.mode_name).strip(),
        )

    @property
    def complete(self) -> bool:
        return self.number_modes > 0 and len(self._by_index) == self.number_modes

    def missing(self) -> list[int]:
        """Indices still to request (MAV_CMD_REQUEST_MESSAGE param2)."""
        return [i for i in range(1, self.number_modes + 1) if i not in self._by_index]

    def entries(self) -> list[ModeEntry]:
        """Received modes in index order, without those not selectable by the user."""
        out: list[ModeEntry] = []
        for index in sorted(self._by_index):
            m = self._by_index[index]
            if m.properties & MAV_MODE_PROPERTY_NOT_USER_SELECTABLE:
                continue
            name = m.name or STANDARD_MODE_NAMES.get(m.standard_mode, f"MODE({m.custom_mode})")
            out.append(
                ModeEntry(
                    name,
                    m.custom_mode,
                    standard_mode=m.standard_mode,
                    advanced=bool(m.properties & MAV_MODE_PROPERTY_ADVANCED),
                )
            )
        return out


# --- hotkeys ---------------------------------------------------------------------------------

_KEY_ORDERS: tuple[tuple[str, ...], ...] = (
    tuple(n.upper() for n in ARDUCOPTER_KEY_ORDER),
    tuple(n.upper() for n in PX4_KEY_ORDER),
)


def assign_keys(entries: Sequence[ModeEntry]) -> list[ModeEntry]:
    """Entries with hotkeys '1'..'9' on the first nine, the rest with none.

    Order (also the order returned): the well-known modes (ArduCopter: STABILIZE, ALT_HOLD,
    ACRO, LOITER, POSHOLD, GUIDED, AUTO, RTL, LAND; PX4: Position, Altitude, …), then the other
    non-advanced modes, then advanced ones, each group keeping its input order."""

    names = {e.name.upper() for e in entries}
    key_order = max(_KEY_ORDERS, key=lambda order: len(names.intersection(order)))

    def rank(item: tuple[int, ModeEntry]) -> tuple[int, int]:
        i, e = item
        upper = e.name.upper()
        if upper in key_order:
            return 0, key_order.index(upper)
        return (2 if e.advanced else 1), i

    ordered = [e for _, e in sorted(enumerate(entries), key=rank)]
    return [replace(e, key=str(i + 1) if i < 9 else None) for i, e in enumerate(ordered)]
