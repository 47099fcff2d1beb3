"""gcs.cmdline: every verb, good and bad, plus HELP and completion."""

from __future__ import annotations

import pytest

from gcs.cmdline import (
    HELP,
    VERBS,
    Arm,
    Disarm,
    Help,
    Land,
    Link,
    ListModes,
    ParamDiff,
    ParamFetch,
    ParamLoad,
    ParamSave,
    ParamSet,
    ParamShow,
    ParamUndo,
    ParseError,
    Push,
    Quit,
    Rate,
    Rtl,
    SetMode,
    ShowLog,
    Step,
    Sticks,
    Takeoff,
    Throttle,
    Tune,
    Vehicle,
    Wind,
    complete,
    parse,
)
from gcs.cmdline_nav import (
    FenceClear,
    FenceList,
    FenceLoad,
    Guided,
    WpClear,
    WpList,
    WpLoad,
    WpSet,
)
from gcs.cmdline_replay import Pause, Seek, Speed
from gcs.cmdline_signing import (
    SigningKey,
    SigningOff,
    SigningPassphrase,
    SigningRemove,
    SigningSetup,
    SigningStatus,
)
from gcs.cmdline_sim import SimFault

GOOD = [
    ("arm", Arm()),
    ("arm throttle", Arm()),
    ("arm force", Arm(force=True)),
    ("ARM throttle force", Arm(force=True)),
    (":arm", Arm()),
    ("disarm", Disarm()),
    ("disarm force", Disarm(force=True)),
    ("mode loiter", SetMode("LOITER")),
    ("mode Alt_Hold", SetMode("ALT_HOLD")),
    ("mode", ListModes()),
    ("param set atc_rat_rll_p 0.15", ParamSet("ATC_RAT_RLL_P", 0.15)),
    ("param set ARMING_CHECK -1", ParamSet("ARMING_CHECK", -1.0)),
    ("param set X 1e3", ParamSet("X", 1000.0)),
    ("param show", ParamShow("*")),
    ("param show atc_*", ParamShow("ATC_*")),
    ("param fetch", ParamFetch()),
    ("param fetch mot_spin_min", ParamFetch("MOT_SPIN_MIN")),
    ("param load tune.parm", ParamLoad("tune.parm")),
    ('param save "my dir/x.parm"', ParamSave("my dir/x.parm")),
    ("param diff", ParamDiff()),
    ("param undo", ParamUndo()),
    ("push", Push(1.0, 0.0, 0.1)),
    ("push -2", Push(-2.0, 0.0, 0.1)),
    ("push 0.5 3", Push(0.5, 3.0, 0.1)),
    ("push 0 5 0.3", Push(0.0, 5.0, 0.3)),
    ("wind 5", Wind(5.0)),
    ("wind 5 270", Wind(5.0, 270.0)),
    ("wind 5 -90 2.5", Wind(5.0, 270.0, 2.5)),
    ("sim radio off", SimFault("radio", 1.0)),
    ("sim GPS on", SimFault("gps", 0.0)),
    ("sim battery 4", SimFault("battery", 4.0)),
    ("takeoff", Takeoff()),
    ("takeoff 10", Takeoff(10.0)),
    ("land", Land()),
    ("rtl", Rtl()),
    ("sticks on", Sticks("on")),
    ("sticks OFF", Sticks("off")),
    ("sticks release", Sticks("release")),
    ("throttle 0", Throttle(0.0)),
    ("throttle 55.5", Throttle(55.5)),
    ("throttle 100%", Throttle(100.0)),
    ("rate attitude 50", Rate("ATTITUDE", 50.0)),
    ("rate GLOBAL_POSITION_INT 0", Rate("GLOBAL_POSITION_INT", 0.0)),
    ("vehicle 1", Vehicle(1)),
    ("vehicle 255", Vehicle(255)),
    ("link", Link()),
    ("link udpin:0.0.0.0:14550", Link("udpin:0.0.0.0:14550")),
    ("link /dev/ttyACM0,115200", Link("/dev/ttyACM0,115200")),
    ("tune roll", Tune("roll")),
    ("tune Pitch", Tune("pitch")),
    ("tune yaw", Tune("yaw")),
    ("step", Step()),
    ("step -5", Step(-5.0)),
    ("log", ShowLog()),
    ("help", Help()),
    ("help param", Help("param")),
    ("quit", Quit()),
    ("  quit  ", Quit()),
    ("wp load box.waypoints", WpLoad("box.waypoints")),
    ('wp LOAD "my dir/box.plan"', WpLoad("my dir/box.plan")),
    ("wp list", WpList()),
    ("wp clear", WpClear()),
    ("wp set 3", WpSet(3)),
    ("wp set 0", WpSet(0)),
    ("fence load f.waypoints", FenceLoad("f.waypoints")),
    ("fence list", FenceList()),
    ("fence clear", FenceClear()),
    ("guided 47.398 8.546 20", Guided(47.398, 8.546, 20.0)),
    ("guided -33.86 151.21 5.5", Guided(-33.86, 151.21, 5.5)),
    ("seek 12:34", Seek("to", 754.0)),
    ("seek 1:02:03.5", Seek("to", 3723.5)),
    ("seek 75:00", Seek("to", 4500.0)),
    ("seek 42.5", Seek("to", 42.5)),
    ("seek +10", Seek("by", 10.0)),
    ("seek -2.5", Seek("by", -2.5)),
    ("seek @14:03:27", Seek("clock", 14 * 3600 + 3 * 60 + 27.0)),
    ("seek next mode", Seek("mode")),
    ("seek NEXT Text", Seek("text")),
    ("seek start", Seek("to", 0.0)),
    ("seek end", Seek("to", float("inf"))),
    ("speed 2", Speed(2.0)),
    ("speed 0.5x", Speed(0.5)),
    ("speed max", Speed(0.0)),
    ("pause", Pause()),
    ("signing", SigningStatus()),
    ("signing setup s3cret", SigningSetup("s3cret")),
    ("signing SETUP 'two words'", SigningSetup("two words")),
    ("signing key ~/k.key", SigningKey("~/k.key")),
    ("signing passphrase s3cret", SigningPassphrase("s3cret")),
    ("signing off", SigningOff()),
    ("signing remove", SigningRemove()),
]


