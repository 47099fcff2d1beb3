"""4S LiPo pack: open-circuit voltage vs state of charge, internal resistance, Coulomb counting.

Terminal voltage ``V = cells · OCV(SoC) − I · R``. ``R`` ≈ 0.04 Ω for the 2200 mAh pack and
scales ∝ 1/capacity (bigger packs have more parallel plate area). The state of charge falls by
Coulomb counting: ``consumed_mah += I · dt_s / 3.6``. The avionics (flight controller, receiver,
IMU) draw :data:`AVIONICS_CURRENT_A` on top of the motors; the simulator adds it, the
:class:`Battery` reference below takes the total current.

Pure Python here (reference and tests); the compiled kernel in :mod:`sim.dynamics` applies the
same formulas to the table packed by :func:`sim.dynamics.make_params`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

CELLS = 4
#: Current of everything that is not a motor, A.
AVIONICS_CURRENT_A = 0.3
#: Pack internal resistance of the 2200 mAh 4S pack, Ω.
REFERENCE_RESISTANCE_OHM = 0.04
REFERENCE_CAPACITY_MAH = 2200.0

#: Per-cell open-circuit voltage vs state of charge (0 = empty, 1 = full): a typical LiPo curve,
#: steep at both ends, a flat plateau around 3.7–3.9 V.
OCV_SOC: tuple[float, ...] = (
    0.0, 0.05, 0.10, 0.15, 0.20, 0.25, 0.30, 0.40, 0.50, 0.60, 0.70, 0.80, 0.90, 0.95, 1.0,
)  # fmt: skip
OCV_CELL_V: tuple[float, ...] = (
    3.00, 3.30, 3.50, 3.60, 3.68, 3.72, 3.75, 3.79, 3.83, 3.87, 3.92, 3.98, 4.06, 4.12, 4.20,
)  # fmt: skip
OCV_SOC_ARRAY = np.array(OCV_SOC, dtype=np.float64)
OCV_CELL_V_ARRAY = np.array(OCV_CELL_V, dtype=np.float64)
OCV_SOC_ARRAY.setflags(write=False)
OCV_CELL_V_ARRAY.setflags(write=False)


def internal_resistance_ohm(capacity_mah: float) -> float:
    """Pack internal resistance, Ω: 0.04 Ω at 2200 mAh, ∝ 1/capacity."""
    return REFERENCE_RESISTANCE_OHM * REFERENCE_CAPACITY_MAH / capacity_mah


def pack_mass_kg(capacity_mah: float) -> float:
    """4S pack mass, kg: 0.250 kg at 2200 mAh, 0.430 kg at 4000 mAh, linear in between/beyond."""
    return 0.250 + (capacity_mah - 2200.0) * (0.430 - 0.250) / (4000.0 - 2200.0)


def ocv_cell_v(soc: float) -> float:
    """Open-circuit voltage of one cell, V, at state of charge ``soc`` (clamped to [0, 1])."""
    xs, ys = OCV_SOC, OCV_CELL_V
    if soc <= xs[0]:
        return ys[0]
    for i in range(1, len(xs)):
        if soc <= xs[i]:
            f = (soc - xs[i - 1]) / (xs[i] - xs[i - 1])
            return ys[i - 1] + f * (ys[i] - ys[i - 1])
    return ys[-1]


@dataclass(frozen=True)
class BatterySpec:
    """Pack description: capacity mAh, cell count, internal resistance Ω, avionics current A."""

    capacity_mah: float = 2200.0
    cells: int = CELLS
    resistance_ohm: float | None = None  # None: from :func:`internal_resistance_ohm`
    avionics_current_a: float = AVIONICS_CURRENT_A

    def __post_init__(self) -> None:
        if not self.capacity_mah > 0.0:
            raise ValueError(f"capacity_mah must be > 0, got {self.capacity_mah}")

    @property
    def internal_resistance_ohm(self) -> float:
        if self.resistance_ohm is not None:
            return self.resistance_ohm
        return internal_resistance_ohm(self.capacity_mah)

    @property
    def full_voltage_v(self) -> float:
        return self.cells * OCV_CELL_V[-1]


@dataclass
class Battery:
    """Coulomb-counting pack state (reference implementation; the kernel mirrors it)."""

    spec: BatterySpec
    consumed_mah: float = 0.0
    current_a: float = 0.0

    @property
    def soc(self) -> float:
        """State of charge, 0..1."""
        return min(max(1.0 - self.consumed_mah / self.spec.capacity_mah, 0.0), 1.0)

    @property
    def remaining_pct(self) -> float:
        return 100.0 * self.soc

    def open_circuit_voltage_v(self) -> float:
        return self.spec.cells * ocv_cell_v(self.soc)

    def terminal_voltage_v(self, current_a: float | None = None) -> float:
        """Voltage at the terminals under ``current_a`` (default: the last drawn current), V."""
        i = self.current_a if current_a is None else current_a
        return max(self.open_circuit_voltage_v() - i * self.spec.internal_resistance_ohm, 0.0)

    def step(self, current_a: float, dt_s: float) -> float:
        """Draw ``current_a`` (total, A) for ``dt_s``; return the terminal voltage, V."""
        self.current_a = current_a
        self.consumed_mah += current_a * dt_s / 3.6
        return self.terminal_voltage_v()
