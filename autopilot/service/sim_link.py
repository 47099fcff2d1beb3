"""What the vehicle says about its simulator link: "Sim link lost" and "Sim link back", always
as a pair and with the gap's duration.

The threshold is ``SIM_TIMEOUT_S`` (0.5 s of wall time without a HIL_SENSOR sample): a shorter
gap is the lockstep sim taking its time and is not reported; a longer one always is. The loop
notices a silence on its own (:meth:`SimLinkTexts.lost`) while it waits; when the gap is seen
only as the next sample arrives (the loop itself was held up, e.g. a loaded machine), the "lost"
text goes out then, just before "back", so "back" never comes without its "lost".
"""

from __future__ import annotations

from dataclasses import dataclass

from autopilot.types import SEVERITY_CRITICAL, SEVERITY_INFO

SIM_TIMEOUT_S = 0.5

Text = tuple[int, str]  # (MAV_SEVERITY, text)


@dataclass
class SimLinkTexts:
    timeout_s: float = SIM_TIMEOUT_S
    lost_said: bool = False

    def lost(self) -> list[Text]:
        """The silence passed the threshold (said once per gap)."""
        if self.lost_said:
            return []
        self.lost_said = True
        return [(SEVERITY_CRITICAL, f"Sim link lost: no HIL_SENSOR for {self.timeout_s:g} s")]

    def back(self, gap_s: float) -> list[Text]:
        """A sample after a gap of ``gap_s`` (> the threshold): the pair's end."""
        out = [] if self.lost_said else [
            (SEVERITY_CRITICAL, f"Sim link lost: no HIL_SENSOR for {gap_s:.2f} s")
        ]  # fmt: skip
        self.lost_said = False
        out.append((SEVERITY_INFO, f"Sim link back after {gap_s:.2f} s: vehicle clock resumed"))
        return out
