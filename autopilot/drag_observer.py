"""In-flight tilt from the drag model, instead of "the accelerometer sees gravity".

A multirotor's accelerometer reads thrust and drag, not gravity (Martin & Salaün 2010, "The true
role of accelerometer feedback in quadrotor control"): in the rotor plane it measures the drag
``f = −k·v − ρ·|v|·v / (2·BC)`` of the air-relative velocity, where ``k`` (EST_DRAG_MCOEF,
1/s) is the rotor ("momentum") drag per unit mass, ∝ rotor speed ∝ √thrust, and BC
(EST_DRAG_BCOEF, kg/m²) the ballistic coefficient of the body — the same model as ArduPilot's
EKF3 drag fusion (EK3_DRAG_MCOEF / EK3_DRAG_BCOEF).

The observer predicts the in-plane body velocity from the estimated gravity direction and the
measured specific force (``u̇ = g·v_x + f_x + r·v``, Coriolis included), compares it with the
velocity the measured drag implies, and turns the difference into a tilt correction at the
bandwidth EST_DRAG_BW (a second-order loop, ζ = 0.8). Banked flight is consistent, so there is
no pull toward level; gusts (unknown wind) move the tilt only slowly. Pure float math, run at the
estimator's slow rate.
"""

from __future__ import annotations

from collections.abc import Mapping
from math import sqrt

from autopilot.params import ParamDecl

G_MPS2 = 9.80665
AIR_DENSITY_KGPM3 = 1.225
INIT_TICKS = 10  # updates averaged to start the velocity estimate after take-off

PARAMS: tuple[ParamDecl, ...] = (
    ParamDecl("EST_DRAG_MCOEF", 0.28, 0.0, 2.0, "1/s", "rotor drag per kg at hover (0: off)"),
    ParamDecl("EST_DRAG_BCOEF", 61.5, 0.0, 1000.0, "kg/m2", "body ballistic coef m/(Cd·A), 0 off"),
    ParamDecl("EST_DRAG_BW", 0.15, 0.02, 2.0, "rad/s", "drag-model tilt observer bandwidth"),
)
_DEFAULTS = {d.name: d.default for d in PARAMS}


class DragTiltObserver:
    """Air-relative in-plane body velocity (``air_u_mps``, ``air_v_mps``) and tilt corrections."""

    __slots__ = ("_k", "_kq", "_l1", "_l2g", "_n", "_values", "air_u_mps", "air_v_mps")

    def __init__(self) -> None:
        self._values = dict(_DEFAULTS)
        self.configure({})
        self.reset()

    @property
    def enabled(self) -> bool:
        return self._k > 0.0

    def configure(self, values: Mapping[str, float]) -> None:
        """Take the EST_DRAG_* values present in ``values`` (missing ones kept)."""
        for name in _DEFAULTS:
            if name in values:
                self._values[name] = float(values[name])
        v = self._values
        self._k = v["EST_DRAG_MCOEF"]
        bc = v["EST_DRAG_BCOEF"]
        self._kq = 0.5 * AIR_DENSITY_KGPM3 / bc if bc > 0.0 else 0.0
        w = v["EST_DRAG_BW"]
        self._l1 = 1.6 * w  # s² + L1·s + L2, ζ = 0.8
        self._l2g = w * w / G_MPS2

    def reset(self) -> None:
        """On the ground: forget the velocity; the next updates start it afresh."""
        self.air_u_mps = self.air_v_mps = 0.0
        self._n = 0

    def update(
        self,
        sum_ax: float,
        sum_ay: float,
        az: float,
        down_x: float,
        down_y: float,
        r_rps: float,
        n_samples: int,
        period_s: float,
    ) -> tuple[float, float]:
        """One update from the accelerometer sums over the last ``n_samples`` (``period_s``).

        ``down_x``, ``down_y``: the estimated NED down direction in body axes; ``az``: the
        latest body-z specific force (thrust/mass). Returns the rotation increments (rad)
        about body x and y to apply to the attitude estimate.
        """
        fx = sum_ax / n_samples
        fy = sum_ay / n_samples
        k = self._k * sqrt((az if az > 0.0 else -az) * (1.0 / G_MPS2))
        if k < 1e-3:
            return 0.0, 0.0
        kq = self._kq
        if kq > 0.0:  # solve kq·|v|·v + k·v = −f per axis
            k2 = k * k
            h = 0.5 / kq
            um = (
                (k - sqrt(k2 + 4.0 * kq * fx)) * h
                if fx > 0.0
                else (sqrt(k2 - 4.0 * kq * fx) - k) * h
            )
            vm = (
                (k - sqrt(k2 + 4.0 * kq * fy)) * h
                if fy > 0.0
                else (sqrt(k2 - 4.0 * kq * fy) - k) * h
            )
        else:
            um = -fx / k
            vm = -fy / k
        n = self._n
        if n < INIT_TICKS:
            # Just airborne: start the velocity from the mean drag reading, no correction yet.
            self.air_u_mps = um if n == 0 else self.air_u_mps + (um - self.air_u_mps) / (n + 1)
            self.air_v_mps = vm if n == 0 else self.air_v_mps + (vm - self.air_v_mps) / (n + 1)
            self._n = n + 1
            return 0.0, 0.0
        u = self.air_u_mps
        v = self.air_v_mps
        u, v = (
            u + (G_MPS2 * down_x + fx + r_rps * v) * period_s,
            v + (G_MPS2 * down_y + fy - r_rps * u) * period_s,
        )
        eu = um - u
        ev = vm - v
        k1 = self._l1 * period_s
        self.air_u_mps = u + k1 * eu
        self.air_v_mps = v + k1 * ev
        k2 = self._l2g * period_s
        # Too much predicted forward speed = gravity's x component too large = pitch estimate
        # too low: pitch up (about +y). Sideways likewise about −x.
        return k2 * ev, -k2 * eu
