"""A short run of every shipped scenario, through the one entry point, and its wiring."""

import numpy as np
import pytest

from active_damping.diagrams.builder import build_diagram

from active_damping.diagrams.running.simulation import simulate
from active_damping.diagrams.scenario.schema import SCENARIO_DIRECTORY, load_scenario

NAMES = sorted(p.stem for p in SCENARIO_DIRECTORY.glob("*.yaml"))


@pytest.mark.parametrize("name", NAMES)
def test_short_run(name):
    scenario = load_scenario(name, {"simulation.duration": 0.24,
                                    "simulation.approach_only": True})
    result = simulate(scenario)
    expected = int(round(0.24 / scenario.simulation.log_period)) + 1
    assert result.time.size == expected
    assert result.time[-1] == pytest.approx(0.24)
    # The logged force is the scenario's true contact law at the logged states (Drake's contact:
    # none while the tool is clear of the box, as it is through the approach).
    if scenario.contact.type_name == "drake":
        assert np.all(result.z3 < result.z1) and np.all(result.contact_force == 0.0)
    else:
        true_contact = scenario.contact.build()
        np.testing.assert_allclose(result.contact_force,
                                   true_contact.force(result.z3 - result.z1),
                                   rtol=1e-9, atol=1e-9)
    # The environment starts where the scenario puts it and moves as its model says at first:
    # m z1'' = -k z1 (no contact, no velocity) at t = 0.
    z1_0 = scenario.environment.initial_state[0]
    assert result.z1[0] == pytest.approx(z1_0, abs=1e-9)
    assert result.z3[0] == pytest.approx(scenario.tool.initial_z3, abs=1e-6)
    e = scenario.environment
    dt = result.time[1] - result.time[0]
    acceleration = -e.stiffnesses[0] / e.masses[0] * z1_0
    assert result.z2[1] == pytest.approx(acceleration * dt, rel=0.05)
    # The monitor saw every integrator step, at least as many as the log has samples.
    assert result.contact.steps >= result.time.size - 1
    assert result.contact.peak_force >= result.contact_force.max()


@pytest.mark.parametrize("name", NAMES)
def test_diagram_wiring(name):
    built = build_diagram(load_scenario(name))
    diagram = built.diagram
    connections = diagram.connection_map()

    def source(port):
        """The output port feeding the input ``port``, as (system, index)."""
        return connections[(port.get_system(), port.get_index())]

    def key(port):
        return port.get_system(), port.get_index()

    # The contact force drives the environment; the contact reads both states (Drake's contact
    # is the multibody plant's own, and its force sensor the tool's weld).
    true_state = built.plant.environment_state
    if built.contact is None:
        assert built.scenario.contact.type_name == "drake"
        assert built.plant.sensed_force is built.environment.outputs["sensor_force"]
    else:
        contact_force = built.contact.outputs["contact_force"]
        if not built.scenario.faults.push_force:
            assert source(built.environment.inputs[built.plant.force_input][0]) == key(
                contact_force)
        for port in built.contact.inputs["environment_state"]:
            assert source(port) == key(true_state)
    # The controller's command reaches the tool (the ideal tool or the arm's inner loop)
    # through the safety supervisor, which watches the force the controller reads.
    controller = built.controller
    supervisor = built.supervisor
    assert source(built.tool.tool_acceleration) == key(supervisor.tool_acceleration)
    assert source(supervisor.command) == key(controller.tool_acceleration)
    for port in controller.input_ports("measured_force"):
        assert source(supervisor.measured_force) == source(port)
    assert (supervisor.recent_nis is not None) == (built.observer is not None)
    # Logging and the run monitor read these exported outputs.
    for output in ("environment_state", "tool_state", "contact_force", "measured_force",
                   "estimated_environment_state"):
        assert diagram.HasOutputPort(output), output
    # With an observer, the controller sees the estimate; without one, the truth.
    estimated = controller.input_ports("estimated_environment_state")
    if built.observer is not None:
        for port in estimated:
            assert source(port)[0] is built.observer
    else:
        for port in controller.input_ports("environment_state"):
            assert source(port) == key(true_state)


def test_simulate_refuses_a_diagram_built_from_another_scenario():
    built = build_diagram(load_scenario("ideal"))
    other = load_scenario("ideal", {"simulation.duration": 0.5})
    with pytest.raises(ValueError, match="^simulate: built is the diagram of scenario"):
        simulate(other, built=built)
