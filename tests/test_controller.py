import numpy as np
import pytest

from active_damping.systems.plant.contact import HertzContact, LinearContact, SmoothLinearContact
from active_damping.systems.control.controllers import BacksteppingLaw, FullStateBacksteppingController, HoverLaw
from active_damping.systems.control.damping import DampingFunction


def make_law(contact=None, damping_function=None, **gains):
    contact = contact or SmoothLinearContact(10000.0, 0.0005)
    damping_function = damping_function or DampingFunction(10000.0)
    return BacksteppingLaw(10.0, 2000.0, 3.0, contact, damping_function, **gains)


def closed_loop_rate(law, z):
    u = law.control(z)
    return np.array([z[1], law.environment_acceleration(z[0], z[1], z[2] - z[0]), z[3], u])


def random_states(rng, count):
    z1 = rng.uniform(-0.02, 0.02, count)
    return np.column_stack([z1, rng.uniform(-0.3, 0.3, count),
                            z1 + rng.uniform(-0.01, 0.004, count), rng.uniform(-0.3, 0.3, count)])


@pytest.mark.parametrize("contact", [SmoothLinearContact(10000.0, 0.0005), HertzContact(3e6, 1.5),
                                     SmoothLinearContact(20000.0, 0.002)], ids=repr)
@pytest.mark.parametrize("gains", [dict(), dict(k3=10.0, k4=30.0, p3=20000.0, p4=50.0),
                                   dict(k3=40.0, k4=5.0, p3=80000.0)])
def test_control_makes_eps4_decay_at_rate_k4(contact, gains):
    """The defining property of Eq. (30): d eps4/dt = -k4 eps4 along the closed loop, checked by
    differentiating eps4 numerically along the closed-loop vector field."""
    law = make_law(contact, **gains)
    rng = np.random.default_rng(7)
    step = 1e-7
    for z in random_states(rng, 200):
        zdot = closed_loop_rate(law, z)
        numeric = (law.terms(z + step * zdot).eps4 - law.terms(z - step * zdot).eps4) / (2 * step)
        expected = -law.k4 * law.terms(z).eps4
        assert numeric == pytest.approx(expected, rel=1e-5, abs=1e-5)


def test_lyapunov_rate_is_equation_31_and_non_positive():
    law = make_law()
    rng = np.random.default_rng(3)
    step = 1e-7
    for z in random_states(rng, 300):
        zdot = closed_loop_rate(law, z)
        numeric = (law.lyapunov(z + step * zdot) - law.lyapunov(z - step * zdot)) / (2 * step)
        bound = law.lyapunov_rate_bound(z)
        assert numeric == pytest.approx(bound, rel=1e-5, abs=1e-6)
        assert bound <= 1e-9


def test_terms_by_hand():
    law = make_law(LinearContact(10000.0), DampingFunction(10000.0))
    z = np.array([0.01, 0.1, 0.013, 0.0])   # moving away: h = 0
    t = law.terms(z)
    assert t.delta == pytest.approx(0.003)
    assert t.f2 == pytest.approx((-2000 * 0.01 - 3 * 0.1 + 30.0) / 10.0)
    assert t.h == 0.0 and t.alpha1 == pytest.approx(0.01)
    assert t.eps3 == pytest.approx(0.003)
    assert t.eps4 == pytest.approx(-0.1 + 20 * 0.003 + 10000 * 0.1 / 40000)
    V = 0.5 * 2000 * 0.01**2 + 0.5 * 10 * 0.1**2 + 0.5 * 40000 * 0.003**2 + 0.5 * 25 * t.eps4**2
    assert law.lyapunov(z) == pytest.approx(V)


def test_p4_defaults_to_smallest_admissible_and_smaller_is_rejected():
    law = make_law(k3=20.0, k4=20.0, p3=40000.0)
    assert law.p4 == pytest.approx(25.0)
    with pytest.raises(ValueError, match="p4: must be >= p3 / \\(4 k3 k4\\)"):
        make_law(p4=24.0)
    for name in ("k3", "k4", "p3"):
        with pytest.raises(ValueError, match=name):
            make_law(**{name: 0.0})
    with pytest.raises(ValueError, match="mass"):
        BacksteppingLaw(-1.0, 2000.0, 3.0, LinearContact(1e4), DampingFunction(1e4))


def test_leaf_system_ports_and_output():
    contact = SmoothLinearContact(10000.0, 0.0005)
    h = DampingFunction(10000.0)
    controller = FullStateBacksteppingController(10.0, 2000.0, 3.0, contact, h)
    context = controller.CreateDefaultContext()
    z = np.array([0.005, -0.1, 0.006, -0.05])
    controller.get_environment_state_input_port().FixValue(context, z[:2])
    controller.get_tool_state_input_port().FixValue(context, z[2:])
    u = controller.get_tool_acceleration_output_port().Eval(context)[0]
    assert u == pytest.approx(controller.law.control(z))
    assert controller.lyapunov(z) == pytest.approx(controller.law.lyapunov(z))
    assert controller.HasDirectFeedthrough(0, 0)


