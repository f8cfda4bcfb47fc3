import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from active_damping.systems.plant.contact import LinearContact, SmoothLinearContact
from active_damping.systems.control.controllers import (BacksteppingLaw, HoverLaw, SwitchedDampingController,
                                SwitchedDampingLaw)
from active_damping.systems.control.damping import DampingFunction


def exact_pair(two_sided=False):
    contact = SmoothLinearContact(10000.0, 0.0005)
    h = DampingFunction(10000.0, two_sided=two_sided)
    full = BacksteppingLaw(10.0, 2000.0, 3.0, contact, h)
    switched = SwitchedDampingLaw(10.0, 2000.0, 3.0, contact, h, stationary_force=0.0)
    return full, switched


@pytest.mark.parametrize("two_sided", [False, True])
def test_with_exact_state_and_model_it_is_the_full_state_law(two_sided):
    """Eq. (55) with e_p = Psi^-1(f) - h (in contact) or z3 - z1 - h (before contact) is Eq. (30)
    when the estimate is the truth and the force is measured exactly."""
    full, switched = exact_pair(two_sided)
    rng = np.random.default_rng(5)
    for _ in range(300):
        z1 = rng.uniform(-0.02, 0.02)
        z = np.array([z1, rng.uniform(-0.3, 0.3), z1 + rng.uniform(-0.02, 0.003),
                      rng.uniform(-0.3, 0.3)])
        force = float(full.contact_model.force(z[2] - z[0]))
        expected = full.control(z)
        got = switched.control(z[0], z[1], z[2], z[3], force)
        assert got == pytest.approx(expected, rel=1e-7, abs=1e-7)


def test_stationary_force_is_an_equilibrium_despite_model_errors():
    model_contact = SmoothLinearContact(20000.0, 0.002)    # true contact: linear 10000 N/m
    h = DampingFunction(20000.0, two_sided=True, release_force=10.0)
    law = SwitchedDampingLaw(10.0, 2000.0, 6.0, model_contact, h, stationary_force=15.0)
    true_contact = LinearContact(10000.0)
    z1 = 15.0 / 2000.0
    z3 = z1 + float(true_contact.inverse(15.0))
    assert law.control(z1, 0.0, z3, 0.0, 15.0) == pytest.approx(0.0, abs=1e-9)
    # At a quasi-static state (the spring balancing the force) more force than wanted pulls the
    # tool back and less pushes it in.
    for force, sign in ((17.0, -1.0), (13.0, 1.0)):
        z1 = force / 2000.0
        z3 = z1 + float(true_contact.inverse(force))
        assert sign * law.control(z1, 0.0, z3, 0.0, force) > 0


def test_position_error_by_hand():
    contact = LinearContact(20000.0)
    h = DampingFunction(20000.0)
    law = SwitchedDampingLaw(10.0, 2000.0, 6.0, contact, h, stationary_force=15.0,
                             approach_speed=0.06)
    stationary = 15.0 / 20000.0
    # Before contact: the gap (tool short of the estimated surface), limited by the approach speed.
    assert law.position_error(0.0, 0.1, -0.002, 0.0) == pytest.approx(-0.002 - stationary)
    limit = 0.06 * 40.0 / 400.0
    assert law.position_error(0.0, 0.1, -0.05, 0.0) == pytest.approx(-limit - stationary)
    # In contact: the penetration from the measured force; the estimate says nothing then.
    assert law.position_error(0.0, 0.1, 0.003, 10.0) == pytest.approx(10.0 / 20000 - stationary)
    # Moving towards the tool: h > 0 asks for more penetration.
    assert law.position_error(0.0, -0.1, 0.003, 10.0) < law.position_error(0.0, 0.1, 0.003, 10.0)


def test_rejects_inconsistent_parameters():
    h = DampingFunction(20000.0, max_force=35.0)
    contact = LinearContact(20000.0)
    with pytest.raises(ValueError, match="stationary_force"):
        SwitchedDampingLaw(10.0, 2000.0, 6.0, contact, h, stationary_force=40.0)
    with pytest.raises(ValueError, match="approach_speed"):
        SwitchedDampingLaw(10.0, 2000.0, 6.0, contact, h, approach_speed=-1.0)
    with pytest.raises(ValueError, match="control_period"):
        SwitchedDampingController(10.0, 2000.0, 6.0, contact, h, control_period=0.0)


def make_controller(start_time):
    h = DampingFunction(20000.0)
    return SwitchedDampingController(
        10.0, 2000.0, 6.0, LinearContact(20000.0), h, stationary_force=15.0,
        control_period=0.004, start_time=start_time,
        hover=HoverLaw(position=-0.05, stiffness=400.0, damping=40.0))


def test_discrete_update_holds_the_output_and_hovers_before_start():
    controller = make_controller(start_time=0.008)
    context = controller.CreateDefaultContext()
    controller.get_estimated_environment_state_input_port().FixValue(context, [0.01, 0.0])
    controller.get_tool_state_input_port().FixValue(context, [-0.04, 0.0])
    controller.get_measured_force_input_port().FixValue(context, [0.0])
    assert not controller.HasDirectFeedthrough(0, 0)
    simulator = Simulator(controller, context)
    simulator.AdvanceTo(0.0041)
    hover = -400.0 * (-0.04 + 0.05)
    assert controller.get_tool_acceleration_output_port().Eval(context)[0] == pytest.approx(hover)
    # A new input is not seen until the next sample.
    controller.get_tool_state_input_port().FixValue(context, [-0.03, 0.0])
    assert controller.get_tool_acceleration_output_port().Eval(context)[0] == pytest.approx(hover)
    simulator.AdvanceTo(0.0081)   # the update at t = 8 ms runs the damping law
    expected = controller.law.control(0.01, 0.0, -0.03, 0.0, 0.0)
    assert controller.get_tool_acceleration_output_port().Eval(context)[0] == pytest.approx(expected)


def test_update_times_in_a_diagram():
    builder = DiagramBuilder()
    controller = builder.AddSystem(make_controller(start_time=0.0))
    for port, value in ((controller.get_estimated_environment_state_input_port(), [0.0, 0.0]),
                        (controller.get_tool_state_input_port(), [-0.01, 0.0]),
                        (controller.get_measured_force_input_port(), [0.0])):
        source = builder.AddSystem(ConstantVectorSource(value))
        builder.Connect(source.get_output_port(), port)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    updates = []
    simulator.set_monitor(lambda context: updates.append(context.get_time()))
    simulator.AdvanceTo(0.02)
    times = np.unique(np.round(updates, 9))
    np.testing.assert_allclose(times, np.arange(0.0, 0.0201, 0.004), atol=1e-9)


def test_a_contact_threshold_treats_small_forces_as_no_contact():
    from active_damping.systems.control.backstepping import SwitchedDampingLaw
    from active_damping.systems.plant.contact import SmoothLinearContact
    from active_damping.systems.control.damping import DampingFunction
    contact = SmoothLinearContact(20000.0, 0.001)
    h = DampingFunction(20000.0)
    plain = SwitchedDampingLaw(10.0, 2000.0, 6.0, contact, h)
    guarded = SwitchedDampingLaw(10.0, 2000.0, 6.0, contact, h, contact_threshold=2.0)
    state = (0.005, -0.1, -0.02, 0.05)
    assert guarded.control(*state, 1.5) == pytest.approx(plain.control(*state, 0.0))
    assert guarded.control(*state, 1.5) != pytest.approx(plain.control(*state, 1.5))
    assert guarded.control(*state, 5.0) == pytest.approx(plain.control(*state, 5.0))
