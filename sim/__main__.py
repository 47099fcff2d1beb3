"""``python -m sim``: the simulator process (same flags as ``quadpilot sim``; see
:mod:`sim.server_cli`)."""

from sim.server_cli import main

if __name__ == "__main__":
    raise SystemExit(main())
