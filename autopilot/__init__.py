"""The quadpilot flight core.

Its hot modules are compiled with mypyc when the package is installed (see ``setup.py``). This
file decides, before any of them is imported, whether to use the compiled ones or their pure
Python sources — all of them or none, as they form one compilation group:

* ``QUADPILOT_PURE=1`` in the environment: pure Python (debugging, coverage, comparisons);
* a source file newer than its compiled module (edited since the last ``pip install -e .``):
  pure Python, with a warning, so an edit always takes effect;
* otherwise the compiled modules, when present.

``autopilot.COMPILED`` tells which one this process runs.
"""

from __future__ import annotations

import importlib.abc
import importlib.machinery
import importlib.util
import os
import sys
import warnings
from pathlib import Path

_HERE = Path(__file__).resolve().parent
_EXT_SUFFIXES = tuple(importlib.machinery.EXTENSION_SUFFIXES)


def _compiled_modules() -> dict[str, Path]:
    """module name → compiled file, for the extension modules beside their .py source."""
    found: dict[str, Path] = {}
    for path in _HERE.iterdir():
        for suffix in _EXT_SUFFIXES:
            if path.name.endswith(suffix):
                name = path.name[: -len(suffix)]
                if (_HERE / f"{name}.py").exists():
                    found[name] = path
    return found


class _PreferSource(importlib.abc.MetaPathFinder):
    """Load ``autopilot.<name>`` from ``<name>.py`` even where a compiled module exists."""

    def __init__(self, names: frozenset[str]) -> None:
        self.names = names

    def find_spec(self, fullname, path=None, target=None):  # type: ignore[no-untyped-def]
        package, _, name = fullname.rpartition(".")
        if package != __name__ or name not in self.names:
            return None
        return importlib.util.spec_from_file_location(fullname, _HERE / f"{name}.py")


def _choose() -> bool:
    compiled = _compiled_modules()
    if not compiled:
        return False
    stale = sorted(
        n for n, p in compiled.items() if (_HERE / f"{n}.py").stat().st_mtime > p.stat().st_mtime
    )
    if os.environ.get("QUADPILOT_PURE") == "1" or stale:
        if stale:
            warnings.warn(
                f"autopilot: {', '.join(stale)} edited since compiled; running the pure Python "
                "core (rebuild with: pip install -e .)",
                RuntimeWarning,
                stacklevel=2,
            )
        sys.meta_path.insert(0, _PreferSource(frozenset(compiled)))
        return False
    return True


COMPILED: bool = _choose()
