"""The ideal robot of Section III: a feedback-linearised tool tip, a double integrator (Eqs. 4-5)."""

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import LinearSystem


class DoubleIntegratorTool(Diagram):
    """Tool tip position z3 along the contact normal with dz3/dt = z4, dz4/dt = u (Eqs. 4-5).

    .. pydrake_system::

        name: DoubleIntegratorTool
        input_ports:
        - acceleration
        output_ports:
        - state

    A Drake ``LinearSystem`` (C++), wrapped with the named ports: ``state`` is [z3, z4].
    """

    def __init__(self):
        super().__init__()
        builder = DiagramBuilder()
        integrator = builder.AddNamedSystem("double_integrator", LinearSystem(
            A=np.array([[0.0, 1.0], [0.0, 0.0]]), B=np.array([[0.0], [1.0]]), C=np.eye(2),
            D=np.zeros((2, 1))))
        builder.ExportInput(integrator.get_input_port(), "acceleration")
        builder.ExportOutput(integrator.get_output_port(), "state")
        builder.BuildInto(self)

    def get_acceleration_input_port(self):
        return self.GetInputPort("acceleration")

    def get_state_output_port(self):
        return self.GetOutputPort("state")

    def set_initial_state(self, context, state):
        state = np.asarray(state, dtype=float).ravel()
        if state.size != 2:
            raise ValueError(f"tool state must be [z3, z4], got {state.size} entries")
        context.SetContinuousState(state)
