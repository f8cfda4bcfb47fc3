import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from active_damping.systems.plant.environment import LumpedMassEnvironment, LumpedMassModel, MassSpringDamperEnvironment


def test_derivatives_by_hand():
    system = MassSpringDamperEnvironment(mass=10.0, stiffness=2000.0, damping=3.0)
    context = system.CreateDefaultContext()
    system.set_initial_state(context, [0.02, 0.1])
    system.get_contact_force_input_port().FixValue(context, [5.0])
    derivatives = system.EvalTimeDerivatives(context).CopyToVector()
    np.testing.assert_allclose(derivatives, [0.1, (-2000 * 0.02 - 3 * 0.1 + 5.0) / 10.0])
    np.testing.assert_allclose(system.get_state_output_port().Eval(context), [0.02, 0.1])
    np.testing.assert_allclose(system.GetOutputPort("contact_point_state").Eval(context),
                               [0.02, 0.1])


def test_free_oscillation_matches_the_closed_form():
    m, k, d = 10.0, 2000.0, 3.0
    system = MassSpringDamperEnvironment(m, k, d)
    simulator = Simulator(system)
    context = simulator.get_mutable_context()
    system.set_initial_state(context, [0.02, 0.0])
    system.get_contact_force_input_port().FixValue(context, [0.0])
    simulator.get_mutable_integrator().set_target_accuracy(1e-9)
    simulator.AdvanceTo(1.0)
    zeta = d / (2 * np.sqrt(k * m))
    wn = np.sqrt(k / m)
    wd = wn * np.sqrt(1 - zeta**2)
    t = 1.0
    expected = 0.02 * np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t))
    assert context.get_continuous_state_vector()[0] == pytest.approx(expected, abs=1e-7)


def test_chain_matrices_and_energy_balance():
    model = LumpedMassModel([10.0, 5.0], [2000.0, 1000.0], [3.0, 1.0])
    # Mass 1 is tied to mass 2 by (2000, 3); mass 2 to the ground by (1000, 1).
    np.testing.assert_allclose(model.A[1], [-200.0, -0.3, 200.0, 0.3])
    np.testing.assert_allclose(model.A[3], [400.0, 0.6, -600.0, -0.8])
    np.testing.assert_allclose(model.B[:, 0], [0.0, 0.1, 0.0, 0.0])
    # Passivity: dE/dt = f_c v1 - (dissipation) <= f_c v1 for every state.
    rng = np.random.default_rng(1)
    for _ in range(50):
        x = rng.normal(size=4)
        f = rng.normal()
        xdot = model.derivatives(x, f)
        step = 1e-7
        rate = (model.energy(x + step * xdot) - model.energy(x - step * xdot)) / (2 * step)
        assert rate <= f * x[1] + 1e-6


def test_one_mass_chain_is_the_paper_environment():
    chain = LumpedMassModel([10.0], [2000.0], [3.0])
    np.testing.assert_allclose(chain.A, [[0, 1], [-200.0, -0.3]])


def test_chain_system_ports_and_initial_state():
    system = LumpedMassEnvironment([10.0, 5.0, 2.0], [2000.0, 1000.0, 500.0], [3.0, 1.0, 1.0])
    context = system.CreateDefaultContext()
    system.set_initial_state(context, [0.01, -0.2])
    assert system.get_state_output_port().size() == 6
    np.testing.assert_allclose(system.get_state_output_port().Eval(context), [0.01, -0.2, 0, 0, 0, 0])
    np.testing.assert_allclose(system.get_contact_point_state_output_port().Eval(context),
                               [0.01, -0.2])
    with pytest.raises(ValueError, match="initial state"):
        system.set_initial_state(context, [1.0, 2.0, 3.0])


@pytest.mark.parametrize("kwargs, field", [
    (dict(mass=-10.0), "mass"), (dict(stiffness=0.0), "stiffness"), (dict(damping=-1.0), "damping"),
])
def test_rejects_bad_parameters(kwargs, field):
    with pytest.raises(ValueError, match=field):
        MassSpringDamperEnvironment(**kwargs)


def test_chain_rejects_mismatched_lengths():
    with pytest.raises(ValueError, match="same length"):
        LumpedMassModel([1.0, 2.0], [1.0], [0.0, 0.0])
