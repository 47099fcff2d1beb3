"""``python -m autopilot.service``: the vehicle process (same flags as ``quadpilot autopilot``)."""

import sys

from autopilot.service.service import main

sys.exit(main())
