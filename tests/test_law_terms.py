"""The switched law's terms (Eq. 55) as signals, and the tool's work split by the parts of the
contact force."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from active_damping.diagrams.running.results import tool_work_split
from active_damping.diagrams.running.simulation import simulate
from active_damping.diagrams.scenario.schema import load_scenario
from active_damping.systems.control.backstepping import LAW_TERMS, SwitchedDampingLaw
from active_damping.systems.control.controllers import SwitchedDampingController
from active_damping.systems.control.damping import DampingFunction
from active_damping.systems.plant.contact import SmoothLinearContact


def _law_arguments():
    contact = SmoothLinearContact(20000.0, 0.001)
    return (10.0, 2000.0, 6.0, contact, DampingFunction(20000.0, 200.0, max_force=35.0))


def test_the_terms_add_up_to_the_law_bit_for_bit():
    law = SwitchedDampingLaw(*_law_arguments(), approach_speed=0.05)
    rng = np.random.default_rng(5)
    for _ in range(500):
        z1, z2, z3, z4 = rng.normal(0.0, [0.01, 0.2, 0.01, 0.2])
        force = max(0.0, rng.normal(10.0, 15.0))
        parameters = None if rng.random() < 0.5 else tuple(rng.uniform([8, 1500, 1], [12, 2500, 9]))
        terms = law.control_terms(z1, z2, z3, z4, force, parameters)
        assert len(terms) == len(LAW_TERMS)
        total = 0.0
        for term in terms:
            total += term
        assert total == law.control(z1, z2, z3, z4, force, parameters)


def test_the_controller_holds_the_terms_beside_u_and_zero_while_hovering():
    controller = SwitchedDampingController(*_law_arguments(), start_time=0.01)
    simulator = Simulator(controller)
    context = simulator.get_mutable_context()
    controller.get_estimated_environment_state_input_port().FixValue(context, [0.012, -0.1])
    controller.get_tool_state_input_port().FixValue(context, [0.013, 0.02])
    controller.get_measured_force_input_port().FixValue(context, [8.0])
    terms = controller.get_law_terms_output_port()
    u = controller.get_tool_acceleration_output_port()
    simulator.AdvanceTo(0.005)                          # hovering
    assert np.all(terms.Eval(context) == 0.0) and u.Eval(context)[0] != 0.0
    simulator.AdvanceTo(0.015)                          # the law
    held = terms.Eval(context)
    assert np.all(held != 0.0)
    assert sum(held) == pytest.approx(u.Eval(context)[0], rel=1e-15)


def test_a_run_logs_each_term():
    result = simulate(load_scenario("paper_synthetic", {"simulation.duration": 2.5}))
    before = result.time < 2.0 - 1e-9
    for name in LAW_TERMS:
        values = result.extra[f"law_term_{name}"]
        assert values.shape == result.time.shape
        assert np.all(values[before] == 0.0)
    assert np.any(result.extra["law_term_cross_rate"] != 0.0)   # in contact from ~2.25 s


def test_the_tool_work_splits_into_stationary_variation_and_error():
    time = np.arange(6) * 0.004
    z1 = np.array([0.0, 0.001, 0.003, 0.002, 0.0, -0.001])
    # In contact from the middle of the second step (the penetration crosses 0 halfway) on.
    penetration = np.array([-0.002, -0.001, 0.001, 0.002, 0.001, 0.001])
    # Logged at t_k: the value held over the step that ends at t_k.
    desired = np.array([0.0, 0.0, 15.0, 18.0, 25.0, 15.0])
    split = tool_work_split(time, z1, penetration, desired, 15.0, 0.006, removed_by_tool=0.5)
    moved = np.array([0.0, 0.5 * 0.002, -0.001, -0.002, -0.001])
    assert split["energy_removed_by_stationary_force"] == pytest.approx(-15.0 * moved.sum())
    assert split["energy_removed_by_desired_force_variation"] == pytest.approx(
        -np.dot([0.0, 0.0, 3.0, 10.0, 0.0], moved))
    assert sum(split.values()) == pytest.approx(0.5)
    assert tool_work_split(time, z1, penetration, desired, 15.0, None, 0.5) == {}


def test_the_logged_desired_force_is_the_one_held_over_the_step_that_ends_there():
    """What tool_work_split assumes of the log: at t_k a periodic log sees the sampled law's
    output from before its update at t_k."""
    result = simulate(load_scenario("paper_synthetic", {"simulation.duration": 2.4}))
    controller_updates = np.round(result.time / 0.004)
    assert np.allclose(controller_updates * 0.004, result.time)    # the log is on the law's clock
    phase = result.extra["controller_phase"]
    # The law's first update (at 2 s) shows in the log one sample later.
    start = int(np.argmax(phase > 0))
    assert result.time[start] == pytest.approx(2.004)