@pytest.mark.parametrize(("line", "action"), GOOD)
def test_good(line: str, action: object) -> None:
    assert parse(line) == action


BAD = [
    ("wp", "expected: wp load FILE | list | clear | set N"),
    ("wp load", "expected: wp load FILE"),
    ("wp load a b", "unexpected 'b'"),
    ("wp list all", "unexpected 'all'"),
    ("wp set", "expected: wp set N"),
    ("wp set -1", "N must be a mission item number"),
    ("wp set three", "N must be a mission item number"),
    ("wp frob", "wp: unknown sub-command 'frob'; expected load|list|clear|set"),
    ("fence set 1", "fence: unknown sub-command 'set'"),
    ("fence clear now", "unexpected 'now'"),
    ("guided 47 8", "expected: guided LAT LON ALT_M"),
    ("guided 91 8 10", "LAT must be −90..90"),
    ("guided 47 181 10", "LON must be −180..180"),
    ("guided 47 8 0", "ALT_M (above home) must be > 0"),
    ("guided 47 8 nan", "ALT_M is not a number"),
    ("guided north 8 10", "LAT must be a number"),
    ("", "empty"),
    ("   ", "empty"),
    ("fly", "unknown command 'fly'"),
    ("moed x", "did you mean 'mode'"),
    ('arm "', "cannot split"),
    ("arm now", "arm [throttle] [force]"),
    ("arm force force", "unexpected"),
    ("disarm now", "disarm [force]"),
    ("disarm force x", "disarm [force]"),
    ("mode loiter now", "unexpected 'now'"),
    ("param", "param set NAME VALUE"),
    ("param frob", "unknown sub-command 'frob'"),
    ("param set", "expected: param set NAME VALUE"),
    ("param set X", "expected: param set NAME VALUE"),
    ("param set X abc", "param set NAME VALUE: VALUE must be a number, got 'abc'"),
    ("param set X nan", "not a number"),
    ("param set X inf", "not a number"),
    ("param set X 1 2", "unexpected '2'"),
    ("param set WAY_TOO_LONG_PARAM_NAME 1", "NAME must be up to 16"),
    ("param set BAD-NAME 1", "NAME must be"),
    ("param show a b", "unexpected 'b'"),
    ("param fetch A B", "unexpected 'B'"),
    ("param load", "expected: param load FILE"),
    ("param save a b", "unexpected 'b'"),
    ("param diff x", "unexpected 'x'"),
    ("param undo x", "unexpected 'x'"),
    ("push x", "ROLL_NM must be a number"),
    ("push 1 y", "FORCE_N must be a number"),
    ("push 1 2 0", "DURATION_S must be > 0"),
    ("push 1 2 3 4", "unexpected '4'"),
    ("wind", "expected: wind SPEED_MPS"),
    ("wind -1", "speeds must be >= 0"),
    ("wind 5 10 -1", "speeds must be >= 0"),
    ("wind 5 north", "DIR_DEG must be a number"),
    ("wind 1 2 3 4", "unexpected '4'"),
    ("takeoff 0", "ALT_M must be > 0"),
    ("takeoff high", "ALT_M must be a number"),
    ("takeoff 1 2", "unexpected '2'"),
    ("land now", "unexpected 'now'"),
    ("rtl 1", "unexpected '1'"),
    ("sticks", "expected: sticks on|off|release"),
    ("sticks maybe", "sticks on|off|release: got 'maybe'"),
    ("sticks on off", "unexpected 'off'"),
    ("throttle", "expected: throttle PCT"),
    ("throttle 101", "PCT must be 0..100"),
    ("throttle -1", "PCT must be 0..100"),
    ("throttle half", "PCT must be a number"),
    ("throttle nan", "not a number"),
    ("rate ATTITUDE", "expected: rate NAME HZ"),
    ("rate 123 5", "NAME must be a MAVLink message name"),
    ("rate ATTITUDE fast", "HZ must be a number"),
    ("rate ATTITUDE -1", "HZ must be >= 0"),
    ("vehicle", "expected: vehicle N"),
    ("vehicle 0", "1..255"),
    ("vehicle 256", "1..255"),
    ("vehicle one", "1..255"),
    ("link a b", "unexpected 'b'"),
    ("tune", "expected: tune roll|pitch|yaw"),
    ("tune thrust", "got 'thrust'"),
    ("step big", "SIZE_DEG must be a number"),
    ("step 1 2", "unexpected '2'"),
    ("log x", "unexpected 'x'"),
    ("help frob", "unknown command 'frob'"),
    ("help a b", "unexpected 'b'"),
    ("quit now", "unexpected 'now'"),
    ("seek", "expected: seek MM:SS"),
    ("seek 1:75:00", "got '1:75:00'"),
    ("seek 12:60", "got '12:60'"),
    ("seek soon", "got 'soon'"),
    ("seek +x", "the step must be a number"),
    ("seek next", "expected: seek next mode|text"),
    ("seek next wp", "got 'wp'"),
    ("seek 1 2", "unexpected '2'"),
    ("speed", "expected: speed X"),
    ("speed -1", "X must be 0..100"),
    ("speed fast", "X must be a number"),
    ("pause now", "unexpected 'now'"),
    ("signing setup", "expected: signing setup PASSPHRASE"),
    ("signing key", "expected: signing key FILE"),
    ("signing off now", "unexpected 'now'"),
    ("signing on", "unknown sub-command 'on'"),
    ("sim", "expected: sim radio off|on"),
    ("sim radio maybe", "radio takes off or on"),
    ("sim gps off now", "unexpected 'now'"),
    ("sim battery 200", "VOLTS must be 0..100"),
    ("sim battery x", "VOLTS must be a number"),
    ("sim fuel 1", "unknown fault 'fuel'"),
]


