import numpy as np
import pytest

from active_damping.systems.plant.contact import ContactForce, HertzContact, LinearContact, SmoothLinearContact

MODELS = [LinearContact(10000.0), SmoothLinearContact(20000.0, 0.0005),
          SmoothLinearContact(5000.0, 0.003), HertzContact(2.0e6, 1.5), HertzContact(1.0e4, 1.0)]
DELTA = np.linspace(-0.01, 0.01, 4001)


def stiffness_bound(model, largest_delta):
    """K-bar of property (10): the spring's stiffness, or for Hertz the stiffness at the largest
    penetration of the range (K grows with delta)."""
    if isinstance(model, HertzContact):
        return model.coefficient * largest_delta ** (model.exponent - 1.0)
    return model.stiffness_value


@pytest.mark.parametrize("model", MODELS, ids=repr)
def test_properties_8_to_11(model):
    K = model.stiffness(DELTA)
    assert np.all(K >= 0)                                      # (8)
    assert np.all(K[DELTA < 0] == 0)                           # (9)
    assert np.all(K <= stiffness_bound(model, DELTA.max()))    # (10) on the range
    slope = model.force_derivative(DELTA[DELTA > 0])
    assert np.all(slope > 0)                                   # (11)
    force = model.force(DELTA)
    assert np.all(np.diff(force[DELTA > 0]) > 0)


@pytest.mark.parametrize("model", MODELS, ids=repr)
def test_inverse_undoes_force(model):
    delta = DELTA[DELTA > 1e-7]
    np.testing.assert_allclose(model.inverse(model.force(delta)), delta, rtol=1e-9, atol=1e-15)
    assert model.inverse(0.0) == 0.0
    assert model.inverse(-3.0) == 0.0


@pytest.mark.parametrize("model", MODELS[1:], ids=repr)
def test_stiffness_derivative_matches_finite_differences(model):
    delta = np.linspace(1e-5, 0.008, 500)
    step = 1e-8
    numeric = (model.stiffness(delta + step) - model.stiffness(delta - step)) / (2 * step)
    np.testing.assert_allclose(model.stiffness_derivative(delta), numeric, rtol=1e-5,
                               atol=1e-3 * model.stiffness(0.008))


def test_hand_computed_values():
    assert LinearContact(10000.0).force(0.002) == pytest.approx(20.0)
    smooth = SmoothLinearContact(20000.0, 0.001)
    assert smooth.stiffness(0.0005) == pytest.approx(10000.0)   # smootherstep(1/2) = 1/2
    assert smooth.force(0.002) == pytest.approx(40.0)
    assert smooth.stiffness_derivative(0.0005) == pytest.approx(20000.0 / 0.001 * 30 / 16)
    hertz = HertzContact(1.0e6, 1.5)
    assert hertz.force(1e-4) == pytest.approx(1.0e6 * 1e-6)
    assert hertz.stiffness_derivative(1e-4) == pytest.approx(0.5e6 / 1e-2)


@pytest.mark.parametrize("make, message", [
    (lambda: LinearContact(-1.0), "stiffness"),
    (lambda: LinearContact(0.0), "stiffness"),
    (lambda: SmoothLinearContact(1000.0, 0.0), "transition"),
    (lambda: HertzContact(-5.0, 1.5), "coefficient"),
    (lambda: HertzContact(1.0e6, 0.5), "exponent"),
])
def test_constructors_reject_parameters_that_break_the_properties(make, message):
    with pytest.raises(ValueError, match=message):
        make()


def test_contact_force_system():
    system = ContactForce(LinearContact(10000.0))
    context = system.CreateDefaultContext()
    system.get_environment_state_input_port().FixValue(context, [0.001, 0.3])
    system.get_tool_state_input_port().FixValue(context, [0.0035, -0.1])
    assert system.get_contact_force_output_port().Eval(context)[0] == pytest.approx(25.0)
    system.get_tool_state_input_port().FixValue(context, [0.0005, -0.1])
    assert system.get_contact_force_output_port().Eval(context)[0] == 0.0
    assert system.GetInputPort("environment_state").size() == 2
    assert system.GetOutputPort("contact_force").size() == 1


