"""The battery scenario: hover until the pack is critical, then the failsafe lands and disarms."""

import pytest

from sim.scenarios.catalog import run
from sim.scenarios.runner import ScenarioConfig


def test_small_pack_hovers_until_critical_then_lands():
    f = run("battery", ScenarioConfig(battery_mah=1000.0)).figures
    minutes = f["hover_time_1000mah_min"]
    # 1000 mAh at ≈10 A hover (the airframe is lighter with a small pack): about 5 minutes
    assert 3.5 < minutes < 6.5, f
    assert 800.0 < f["consumed_1000mah"] < 1000.0, f  # spent to the critical voltage, not beyond


def test_paper_packs_hover_times():
    """Paper: 8–10 min on 2200 mAh, ~18 min on 4000 mAh (≈20 s of wall time for both)."""
    f = run("battery", ScenarioConfig()).figures
    assert 8.0 <= f["hover_time_2200mah_min"] <= 11.5, f
    assert 15.0 <= f["hover_time_4000mah_min"] <= 20.0, f
    assert f["hover_time_4000mah_min"] > 1.5 * f["hover_time_2200mah_min"]
    assert f["consumed_2200mah"] == pytest.approx(0.9 * 2200, rel=0.1)
