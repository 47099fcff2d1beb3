import math

import pytest

from autopilot.params import (
    PAPER_TABLE6,
    ParamDecl,
    ParamRegistry,
    all_declarations,
    make_registry,
    read_parm,
)


def test_every_declaration_is_well_formed_and_unique():
    decls = all_declarations()
    names = [d.name for d in decls]
    assert len(names) == len(set(names))
    for d in decls:
        assert len(d.name) <= 16
        assert d.min <= d.default <= d.max
        assert d.description
        assert d.check(d.default) is None


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, 1e9, -1e9])
def test_set_refuses_garbage_and_keeps_old_value(bad):
    reg = make_registry()
    old = reg["RAT_RLL_P"]
    r = reg.set("RAT_RLL_P", bad)
    assert not r.ok and r.value == old and r.reason
    assert reg["RAT_RLL_P"] == old


def test_unknown_and_non_integer_refused():
    reg = make_registry()
    r = reg.set("NO_SUCH_PARAM", 1.0)
    assert not r.ok and "unknown" in r.reason
    r = reg.set("FLTMODE1", 1.5)
    assert not r.ok and "whole" in r.reason
    assert not reg.set("RAT_RLL_P", "1").ok  # type: ignore[arg-type]


def test_listener_sees_accepted_changes_only():
    reg = make_registry()
    seen = []
    reg.subscribe(lambda n, v: seen.append((n, v)))
    reg.set("RAT_RLL_P", 1.0)
    reg.set("RAT_RLL_P", math.nan)
    assert seen == [("RAT_RLL_P", 1.0)]


def test_names_are_fixed_and_indexed():
    reg = make_registry()
    names = reg.names()
    assert list(names) == sorted(names)
    assert all(reg.index(n) == i for i, n in enumerate(names))


def test_paper_preset_is_table6_verbatim():
    reg = make_registry("paper-table6")
    for name, value in PAPER_TABLE6.items():
        assert reg[name] == pytest.approx(value)
    assert reg["RAT_YAW_I"] == 0.0
    with pytest.raises(KeyError):
        make_registry("no-such-preset")


def test_parm_round_trip_and_bad_lines(tmp_path):
    reg = make_registry()
    reg.set("RAT_RLL_P", 1.234)
    reg.set("FLTMODE2", 1)
    path = tmp_path / "sub" / "params-1.parm"
    reg.save_parm(path)
    assert not list(path.parent.glob("*.tmp"))
    other = make_registry()
    assert other.load_parm(path) == []
    assert other.as_dict() == reg.as_dict()
    path.write_text("# comment\nRAT_RLL_P 2.5\nRAT_PIT_P,notnum\nGARBAGE\nRAT_YAW_P nan\nX_Y 1\n")
    errors = other.load_parm(path)
    assert other["RAT_RLL_P"] == 2.5
    assert other["RAT_YAW_P"] == reg["RAT_YAW_P"]
    assert len(errors) == 4


def test_missing_file_is_a_clear_error(tmp_path):
    with pytest.raises(FileNotFoundError, match="not found"):
        read_parm(tmp_path / "nope.parm")


def test_declaration_validation():
    with pytest.raises(ValueError):
        ParamDecl("lower_case", 0, 0, 1, "", "x")
    with pytest.raises(ValueError):
        ParamDecl("A_VERY_LONG_NAME_X", 0, 0, 1, "", "x")
    with pytest.raises(ValueError):
        ParamDecl("OUT_OF_RANGE", 2, 0, 1, "", "x")
    with pytest.raises(ValueError):
        ParamRegistry([ParamDecl("DUP", 0, 0, 1, "", "x"), ParamDecl("DUP", 0, 0, 1, "", "x")])