@pytest.mark.parametrize(("line", "message"), BAD)
def test_bad(line: str, message: str) -> None:
    result = parse(line)
    assert isinstance(result, ParseError), result
    assert message in result.message


def test_every_verb_is_tested_and_documented() -> None:
    good_verbs = {line.strip().lstrip(":").split()[0].lower() for line, _ in GOOD}
    assert good_verbs == set(VERBS) == set(HELP)
    assert all(HELP[v].startswith(v) and "\n" not in HELP[v] for v in HELP)


def test_actions_are_frozen() -> None:
    action = parse("param set A 1")
    assert isinstance(action, ParamSet)
    with pytest.raises(AttributeError):
        action.value = 2.0  # type: ignore[misc]


def test_complete_verbs() -> None:
    assert complete("pa") == ["param", "pause"]
    assert complete("seek ") == ["seek end", "seek next", "seek start"]
    assert complete("t") == ["takeoff", "throttle", "tune"]
    assert complete("wp ") == ["wp clear", "wp list", "wp load", "wp set"]
    assert complete("fence l") == ["fence list", "fence load"]
    assert complete("") == sorted(VERBS)
    assert complete(":qu") == ["quit"]
    assert complete("zz") == []


def test_complete_sub_words() -> None:
    assert complete("param s") == ["param save", "param set", "param show"]
    assert complete("tune ") == ["tune pitch", "tune roll", "tune yaw"]
    assert complete("sticks r") == ["sticks release"]
    assert complete("help di") == ["help disarm"]
    assert complete("land ") == []
    assert complete("param set X") == []
