import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from active_damping.systems.plant.tool import DoubleIntegratorTool


def test_derivatives_and_output():
    tool = DoubleIntegratorTool()
    context = tool.CreateDefaultContext()
    tool.set_initial_state(context, [-0.05, 0.2])
    tool.get_acceleration_input_port().FixValue(context, [3.0])
    np.testing.assert_allclose(tool.EvalTimeDerivatives(context).CopyToVector(), [0.2, 3.0])
    np.testing.assert_allclose(tool.get_state_output_port().Eval(context), [-0.05, 0.2])


def test_constant_acceleration_is_a_parabola():
    tool = DoubleIntegratorTool()
    simulator = Simulator(tool)
    context = simulator.get_mutable_context()
    tool.set_initial_state(context, [0.0, 1.0])
    tool.get_acceleration_input_port().FixValue(context, [-2.0])
    simulator.AdvanceTo(0.5)
    z = context.get_continuous_state_vector().CopyToVector()
    np.testing.assert_allclose(z, [0.5 - 0.25, 1.0 - 1.0], atol=1e-9)


def test_rejects_wrong_state_size():
    tool = DoubleIntegratorTool()
    with pytest.raises(ValueError, match="z3, z4"):
        tool.set_initial_state(tool.CreateDefaultContext(), [1.0])
