"""One PID class for all seven controllers of the cascade (paper Fig. 15–18).

Units are the caller's: the attitude loops run in degrees (angle error deg → rate setpoint deg/s;
rate error deg/s → µs of PWM differential), the climb loop in m/s → µs of throttle. The class is
pure and allocation-free in :meth:`PID.update`, which runs seven times per control step.
"""

from __future__ import annotations

import math


class PID:
    """P + I + D-on-measurement + feed-forward, with output limit and saturation-aware anti-windup.

    ``output = kp·error + I − kd·d(measurement)/dt (low-passed) + kff·feedforward``, clamped to
    ``±out_max``.

    * I integrates ``ki·error·dt``, is clamped to ``±i_max``, and does not integrate toward a
      side that is saturated: the caller passes the mixer's limit flags (``limit_pos``: the plant
      could not deliver more positive output) and the PID's own output clamp counts too.
    * D acts on the measurement (no derivative kick on setpoint steps) through a first-order
      low-pass with cut-off ``d_cutoff_hz`` (0 = unfiltered).
    """

    __slots__ = (
        "_d_prev_meas",
        "_d_rc_s",
        "_has_prev",
        "d_cutoff_hz",
        "derivative",
        "i_max",
        "integrator",
        "kd",
        "kff",
        "ki",
        "kp",
        "name",
        "out_max",
        "output",
    )

    def __init__(
        self,
        name: str = "",
        kp: float = 0.0,
        ki: float = 0.0,
        kd: float = 0.0,
        kff: float = 0.0,
        i_max: float = math.inf,
        out_max: float = math.inf,
        d_cutoff_hz: float = 0.0,
    ) -> None:
        self.name = name
        self.kp = kp
        self.ki = ki
        self.kd = kd
        self.kff = kff
        self.i_max = i_max
        self.out_max = out_max
        self.d_cutoff_hz = d_cutoff_hz
        self._d_rc_s = 0.0
        self.set_d_cutoff(d_cutoff_hz)
        self.integrator = 0.0
        self.derivative = 0.0
        self.output = 0.0
        self._d_prev_meas = 0.0
        self._has_prev = False

    def set_d_cutoff(self, d_cutoff_hz: float) -> None:
        self.d_cutoff_hz = d_cutoff_hz
        self._d_rc_s = 1.0 / (2.0 * math.pi * d_cutoff_hz) if d_cutoff_hz > 0.0 else 0.0

    def reset(self) -> None:
        """Forget the integrator and derivative history (on arm and on mode change)."""
        self.integrator = 0.0
        self.derivative = 0.0
        self.output = 0.0
        self._has_prev = False

    def update(
        self,
        error: float,
        measurement: float,
        dt_s: float,
        feedforward: float = 0.0,
        limit_pos: bool = False,
        limit_neg: bool = False,
    ) -> float:
        """One step; ``error`` = setpoint − measurement (the caller wraps angles)."""
        out = self.kp * error
        # Derivative on measurement, low-passed.
        kd = self.kd
        if kd != 0.0:
            if self._has_prev:
                raw = (measurement - self._d_prev_meas) / dt_s
                rc = self._d_rc_s
                if rc > 0.0:
                    d = self.derivative
                    d += (raw - d) * (dt_s / (dt_s + rc))
                    self.derivative = d
                else:
                    self.derivative = d = raw
                out -= kd * d
            else:
                self._has_prev = True
            self._d_prev_meas = measurement
        if self.kff != 0.0:
            out += self.kff * feedforward
        # Integrator with clamp and anti-windup.
        integ = self.integrator
        ki = self.ki
        if ki != 0.0:
            om = self.out_max
            di = ki * error * dt_s
            if di > 0.0:
                if not (limit_pos or out + integ >= om):
                    integ += di
                    if integ > self.i_max:
                        integ = self.i_max
                    self.integrator = integ
            elif di < 0.0 and not (limit_neg or out + integ <= -om):
                integ += di
                if integ < -self.i_max:
                    integ = -self.i_max
                self.integrator = integ
        out += integ
        om = self.out_max
        if out > om:
            out = om
        elif out < -om:
            out = -om
        self.output = out
        return out

    @property
    def saturated(self) -> bool:
        """The last output sat at the output limit."""
        return abs(self.output) >= self.out_max

    @property
    def d_term(self) -> float:
        """The D contribution of the last update (−kd·filtered derivative)."""
        return -self.kd * self.derivative
