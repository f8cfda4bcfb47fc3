"""The baseline controllers do what their names say."""

import numpy as np
import pytest

from active_damping.diagrams.builder import build_diagram
from active_damping.diagrams.running.simulation import simulate
from active_damping.diagrams.scenario.schema import load_scenario
from active_damping.systems.control.backstepping import SwitchedDampingLaw
from active_damping.systems.plant.contact import LinearContact, SmoothLinearContact
from active_damping.systems.control.damping import NoDamping
from active_damping.systems.control.impedance import (ImpedanceController, ImpedanceLaw,
                                                      ImpedanceParameters)


def test_force_regulation_is_the_switched_law_without_damping():
    contact = SmoothLinearContact(20000.0, 0.001)
    regulation = SwitchedDampingLaw(10.0, 2000.0, 6.0, contact, NoDamping(35.0))
    rng = np.random.default_rng(3)
    for _ in range(200):
        z1, z2, z3, z4 = rng.normal(0.0, [0.01, 0.2, 0.01, 0.2])
        force = max(0.0, rng.normal(10.0, 10.0))
        # With h = 0 every damping term vanishes: e_p is the force (or gap) error alone.
        e_p = regulation.position_error(z1, z2, z3, force)
        gap = z3 - z1 if z1 >= z3 else 0.0
        assert e_p == pytest.approx(float(contact.inverse(force)) + gap
                                    - regulation.stationary_penetration, abs=1e-15)
        assert regulation.desired_force(z2) == pytest.approx(15.0)


def test_force_regulation_asks_for_the_stationary_force_only():
    result = simulate(load_scenario("paper_synthetic", {"controller.type": "force_regulation",
                                                        "simulation.duration": 4.0}))
    contact = result.extra["controller_phase"] == 2.0
    assert np.any(contact)
    np.testing.assert_allclose(result.extra["desired_force"][contact], 15.0, atol=1e-9)


def test_impedance_law_is_a_spring_damper_to_a_target_set_for_the_preload():
    p = ImpedanceParameters(stiffness=1000.0, damping=200.0, mass=10.0, stationary_force=15.0)
    contact = LinearContact(10000.0)
    law = ImpedanceLaw(p, 2000.0, contact)
    # The target: the box pushed by 15 N, the contact's 15 N penetration and the spring's preload.
    assert law.target == pytest.approx(15.0 / 2000.0 + 15.0 / 10000.0 + 15.0 / 1000.0)
    # At the model's equilibrium the spring balances the measured force: no acceleration.
    z3 = 15.0 / 2000.0 + 15.0 / 10000.0
    assert law.control(z3, 0.0, 15.0) == pytest.approx(0.0, abs=1e-12)
    # M z3'' = K (z_t - z3) - D z4 - f.
    assert law.control(0.0, 0.1, 5.0) == pytest.approx(
        (1000.0 * law.target - 200.0 * 0.1 - 5.0) / 10.0)


def test_impedance_in_free_space_is_critically_damped():
    """Out of contact the tool approaches the target without overshoot (zeta = 1)."""
    p = ImpedanceParameters(stiffness=1000.0, damping=200.0, mass=10.0, start_time=0.0)
    controller = ImpedanceController(p, 2000.0, LinearContact(10000.0))
    context = controller.CreateDefaultContext()
    controller.get_measured_force_input_port().FixValue(context, [0.0])
    z3, z4, dt = -0.05, 0.0, 1e-4
    target = controller.law.target
    largest = -np.inf
    for step in range(int(1.0 / dt)):
        controller.get_tool_state_input_port().FixValue(context, [z3, z4])
        u = controller.evaluate(context, step * dt)[0]
        z4 += u * dt
        z3 += z4 * dt
        largest = max(largest, z3)
    assert z3 == pytest.approx(target, abs=1e-4)
    assert largest <= target + 1e-4


def test_impedance_holds_the_stationary_force_with_a_correct_model():
    scenario = load_scenario("ideal", {
        "controller.type": "impedance", "controller.start_time": 0.0, "simulation.duration": 4.0,
        "contact.type": "linear", "model.contact.type": "linear", "model.contact.stiffness": 1e4})
    result = simulate(scenario)
    assert result.metrics()["mean_final_force"] == pytest.approx(15.0, abs=0.1)


def test_full_state_reads_the_true_environment_state():
    built = build_diagram(load_scenario("paper_synthetic", {"controller.type": "full_state"}))
    (port,) = built.controller.input_ports("environment_state")
    source, _ = built.diagram.connection_map()[(port.get_system(), port.get_index())]
    assert source is built.environment.systems["chain"]
