"""Data that crosses the flight core's boundary: pilot input in, motor outputs and events out."""

from __future__ import annotations

from dataclasses import dataclass

# MAVLink MAV_SEVERITY values, so events map 1:1 onto STATUSTEXT.
SEVERITY_EMERGENCY = 0
SEVERITY_ALERT = 1
SEVERITY_CRITICAL = 2
SEVERITY_ERROR = 3
SEVERITY_WARNING = 4
SEVERITY_NOTICE = 5
SEVERITY_INFO = 6
SEVERITY_DEBUG = 7


@dataclass(slots=True)
class PilotInput:
    """The pilot's sticks, normalized, as the last RC/MANUAL_CONTROL source set them.

    ``roll``, ``pitch``, ``yaw`` ∈ [−1, 1] (right, nose up, nose right positive); ``throttle`` ∈
    [0, 1]. ``mode_pwm_us`` is the RC channel-5 PWM (0 = no switch). ``time_us`` is the vehicle
    clock when a source last wrote; ``present`` is False until one has (or after a release).
    """

    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0
    throttle: float = 0.0
    mode_pwm_us: int = 0
    time_us: int = 0
    present: bool = False


@dataclass(slots=True)
class Event:
    """Something the operator must be told (becomes a STATUSTEXT): severity and text."""

    time_us: int
    severity: int
    text: str


@dataclass(slots=True)
class Outputs:
    """What one ``Vehicle.step`` produces: four motor PWMs (µs, M1..M4) and the armed state.

    The vehicle reuses one instance (updated in place every step); copy what you keep.
    Events (STATUSTEXT material) are drained separately with ``Vehicle.pop_events()``.
    """

    motor_pwm_us: tuple[float, float, float, float] = (1100.0, 1100.0, 1100.0, 1100.0)
    armed: bool = False
    mode: int = 0
