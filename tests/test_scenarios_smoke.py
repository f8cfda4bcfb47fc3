"""A short run of every shipped scenario, through the one entry point."""

import numpy as np
import pytest

from diagrams.contact_transition import build_diagram, simulate
from diagrams.scenario import SCENARIO_DIRECTORY, load_scenario

NAMES = sorted(p.stem for p in SCENARIO_DIRECTORY.glob("*.yaml"))


@pytest.mark.parametrize("name", NAMES)
def test_short_run(name):
    scenario = load_scenario(name, {"simulation.duration": 0.24})
    result = simulate(scenario)
    expected = int(round(0.24 / scenario.simulation.log_period)) + 1
    assert result.time.size == expected
    assert result.time[-1] == pytest.approx(0.24)
    for signal in (result.z1, result.z2, result.z3, result.z4, result.contact_force,
                   result.z1_estimate):
        assert signal.shape == result.time.shape
        assert np.all(np.isfinite(signal))
    # The environment starts where the scenario puts it and the tool hovers short of it.
    assert result.z1[0] == pytest.approx(scenario.environment.initial_state[0], abs=1e-9)
    assert result.z3[0] == pytest.approx(scenario.tool.initial_z3, abs=1e-6)
    metrics = result.metrics()
    assert metrics["peak_force"] >= 0.0


@pytest.mark.parametrize("name", NAMES)
def test_diagram_ports_are_named(name):
    built = build_diagram(load_scenario(name))
    names = {built.diagram.GetSubsystemByName(n).get_name()
             for n in ("environment", "contact", "controller")}
    assert names == {"environment", "contact", "controller"}
    assert "contact_force" in built.diagram.GetGraphvizString()
