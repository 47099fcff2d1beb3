"""Build hook: compile the flight core's hot modules with mypyc (typed Python → C extension).

Everything else about the package lives in pyproject.toml. The compiled modules are the same
source files: ``autopilot/__init__.py`` falls back to the pure Python ones when
``QUADPILOT_PURE=1`` is set, when the compiled ones are older than their source (an edit
since the last ``pip install -e .``), or when they are missing. Set ``QUADPILOT_PURE=1`` at
install time to skip compiling (no C compiler needed then).
"""

import os
import sys

from setuptools import setup

# The modules Vehicle.step runs through, in one compilation group (autopilot only: the pure
# fallback in autopilot/__init__.py swaps the whole group at once).
COMPILED = [
    "autopilot/altitude.py",
    "autopilot/arming.py",
    "autopilot/arming_control.py",
    "autopilot/attitude.py",
    "autopilot/auto_mode.py",
    "autopilot/commands.py",
    "autopilot/drag_observer.py",
    "autopilot/estimator.py",
    "autopilot/failsafe.py",
    "autopilot/failsafe_actions.py",
    "autopilot/geofence.py",
    "autopilot/mission_walk.py",
    "autopilot/mixer.py",
    "autopilot/landing_modes.py",
    "autopilot/modes.py",
    "autopilot/nav.py",
    "autopilot/nav_modes.py",
    "autopilot/pid.py",
    "autopilot/position_control.py",
    "autopilot/position_estimator.py",
    "autopilot/types.py",
    "autopilot/vehicle.py",
]


def ext_modules():
    if os.environ.get("QUADPILOT_PURE") == "1":
        return []
    try:
        from mypyc.build import mypycify

        return mypycify(COMPILED, opt_level="3", group_name="quadpilot_core")
    except Exception as exc:  # no compiler, no mypyc: the pure Python core still works
        print(
            f"quadpilot: not compiling the flight core ({exc}); using pure Python", file=sys.stderr
        )
        return []


setup(ext_modules=ext_modules())
