"""The peak's make-up (benchmarks/peak_study.py) reads the logged law terms at the right step: on
the ideal tool, which applies each command over the step after it, the penetration at the peak is
the impact, the terms and the box's motion with nothing left over."""

import pytest

from active_damping.diagrams.running.simulation import simulate
from active_damping.diagrams.scenario.schema import load_scenario
from benchmarks.peak_study import applied_lag, peak_shares

REST = "the rest (the arm's tracking)"


@pytest.mark.parametrize("tool, largest_rest", [("ideal", 1e-6), ("arm", 3.0)])
def test_the_peak_splits_into_its_sources(tool, largest_rest):
    scenario = load_scenario("paper_synthetic", {"tool.type": tool, "simulation.duration": 2.5})
    result = simulate(scenario)
    shares = peak_shares(result, scenario.contact.stiffness, applied_lag(scenario))
    parts = sum(value for key, value in shares.items() if key != "peak (sum)")
    assert parts == pytest.approx(shares["peak (sum)"], rel=1e-9)
    assert shares["peak (sum)"] == pytest.approx(result.contact_force.max())
    assert abs(shares[REST]) <= largest_rest
    # Read a step off, the ideal tool's terms no longer account for its motion.
    if tool == "ideal":
        shifted = peak_shares(result, scenario.contact.stiffness, 0)
        assert abs(shifted[REST]) > 1.0
