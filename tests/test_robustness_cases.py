"""The robustness benchmark's model-error cases are taken off the scenario's own environment and
contact, not off fixed numbers."""

import pytest

from active_damping.diagrams.scenario.schema import load_scenario
from benchmarks.robustness_benchmark import cases


def test_the_cases_scale_the_scenarios_own_values():
    nominal = load_scenario("paper_synthetic", {"environment.masses": [20.0],
                                                "environment.stiffnesses": [3000.0],
                                                "environment.dampings": [5.0],
                                                "contact.stiffness": 8000.0})
    by_label = dict(cases(nominal, wide=True))
    assert by_label["nominal"] == {}
    assert by_label["m -20%"] == {"environment.masses": [pytest.approx(16.0)]}
    assert by_label["k +20%"] == {"environment.stiffnesses": [pytest.approx(3600.0)]}
    assert by_label["d +100%"] == {"environment.dampings": [pytest.approx(10.0)]}
    assert by_label["contact -50%"] == {"contact.stiffness": pytest.approx(4000.0)}
    assert by_label["m +20% k -20%"] == {"environment.masses": [pytest.approx(24.0)],
                                         "environment.stiffnesses": [pytest.approx(2400.0)]}
    assert by_label["k -50%"] == {"environment.stiffnesses": [pytest.approx(1500.0)]}
    assert len(by_label) == 23
    assert len(list(cases(nominal))) == 11
