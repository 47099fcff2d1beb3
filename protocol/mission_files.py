"""Mission files, one API for both formats a ground station writes:

* **QGC WPL 110** text (``.waypoints`` / ``.txt``: MAVProxy's ``wp save``, QGroundControl's
  legacy export, the vehicle's own state dir — README "Missions"): one list a file. Item 0 of a
  mission is home. A file whose every item is a fence (or rally) command is read as that list,
  so the vehicle's ``fence-<sysid>.waypoints`` reads back as a fence.
* **QGroundControl ``.plan``** JSON: mission, fence and rally lists in one file
  (:mod:`protocol.qgc_plan` says how each maps to items; ComplexItems such as surveys are
  refused, as they have no MAVLink form).

Every item is checked with :func:`protocol.mission.check_item`; the first bad one raises
:class:`MissionFileError` naming the file, where (``line N`` or a JSON path such as
``mission.items[3].params[4]``) and why. Reading goes by content, writing by suffix.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field, replace
from pathlib import Path

from protocol import mission as pm
from protocol.mission import FENCE, MISSION, RALLY, MissionItem
from protocol.names import result_name

WPL_SUFFIXES = (".waypoints", ".txt")
PLAN_SUFFIX = ".plan"


@dataclass
class MissionFile:
    """The three lists of a plan. ``mission[0]`` is home, as WPL files and the vehicle's
    download have it; ``fence`` and ``rally`` have no home item."""

    mission: list[MissionItem] = field(default_factory=list)
    fence: list[MissionItem] = field(default_factory=list)
    rally: list[MissionItem] = field(default_factory=list)

    def lists(self) -> dict[int, list[MissionItem]]:
        """{mission_type: items} for the three lists."""
        return {MISSION: self.mission, FENCE: self.fence, RALLY: self.rally}


class MissionFileError(ValueError):
    """A file that cannot be read or written: ``str()`` names the file, where and why."""

    def __init__(self, path: Path | str, where: str, why: str) -> None:
        self.path, self.where, self.why = Path(path), where, why
        super().__init__(f"{path}: {where}: {why}" if where else f"{path}: {why}")


# --- reading --------------------------------------------------------------------------------
def read_mission_file(path: Path | str, vehicle_checks: bool = True) -> MissionFile:
    """The lists in ``path``: a QGC WPL text file or a QGroundControl ``.plan``, told apart by
    their content (not the suffix). Raises :class:`MissionFileError` — also, with
    ``vehicle_checks``, for an item this vehicle would refuse (the GCS passes False: any
    MAVLink vehicle may be on the other end, and it answers for itself)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise MissionFileError(path, "", f"cannot read: {exc}") from None
    head = text.lstrip()
    if head.startswith("QGC WPL"):
        return _read_wpl(path, text, vehicle_checks)
    if head.startswith("{"):
        from protocol.qgc_plan import read_plan

        return read_plan(path, text, vehicle_checks)
    raise MissionFileError(path, "line 1", "neither a QGC WPL file ('QGC WPL 110') nor a .plan")


def check(path: Path, where: str, it: MissionItem, mission_type: int) -> None:
    """Raise :class:`MissionFileError` at ``where`` when the vehicle would refuse ``it``."""
    why = pm.check_item(it, mission_type)
    if why is not None:
        raise MissionFileError(path, where, f"{why[1]} ({result_name(why[0])})")


def _list_kind(items: list[MissionItem]) -> int:
    cmds = {it.command for it in items}
    for t in (FENCE, RALLY):
        if cmds and cmds <= pm.SUPPORTED[t]:
            return t
    return MISSION


def _read_wpl(path: Path, text: str, vehicle_checks: bool) -> MissionFile:
    header = text.lstrip().splitlines()[0].split()
    if len(header) < 3 or header[2] != "110":
        raise MissionFileError(path, "line 1", f"'{' '.join(header)}': only QGC WPL 110 is read")
    items, errors = pm.from_wpl(text)
    if errors:
        where, _, why = errors[0].partition(": ")
        raise MissionFileError(path, where, why)
    lines = [n for n, ln in enumerate(text.splitlines()[1:], 2) if ln.strip()]
    kind = _list_kind(items)
    items = [replace(it, mission_type=kind) for it in items]
    for it, line in zip(items, lines, strict=True):
        if vehicle_checks:
            check(path, f"line {line}", it, kind)
    f = MissionFile()
    f.lists()[kind].extend(items)
    return f


# --- writing --------------------------------------------------------------------------------
def write_mission_file(path: Path | str, f: MissionFile) -> None:
    """Write ``f`` to ``path`` (atomically), in the format its suffix names: ``.plan`` (all
    three lists) or ``.waypoints`` / ``.txt`` (QGC WPL 110: one list a file, so at most one of
    the three may hold items). Raises :class:`MissionFileError`."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == PLAN_SUFFIX:
        from protocol.qgc_plan import plan_document

        text = json.dumps(plan_document(path, f), indent=4, allow_nan=False) + "\n"
    elif suffix in WPL_SUFFIXES:
        full = [(pm.TYPE_NAMES[t], items) for t, items in f.lists().items() if items]
        if len(full) > 1:
            names = " and ".join(n for n, _ in full)
            raise MissionFileError(path, "", f"a {suffix} file holds one list, not {names}: "
                                             "write a .plan, or one list a file")  # fmt: skip
        text = pm.to_wpl(pm.renumbered(full[0][1]) if full else [])
    else:
        raise MissionFileError(path, "", f"unknown suffix {path.suffix!r}: .plan, .waypoints or "
                                         ".txt")  # fmt: skip
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise MissionFileError(path, "", f"cannot write: {exc}") from None
