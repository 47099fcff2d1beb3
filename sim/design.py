"""Pole-placement design of the per-axis PD controllers — the paper's Sect. 8.1 and Table 5.

The plant is the simplified per-axis model (paper Eq. 21–25) ``J·θ̈ = τ``.  The PD law
``τ = Kp·(θ_ref − θ) − Kd·θ̇`` gives the closed loop ``J s² + Kd s + Kp``, so placing its
poles at ``−σ ± jω_d`` needs ``Kp = J·ω_n²`` (``ω_n² = σ² + ω_d²``) and ``Kd = 2·σ·J``.

How the paper's numbers arise
-----------------------------
The paper states a 2 % tolerance, 4.32 % overshoot (ζ = 0.707) and Ts = 0.8 s, and reports
ω_n = 7.2453 rad/s, poles −5 ± 5.2434j and Table 5 (roll/pitch Kp 37.3814, Kd 7.1211; yaw
Kp 15.2247, Kd 2.9003).  Recomputing:

* ``σ = 4/Ts = 5`` — the textbook 2 % rule (``−ln 0.02 = 3.912`` rounded to 4).
* The poles are **not** those of ζ = 0.707 (which with σ = 5 would be −5 ± 5.0015j,
  ω_n = 7.0721).  −5 ± 5.2434j has ζ = σ/ω_n = 0.6901, which is exactly the damping of a
  **5 %** overshoot: ``ζ = −ln(0.05)/√(π² + ln²0.05) = 0.690107``.  With it
  ``ω_n = σ/ζ = 7.245256`` (→ 7.2453) and ``ω_d = ω_n·√(1−ζ²) = σ·π/ln 20 = 5.243447``
  (→ 5.2434); both round to the paper's digits, and no rounding of 0.707 does (ζ = 0.69 gives
  ω_n = 7.2464; ω_d from the rounded ω_n = 7.2453 gives 5.2435).  So the paper designed for an
  overshoot bound of 5 % — the stated 4.32 % rounded up to a whole percent — while quoting the
  ζ of 4.32 %.  Method ``"paper"`` reproduces exactly that: σ = round(−ln tol)/Ts and ζ taken
  from the requested ζ's overshoot rounded *up* to a whole percent.
* The gains imply the inertias: ``Kd/(2σ)`` and ``Kp/ω_n²`` agree only with the unrounded
  ω_n = 7.245256 (the rounded 7.2453 would make Kd = 7.1210), and give
  ``J_roll = J_pitch = 0.712111`` and ``J_yaw = 0.290029`` (to ±1e-6; any J in
  [0.7121107, 0.7121126] resp. [0.2900280, 0.2900298] reproduces both printed gains).  These are
  not SI inertias of an F450 (≈0.01 kg·m², and Eq. 17 has Jz > Jx, while here J_yaw < J_roll);
  they are the paper's effective plant constants, whatever their unit — kept here only to
  reproduce Table 5.

Method ``"exact"`` instead uses the envelope bound ``e^{−σ·Ts}/√(1−ζ²) = tol``, i.e.
``σ = −ln(tol·√(1−ζ²))/Ts``, with the requested ζ itself.

The cascade (paper Fig. 15–17, angle P → rate P[ID]) realises the same PD law:
``u = Kr·(Ka·e − ω)`` with ``Ka = Kp/Kd`` and ``Kr = Kd``; :func:`cascade_from_pd` converts this
to the flight core's units (deg/s per deg, µs of mixer differential per deg/s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

__all__ = [
    "PAPER_J_ROLL",
    "PAPER_J_YAW",
    "CascadeGains",
    "PoleDesign",
    "cascade_from_pd",
    "design_poles",
    "overshoot_pct_from_zeta",
    "pd_gains",
    "table5_reproduction",
    "zeta_from_overshoot",
]

PAPER_ZETA = 0.707
PAPER_OVERSHOOT_PCT = 4.32
PAPER_SETTLING_TIME_S = 0.8
PAPER_TOLERANCE = 0.02
PAPER_OMEGA_N_RPS = 7.2453
PAPER_POLES = (complex(-5.0, 5.2434), complex(-5.0, -5.2434))
PAPER_TABLE5 = {
    "roll": (37.3814, 7.1211),
    "pitch": (37.3814, 7.1211),
    "yaw": (15.2247, 2.9003),
}
"""Table 5 as printed: axis → (Kp, Kd)."""

PAPER_J_ROLL = 0.712111
"""Roll/pitch plant constant implied by Table 5 (paper's unit; not an SI F450 inertia)."""
PAPER_J_YAW = 0.290029
"""Yaw plant constant implied by Table 5 (paper's unit; not an SI F450 inertia)."""

_METHODS = ("paper", "exact")


@dataclass(frozen=True)
class PoleDesign:
    """A pair of complex-conjugate closed-loop poles ``−σ ± jω_d`` and the spec they came from.

    ``zeta``, ``settling_time_s`` and ``tolerance`` echo the request; the damping actually placed
    is :attr:`placed_zeta` (they differ for method ``"paper"``, see the module docstring).
    """

    zeta: float
    settling_time_s: float
    tolerance: float
    sigma_rps: float
    omega_d_rps: float
    omega_n_rps: float
    poles: tuple[complex, complex]

    @property
    def placed_zeta(self) -> float:
        """Damping ratio of the placed poles, ``σ/ω_n``."""
        return self.sigma_rps / self.omega_n_rps

    @property
    def placed_overshoot_pct(self) -> float:
        """Step overshoot of a pure second-order system with these poles, in %."""
        return 100.0 * math.exp(-math.pi * self.sigma_rps / self.omega_d_rps)


def overshoot_pct_from_zeta(zeta: float) -> float:
    """Step overshoot (%) of ``ω_n²/(s² + 2ζω_n s + ω_n²)``; 0 for ζ >= 1."""
    if not (zeta > 0.0 and math.isfinite(zeta)):
        raise ValueError(f"zeta must be positive and finite, got {zeta}")
    if zeta >= 1.0:
        return 0.0
    return 100.0 * math.exp(-math.pi * zeta / math.sqrt(1.0 - zeta * zeta))


def zeta_from_overshoot(overshoot_pct: float) -> float:
    """Damping ratio of the second-order system with this step overshoot (in %).

    ``ζ = −ln(OS)/√(π² + ln²OS)``; 4.32 % → 0.7071, 5 % → 0.6901; 0 % → 1 (critical damping).
    """
    if not (0.0 <= overshoot_pct < 100.0):
        raise ValueError(f"overshoot_pct must be in [0, 100), got {overshoot_pct}")
    if overshoot_pct == 0.0:
        return 1.0
    log_os = math.log(overshoot_pct / 100.0)
    return -log_os / math.sqrt(math.pi**2 + log_os**2)


def design_poles(
    zeta: float,
    settling_time_s: float,
    tolerance: float = 0.02,
    method: str = "paper",
) -> PoleDesign:
    """Place ``−σ ± jω_d`` for a damping ``zeta`` and a ``tolerance`` settling time.

    ``method="paper"`` reproduces the paper (σ = round(−ln tol)/Ts, i.e. 4/Ts for 2 %; damping
    from the overshoot of ``zeta`` rounded up to a whole percent): (0.707, 0.8, 0.02) gives
    σ = 5, ω_d = 5.2434, ω_n = 7.2453.  ``method="exact"`` uses ``zeta`` as given and
    ``σ = −ln(tol·√(1−ζ²))/Ts`` (the decay envelope reaches ``tol`` at ``Ts``).
    """
    if not (0.0 < zeta < 1.0):
        raise ValueError(f"zeta must be in (0, 1) for complex poles, got {zeta}")
    if not (settling_time_s > 0.0 and math.isfinite(settling_time_s)):
        raise ValueError(f"settling_time_s must be positive and finite, got {settling_time_s}")
    if not (0.0 < tolerance < 1.0):
        raise ValueError(f"tolerance must be in (0, 1), got {tolerance}")
    if method == "paper":
        sigma = round(-math.log(tolerance)) / settling_time_s
        if sigma <= 0.0:
            raise ValueError(f"tolerance {tolerance} is too wide for the paper's rule")
        # The paper's overshoot bound: the requested zeta's overshoot, up to a whole percent
        # (the small slack keeps an exact whole percent from rounding up once more).
        os_pct = math.ceil(overshoot_pct_from_zeta(zeta) - 1e-9)
        zeta_placed = zeta_from_overshoot(os_pct)
    elif method == "exact":
        sigma = -math.log(tolerance * math.sqrt(1.0 - zeta * zeta)) / settling_time_s
        zeta_placed = zeta
    else:
        raise ValueError(f"method must be one of {_METHODS}, got {method!r}")
    omega_n = sigma / zeta_placed
    omega_d = omega_n * math.sqrt(1.0 - zeta_placed * zeta_placed)
    return PoleDesign(
        zeta=zeta,
        settling_time_s=settling_time_s,
        tolerance=tolerance,
        sigma_rps=sigma,
        omega_d_rps=omega_d,
        omega_n_rps=omega_n,
        poles=(complex(-sigma, omega_d), complex(-sigma, -omega_d)),
    )


def pd_gains(inertia_kgm2: float, design: PoleDesign) -> tuple[float, float]:
    """``(Kp N·m/rad, Kd N·m·s/rad)`` placing the roots of ``J s² + Kd s + Kp`` at the poles."""
    if not (inertia_kgm2 > 0.0 and math.isfinite(inertia_kgm2)):
        raise ValueError(f"inertia_kgm2 must be positive and finite, got {inertia_kgm2}")
    omega_n_sq = design.sigma_rps**2 + design.omega_d_rps**2
    return inertia_kgm2 * omega_n_sq, 2.0 * design.sigma_rps * inertia_kgm2


@dataclass(frozen=True)
class CascadeGains:
    """The PD law as the flight core's cascade: angle P → rate P."""

    angle_p: float
    """deg/s of rate setpoint per deg of angle error (= Kp/Kd, 1/s)."""
    rate_p_us_per_dps: float
    """µs of PWM differential per deg/s of rate error."""


def cascade_from_pd(
    kp_nm_per_rad: float, kd_nms_per_rad: float, torque_per_us_nm: float
) -> CascadeGains:
    """Express ``τ = Kp·e − Kd·ω`` as the cascade ``u = Kr·(Ka·e − ω)``.

    ``Ka = Kp/Kd`` (1/s, the same in deg/s per deg as in rad/s per rad) and ``Kr = Kd`` in
    N·m per rad/s, i.e. ``Kd·π/180`` N·m per deg/s, divided by ``torque_per_us_nm`` (N·m of axis
    torque per µs of mixer differential) to give µs per deg/s.
    """
    for name, value in (
        ("kp_nm_per_rad", kp_nm_per_rad),
        ("kd_nms_per_rad", kd_nms_per_rad),
        ("torque_per_us_nm", torque_per_us_nm),
    ):
        if not (value > 0.0 and math.isfinite(value)):
            raise ValueError(f"{name} must be positive and finite, got {value}")
    return CascadeGains(
        angle_p=kp_nm_per_rad / kd_nms_per_rad,
        rate_p_us_per_dps=kd_nms_per_rad * math.radians(1.0) / torque_per_us_nm,
    )


def table5_reproduction() -> dict[str, Any]:
    """The paper's Sect. 8.1 numbers recomputed (for the README), next to the printed ones."""
    paper = design_poles(PAPER_ZETA, PAPER_SETTLING_TIME_S, PAPER_TOLERANCE, method="paper")
    exact = design_poles(PAPER_ZETA, PAPER_SETTLING_TIME_S, PAPER_TOLERANCE, method="exact")
    inertia = {"roll": PAPER_J_ROLL, "pitch": PAPER_J_ROLL, "yaw": PAPER_J_YAW}
    gains: dict[str, dict[str, float]] = {}
    for axis, j in inertia.items():
        kp, kd = pd_gains(j, paper)
        kp_printed, kd_printed = PAPER_TABLE5[axis]
        gains[axis] = {
            "inertia": j,
            "kp": kp,
            "kd": kd,
            "kp_paper": kp_printed,
            "kd_paper": kd_printed,
            "kp_rel_err": kp / kp_printed - 1.0,
            "kd_rel_err": kd / kd_printed - 1.0,
        }
    return {
        "spec": {
            "zeta_stated": PAPER_ZETA,
            "overshoot_stated_pct": PAPER_OVERSHOOT_PCT,
            "settling_time_s": PAPER_SETTLING_TIME_S,
            "tolerance": PAPER_TOLERANCE,
        },
        "design": {
            "sigma_rps": paper.sigma_rps,
            "omega_d_rps": paper.omega_d_rps,
            "omega_n_rps": paper.omega_n_rps,
            "poles": paper.poles,
            "zeta_placed": paper.placed_zeta,
            "overshoot_placed_pct": paper.placed_overshoot_pct,
        },
        "paper": {
            "omega_n_rps": PAPER_OMEGA_N_RPS,
            "poles": PAPER_POLES,
        },
        "exact_design": {
            "sigma_rps": exact.sigma_rps,
            "omega_d_rps": exact.omega_d_rps,
            "omega_n_rps": exact.omega_n_rps,
            "zeta_placed": exact.placed_zeta,
        },
        "gains": gains,
    }
