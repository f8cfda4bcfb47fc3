"""The force PI baseline: a PI loop on the measured force alone, through a velocity loop, with no
environment model."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from active_damping.diagrams.running.simulation import simulate
from active_damping.diagrams.scenario.schema import ScenarioError, load_scenario
from active_damping.systems.control.controllers import APPROACH, CONTACT, HOVER
from active_damping.systems.control.force_pi import (ForcePIController, ForcePILaw,
                                                     ForcePIParameters)
from active_damping.systems.parameters import ParameterError


def test_the_law_is_a_pi_on_the_force_error_through_a_velocity_loop():
    p = ForcePIParameters(proportional_gain=0.002, integral_gain=0.01, velocity_gain=50.0,
                          stationary_force=15.0)
    law = ForcePILaw(p)
    # In contact: v_d = k_p (f_s - f_m) + k_i I, u = k_v (v_d - z4).
    assert law.commanded_speed(10.0, 0.5) == pytest.approx(0.002 * 5.0 + 0.01 * 0.5)
    assert law.control(0.01, 10.0, 0.5) == pytest.approx(50.0 * (0.015 - 0.01))
    # Out of contact it closes at k_p f_s, whatever the integral, and the integral is held.
    assert law.commanded_speed(0.0, 3.0) == pytest.approx(0.002 * 15.0)
    assert law.integral_step(0.0, 3.0) == 3.0
    assert law.integral_step(20.0, 3.0) == pytest.approx(3.0 - 5.0 * p.control_period)
    assert ForcePILaw(ForcePIParameters(approach_speed=0.02)).commanded_speed(0.0, 0.0) == 0.02


def test_the_controller_integrates_the_error_in_contact_only():
    controller = ForcePIController(ForcePIParameters(start_time=0.0))
    simulator = Simulator(controller)
    context = simulator.get_mutable_context()
    controller.get_tool_state_input_port().FixValue(context, [0.0, 0.0])
    force = controller.get_measured_force_input_port()
    force.FixValue(context, [0.0])
    simulator.AdvanceTo(0.0199)                  # updates at 0, 4, ..., 16 ms: out of contact
    assert controller.integral(context) == 0.0
    assert controller.evaluate(context, 0.02)[1:] == (15.0, APPROACH)
    force.FixValue(context, [10.0])
    simulator.AdvanceTo(0.0399)                  # five updates in contact, 5 N short each
    assert controller.integral(context) == pytest.approx(5 * 5.0 * 0.004)
    # The command held is the last update's, made with the integral before it.
    law = controller.law
    assert context.get_discrete_state(0).GetAtIndex(0) == pytest.approx(
        law.control(0.0, 10.0, 4 * 5.0 * 0.004))
    assert controller.evaluate(context, 0.04)[2] == CONTACT


def test_before_its_start_it_hovers_and_does_not_integrate():
    controller = ForcePIController(ForcePIParameters(start_time=1.0))
    simulator = Simulator(controller)
    context = simulator.get_mutable_context()
    controller.get_tool_state_input_port().FixValue(context, [-0.05, 0.0])
    controller.get_measured_force_input_port().FixValue(context, [5.0])
    simulator.AdvanceTo(0.5)
    assert controller.evaluate(context, 0.5)[2] == HOVER
    assert controller.integral(context) == 0.0


@pytest.mark.parametrize("overrides, field", [
    ({"controller.velocity_gain": 600.0}, "controller.velocity_gain"),
    ({"controller.proportional_gain": 0.01}, "controller.proportional_gain"),
    ({"controller.integral_gain": -1.0}, "controller.integral_gain"),
    ({"controller.approach_speed": 0.0}, "controller.approach_speed"),
    ({"controller.stationary_force": 0.0}, "controller.approach_speed"),
])
def test_inconsistent_gains_are_refused_naming_the_field(overrides, field):
    with pytest.raises(ScenarioError) as error:
        load_scenario("paper_synthetic", {"controller.type": "force_pi", **overrides})
    message = str(error.value)
    assert field in message and "\n" not in message


def test_the_sampled_velocity_loop_bound():
    with pytest.raises(ParameterError, match="2 / control_period"):
        ForcePIParameters(velocity_gain=500.0, control_period=0.004).validate()


def test_it_holds_the_stationary_force_and_leaves_the_box_nothing_to_track():
    result = simulate(load_scenario("paper_synthetic", {"controller.type": "force_pi",
                                                        "simulation.duration": 5.0}))
    metrics = result.metrics()
    assert metrics["mean_final_force"] == pytest.approx(15.0, abs=0.5)
    # It asks for the stationary force and nothing else: the tool's work on the box is the
    # force error's and the stationary force's alone.
    contact = result.extra["controller_phase"] == CONTACT
    np.testing.assert_array_equal(result.extra["desired_force"][contact], 15.0)
    assert metrics["energy_removed_by_desired_force_variation"] == 0.0
    assert metrics["energy_removed_by_force_error"] > 0.0
