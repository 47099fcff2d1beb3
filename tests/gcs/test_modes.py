"""protocol.ground.mode_tables: ArduCopter / PX4 tables, names, AVAILABLE_MODES collection, hotkeys."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from protocol.ground.mode_tables import (
    ARDUCOPTER_MODES,
    PX4_MODES,
    AvailableModes,
    ModeEntry,
    assign_keys,
    find_mode,
    mode_name,
    px4_custom_mode,
    px4_split,
    quadpilot_modes,
    table_for,
)
from protocol.link import mavutil  # MAVLink 2, ardupilotmega dialect
from protocol.modes import MODE_TABLE, FlightMode

mavlink2 = mavutil.mavlink

APM, PX4, GENERIC = 3, 12, 8
QUAD, HEXA, PLANE, ROVER = 2, 13, 1, 10


def test_arducopter_table_matches_pymavlink() -> None:
    enum = mavlink2.enums["COPTER_MODE"]
    expected = {
        k: v.name.removeprefix("COPTER_MODE_")
        for k, v in enum.items()
        if not v.name.endswith("END")
    }
    ours = {e.custom_mode: e.name for e in ARDUCOPTER_MODES}
    assert ours == expected
    for number, name in ours.items():
        assert mavutil.mode_mapping_acm[number] == name
    assert len({e.name for e in ARDUCOPTER_MODES}) == len(ARDUCOPTER_MODES)
    assert all(e.base_mode == 1 and e.key is None for e in ARDUCOPTER_MODES)


def test_arducopter_agrees_with_protocol_modes() -> None:
    by_number = {e.custom_mode: e for e in ARDUCOPTER_MODES}
    for info in MODE_TABLE:
        assert by_number[int(info.mode)].name == info.mode.name
        assert not by_number[int(info.mode)].advanced
    assert [e.name for e in quadpilot_modes()] == [i.mode.name for i in MODE_TABLE]
    implemented = quadpilot_modes(implemented_only=True)
    assert {e.name for e in implemented} == {i.mode.name for i in MODE_TABLE if i.implemented}
    assert "STABILIZE" in {e.name for e in implemented}


def test_table_for() -> None:
    not_heli = [e for e in ARDUCOPTER_MODES if e.name != "AUTOROTATE"]
    assert table_for(APM, QUAD) == not_heli  # no helicopter modes on a quad
    assert table_for(APM, HEXA) == not_heli
    assert table_for(APM, 4) == list(ARDUCOPTER_MODES)  # MAV_TYPE_HELICOPTER: it has them all
    assert table_for(PX4, QUAD) == list(PX4_MODES)
    assert table_for(PX4, PLANE) == list(PX4_MODES)
    assert table_for(APM, ROVER) == []
    assert table_for(GENERIC, QUAD) == []


@pytest.mark.parametrize(
    ("name", "main", "sub", "pymav"),
    [
        ("Position", 3, 0, "POSCTL"),
        ("Mission", 4, 4, "MISSION"),
        ("Hold", 4, 3, "LOITER"),
        ("Return", 4, 5, "RTL"),
        ("Land", 4, 6, "LAND"),
        ("Takeoff", 4, 2, "TAKEOFF"),
        ("Altitude", 2, 0, "ALTCTL"),
        ("Manual", 1, 0, "MANUAL"),
        ("Stabilized", 7, 0, "STABILIZED"),
        ("Acro", 5, 0, "ACRO"),
        ("Offboard", 6, 0, "OFFBOARD"),
    ],
)
def test_px4_encoding_round_trip(name: str, main: int, sub: int, pymav: str) -> None:
    entry = find_mode(PX4_MODES, name)
    assert entry is not None
    assert entry.custom_mode == (main << 16) | (sub << 24) == px4_custom_mode(main, sub)
    assert px4_split(entry.custom_mode) == (main, sub)
    assert mode_name(PX4, QUAD, entry.custom_mode) == name
    assert mavutil.interpret_px4_mode(entry.base_mode, entry.custom_mode) == pymav
    _, pm_main, pm_sub = mavutil.px4_map[pymav]
    assert (pm_main, pm_sub) == (main, sub)


def test_px4_known_values() -> None:
    assert px4_custom_mode(3) == 0x0003_0000
    assert px4_custom_mode(4, 4) == 0x0404_0000
    assert len({e.custom_mode for e in PX4_MODES}) == len(PX4_MODES)


def test_unknown_numbers() -> None:
    assert mode_name(APM, QUAD, 12) == "MODE(12)"
    assert mode_name(APM, QUAD, 99) == "MODE(99)"
    assert mode_name(PX4, QUAD, px4_custom_mode(4, 42)) == "MODE(0x2A040000)"
    assert mode_name(PX4, QUAD, px4_custom_mode(77)) == "MODE(0x004D0000)"
    assert mode_name(GENERIC, QUAD, 5) == "MODE(5)"


def test_known_arducopter_names() -> None:
    assert mode_name(APM, QUAD, 0) == "STABILIZE"
    assert mode_name(APM, QUAD, 2, base_mode=1 | 128) == "ALT_HOLD"  # armed bit ignored
    assert mode_name(APM, QUAD, int(FlightMode.POSHOLD)) == "POSHOLD"
    assert mode_name(APM, QUAD, 28) == "TURTLE"


def test_names_from_base_mode_flags() -> None:
    assert mode_name(GENERIC, QUAD, 0, base_mode=64) == "MANUAL"
    assert mode_name(GENERIC, QUAD, 0, base_mode=80) == "STABILIZE"
    assert mode_name(GENERIC, QUAD, 0, base_mode=88) == "GUIDED"
    assert mode_name(GENERIC, QUAD, 0, base_mode=92 | 128) == "AUTO"
    assert mode_name(GENERIC, QUAD, 0, base_mode=0) == "—"
    assert mode_name(APM, QUAD, 3, base_mode=0) == "—"


def test_find_mode() -> None:
    assert find_mode(ARDUCOPTER_MODES, "alt-hold") == ARDUCOPTER_MODES[2]
    assert find_mode(PX4_MODES, "follow me") is not None
    assert find_mode(PX4_MODES, "nope") is None


def _am(index: int, number: int, name: str | bytes, custom: int, props: int = 0, std: int = 0):
    return SimpleNamespace(
        number_modes=number,
        mode_index=index,
        standard_mode=std,
        custom_mode=custom,
        properties=props,
        mode_name=name,
    )


def test_available_modes_collects_in_index_order() -> None:
    am = AvailableModes()
    assert not am.complete and am.entries() == []
    am.add(_am(3, 4, b"Hidden\x00\x00\x00", 30, props=2))
    am.add(_am(2, 4, "Loiter\x00", 20, props=1))
    assert not am.complete and am.missing() == [1, 4]
    am.add(_am(1, 4, b"Manual" + b"\x00" * 29, 10))
    am.add(_am(4, 4, "", 40, std=7))
    am.add(_am(9, 4, "out of range", 90))  # ignored
    am.add(_am(0, 4, "zero", 0))  # ignored: 1-based
    assert am.complete and am.missing() == []
    assert am.entries() == [
        ModeEntry("Manual", 10),
        ModeEntry("Loiter", 20, advanced=True),
        ModeEntry("LAND", 40, standard_mode=7),
    ]


def test_available_modes_reset_on_monitor_seq_change() -> None:
    am = AvailableModes()
    assert am.on_monitor(5) is False
    am.add(_am(1, 1, "A", 1))
    assert am.complete
    assert am.on_monitor(5) is False and am.complete
    assert am.on_monitor(6) is True
    assert not am.complete and am.entries() == []
    am.add(_am(1, 2, "A", 1))
    am.add(_am(1, 3, "B", 2))  # number_modes changed: start over
    assert am.number_modes == 3 and [e.name for e in am.entries()] == ["B"]
    am.reset()
    assert am.number_modes == 0 and not am.complete


def test_assign_keys_arducopter() -> None:
    keyed = assign_keys(ARDUCOPTER_MODES)
    assert len(keyed) == len(ARDUCOPTER_MODES)
    assert [(e.key, e.name) for e in keyed[:9]] == [
        ("1", "STABILIZE"),
        ("2", "ALT_HOLD"),
        ("3", "ACRO"),
        ("4", "LOITER"),
        ("5", "POSHOLD"),
        ("6", "GUIDED"),
        ("7", "AUTO"),
        ("8", "RTL"),
        ("9", "LAND"),
    ]
    assert all(e.key is None for e in keyed[9:])
    assert [e.name for e in keyed[9:12]] == ["CIRCLE", "BRAKE", "SMART_RTL"]
    assert assign_keys(list(reversed(ARDUCOPTER_MODES)))[:9] == keyed[:9]


def test_assign_keys_px4_and_generic() -> None:
    keyed = assign_keys(PX4_MODES)
    assert [e.name for e in keyed[:3]] == ["Position", "Altitude", "Manual"]
    assert keyed[8].name == "Takeoff" and keyed[8].key == "9"
    few = assign_keys([ModeEntry("B", 2, advanced=True), ModeEntry("A", 1)])
    assert [(e.name, e.key) for e in few] == [("A", "1"), ("B", "2")]
    assert assign_keys([]) == []