@pytest.mark.parametrize("model", MODELS, ids=repr)
def test_scalar_and_array_paths_agree(model):
    delta = np.linspace(-0.002, 0.006, 801)
    forces = model.force(delta)
    np.testing.assert_allclose([model.force(d) for d in delta], forces, rtol=1e-12)
    np.testing.assert_allclose([model.stiffness_derivative(d) for d in delta],
                               model.stiffness_derivative(delta), rtol=1e-12)
    np.testing.assert_allclose([model.inverse(f) for f in forces], model.inverse(forces),
                               rtol=1e-9, atol=1e-15)


def test_reference_stiffness():
    assert LinearContact(10000.0).reference_stiffness() == 10000.0
    assert SmoothLinearContact(20000.0, 0.001).reference_stiffness() == 20000.0
    hertz = HertzContact(1.0e6, 1.5)
    # The secant at 1 mm: the force there over the penetration.
    assert hertz.reference_stiffness() == pytest.approx(hertz.force(1e-3) / 1e-3)


def test_the_linear_contact_in_cpp_gives_the_same_force():
    """LinearContactForce (Drake's primitives) is the law's fast path: equal to the law over the
    grid of penetrations DELTA, at several environment states, never negative."""
    from active_damping.systems.plant.contact import LinearContactForce
    model = LinearContact(10000.0)
    fast, reference = LinearContactForce(model), ContactForce(model)
    for system in (fast, reference):
        system.context = system.CreateDefaultContext()
    for z1, z2 in ((0.0, 0.0), (0.004, 0.2), (-0.018, -0.3)):
        for delta in DELTA[::10]:
            values = []
            for system in (fast, reference):
                system.get_environment_state_input_port().FixValue(system.context, [z1, z2])
                system.get_tool_state_input_port().FixValue(system.context, [z1 + delta, -0.1])
                values.append(system.get_contact_force_output_port().Eval(system.context)[0])
            assert values[0] == pytest.approx(values[1], abs=1e-12)
            assert values[0] == pytest.approx(float(model.force((z1 + delta) - z1)), abs=1e-12)
            assert values[0] >= 0.0


@pytest.mark.parametrize("model", [m for m in MODELS if not isinstance(m, LinearContact)],
                         ids=repr)
def test_the_smooth_and_hertz_contacts_in_cpp_give_the_same_force(model):
    """contact_force_system evaluates a law with a symbolic form in C++ (SymbolicContactForce):
    the same force as the Python ContactForce over the penetrations of DELTA, 0 out of contact
    (not -0)."""
    from active_damping.systems.plant.contact import SymbolicContactForce, contact_force_system
    fast = contact_force_system(model)
    assert isinstance(fast, SymbolicContactForce)
    fast_context = fast.CreateDefaultContext()
    fast.get_environment_state_input_port().FixValue(fast_context, [0.004, 0.2])
    forces = []
    for delta in DELTA[::20]:
        fast.get_tool_state_input_port().FixValue(fast_context, [0.004 + delta, -0.1])
        forces.append(fast.get_contact_force_output_port().Eval(fast_context)[0])
    forces = np.array(forces)
    expected = model.force(0.004 + DELTA[::20] - 0.004)
    np.testing.assert_allclose(forces, expected, rtol=1e-13, atol=1e-12)
    assert np.all(np.signbit(forces[DELTA[::20] <= 0]) == False)  # noqa: E712


def test_a_law_without_a_symbolic_form_is_evaluated_in_python():
    from active_damping.systems.plant.contact import ContactModel, contact_force_system

    class Cubic(ContactModel):
        def stiffness(self, delta):
            return 1e6 * max(float(delta), 0.0) ** 2

        def stiffness_derivative(self, delta):
            return 2e6 * max(float(delta), 0.0)

    assert Cubic().symbolic_force(0.001) is None
    assert isinstance(contact_force_system(Cubic()), ContactForce)


@pytest.mark.parametrize("model", MODELS, ids=repr)
def test_scalar_terms_are_the_stiffness_its_derivative_and_the_force(model):
    for delta in DELTA[::50]:
        delta = float(delta)
        assert model.scalar_terms(delta) == (model.stiffness(delta),
                                             model.stiffness_derivative(delta),
                                             model.force(delta))