def test_hover_law_before_start_time():
    hover = HoverLaw(position=-0.05, stiffness=400.0, damping=40.0)
    controller = FullStateBacksteppingController(
        10.0, 2000.0, 3.0, LinearContact(1e4), DampingFunction(1e4), start_time=2.0, hover=hover)
    context = controller.CreateDefaultContext()
    controller.get_environment_state_input_port().FixValue(context, [0.01, 0.0])
    controller.get_tool_state_input_port().FixValue(context, [-0.04, 0.1])
    context.SetTime(1.0)
    assert controller.get_tool_acceleration_output_port().Eval(context)[0] == pytest.approx(
        -400.0 * 0.01 - 40.0 * 0.1)
    context.SetTime(2.0)
    assert controller.get_tool_acceleration_output_port().Eval(context)[0] == pytest.approx(
        controller.law.control([0.01, 0.0, -0.04, 0.1]))


@pytest.mark.parametrize("contact", [SmoothLinearContact(10000.0, 0.0005), HertzContact(3e6, 1.5),
                                     LinearContact(1e4)], ids=repr)
@pytest.mark.parametrize("two_sided", [False, True])
def test_the_law_in_cpp_is_the_python_controller(contact, two_sided):
    """SymbolicFullStateController evaluates the law's own formulas in C++: the Python
    controller's output at random states, before start_time (hover) and after, to rounding."""
    from active_damping.systems.control.controllers import SymbolicFullStateController
    hover = HoverLaw(position=-0.05, stiffness=400.0, damping=40.0)
    python = FullStateBacksteppingController(
        10.0, 2000.0, 3.0, contact, DampingFunction(10000.0, two_sided=two_sided),
        start_time=1.0, hover=hover)
    cpp = SymbolicFullStateController.from_controller(python)
    contexts = python.CreateDefaultContext(), cpp.CreateDefaultContext()
    for z in random_states(np.random.default_rng(4), 300):
        for time in (0.5, 1.0, 1.5):
            values = []
            for system, context in zip((python, cpp), contexts):
                context.SetTime(time)
                system.get_environment_state_input_port().FixValue(context, z[:2])
                system.get_tool_state_input_port().FixValue(context, z[2:])
                values.append(system.get_tool_acceleration_output_port().Eval(context)[0])
            assert values[1] == pytest.approx(values[0], rel=1e-12, abs=1e-9)
    assert cpp.lyapunov(z) == python.lyapunov(z)


def test_a_law_without_a_symbolic_form_stays_in_python():
    from active_damping.systems.control.controllers import SymbolicFullStateController

    class PythonOnly:
        """A damping function with the three scalar methods only."""
        max_force = 35.0

        def value(self, v):
            return 0.0

        derivative = second_derivative = value

    controller = FullStateBacksteppingController(10.0, 2000.0, 3.0, LinearContact(1e4),
                                                 PythonOnly())
    assert SymbolicFullStateController.from_controller(controller) is None
    # Its three scalar methods serve the Python law: the same u as NoDamping's at-once terms.
    from active_damping.systems.control.damping import NoDamping
    for z in random_states(np.random.default_rng(5), 20):
        assert controller.law.control(z) == make_law(LinearContact(1e4), NoDamping()).control(z)


def test_the_hover_controller_is_the_hover_law_on_the_tool_state():
    """HoverController: tool_acceleration = -k (z3 - z3_ref) - d z4 at every state, no damping law
    and no other input."""
    from active_damping.systems.control.controllers import HoverController
    law = HoverLaw(position=-0.04, stiffness=300.0, damping=30.0)
    controller = HoverController(law)
    assert controller.num_input_ports() == 1 and controller.num_output_ports() == 1
    context = controller.CreateDefaultContext()
    for z3, z4 in ((-0.04, 0.0), (-0.05, 0.1), (0.01, -0.3)):
        controller.get_tool_state_input_port().FixValue(context, [z3, z4])
        value = controller.get_tool_acceleration_output_port().Eval(context)[0]
        assert value == pytest.approx(-300.0 * (z3 + 0.04) - 30.0 * z4, abs=1e-12)
    # Without a law it holds the tool with the default hover law.
    default = HoverController()
    default_context = default.CreateDefaultContext()
    z3 = HoverLaw().position
    default.get_tool_state_input_port().FixValue(default_context, [z3, 0.0])
    assert default.get_tool_acceleration_output_port().Eval(default_context)[0] == 0.0
