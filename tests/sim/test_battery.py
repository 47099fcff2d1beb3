"""Battery: Coulomb counting, OCV curve, sag, resistance scaling; the sim's pack."""

from __future__ import annotations

import itertools

import pytest

from sim import battery
from sim.battery import Battery, BatterySpec
from sim.world import SimConfig, Simulation, hover_command


def test_constant_10a_empties_2200mah_in_13_2_minutes() -> None:
    b = Battery(BatterySpec(2200.0))
    t = 0.0
    volts = []
    while b.soc > 0.0:
        volts.append(b.step(10.0, 1.0))
        t += 1.0
    assert t / 60.0 == pytest.approx(13.2, abs=0.05)
    assert all(v2 <= v1 for v1, v2 in itertools.pairwise(volts))
    assert volts[0] > volts[-1] + 3.0
    assert b.remaining_pct == 0.0
    assert b.consumed_mah == pytest.approx(2200.0, abs=3.0)


def test_ocv_curve_full_to_empty() -> None:
    assert battery.ocv_cell_v(1.0) == 4.2
    assert battery.ocv_cell_v(0.0) == pytest.approx(3.0)
    socs = [i / 100 for i in range(101)]
    v = [battery.ocv_cell_v(s) for s in socs]
    assert all(b > a for a, b in itertools.pairwise(v))
    assert 3.7 < battery.ocv_cell_v(0.5) < 3.9  # the plateau
    assert battery.ocv_cell_v(2.0) == 4.2 and battery.ocv_cell_v(-1.0) == 3.0


def test_sag_with_current_and_resistance_scaling() -> None:
    spec = BatterySpec(2200.0)
    assert spec.internal_resistance_ohm == pytest.approx(0.04)
    assert BatterySpec(4000.0).internal_resistance_ohm == pytest.approx(0.022)
    b = Battery(spec)
    assert b.terminal_voltage_v(0.0) == pytest.approx(16.8)
    assert b.terminal_voltage_v(20.0) == pytest.approx(16.8 - 20.0 * 0.04)
    with pytest.raises(ValueError):
        BatterySpec(0.0)


def test_pack_mass() -> None:
    assert battery.pack_mass_kg(2200.0) == pytest.approx(0.25)
    assert battery.pack_mass_kg(4000.0) == pytest.approx(0.43)
    assert battery.pack_mass_kg(3100.0) == pytest.approx(0.34)


def test_sim_pack_drains_while_hovering() -> None:
    sim = Simulation(SimConfig(noise=False, initial_position_ned_m=(0.0, 0.0, -20.0)))
    t0 = sim.truth()
    assert t0.battery_voltage_v == pytest.approx(16.8)
    assert t0.battery_remaining_pct == 100.0
    u = hover_command(sim.config)
    charge_mah = 0.0
    for _ in range(800):  # 2 s
        frame = sim.step([u] * 4)
        charge_mah += frame.battery_current_a * sim.control_period_s / 3.6
    tr = sim.truth()
    assert 9.0 < tr.battery_current_a < 13.0  # ≈ 4 × 40 W / 16.4 V + avionics
    assert tr.battery_voltage_v == pytest.approx(16.8 - tr.battery_current_a * 0.04, abs=0.05)
    assert tr.battery_consumed_mah == pytest.approx(charge_mah, rel=0.01)
    assert tr.battery_remaining_pct == pytest.approx(100.0 * (1 - charge_mah / 2200.0), rel=1e-3)
    assert frame.battery_voltage_v == tr.battery_voltage_v


def test_sim_idle_draws_avionics_current() -> None:
    sim = Simulation(SimConfig(noise=False))
    frame = sim.step([0.0] * 4)
    assert frame.battery_current_a == pytest.approx(battery.AVIONICS_CURRENT_A)
    assert frame.battery_voltage_v == pytest.approx(16.8 - 0.3 * 0.04)
