"""Where quadpilot keeps its state (parameters, missions, GCS logs) when ``--state-dir`` is not
given: ``$XDG_DATA_HOME/quadpilot``, else ``~/.local/share/quadpilot`` (docs/architecture.md §3,
Files). Shared by the vehicle and the GCS."""

from __future__ import annotations

import os
from pathlib import Path


def default_state_dir() -> Path:
    base = os.environ.get("XDG_DATA_HOME") or os.path.join(Path.home(), ".local", "share")
    return Path(base) / "quadpilot"
