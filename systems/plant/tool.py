"""The ideal robot of Section III: a feedback-linearised tool tip, a double integrator (Eqs. 4-5)."""

import numpy as np
from pydrake.systems.primitives import LinearSystem

from active_damping.systems.parts import PartDiagram, Ports, named


class DoubleIntegratorTool(PartDiagram):
    """Tool tip position z3 along the contact normal with dz3/dt = z4, dz4/dt = u (Eqs. 4-5).

    .. pydrake_system::

        name: DoubleIntegratorTool
        input_ports:
        - acceleration
        output_ports:
        - state

    A Drake ``LinearSystem`` (C++), wrapped with the named ports: ``state`` is [z3, z4].
    :meth:`add_to` adds the LinearSystem alone to a builder.
    """

    @staticmethod
    def add_to(builder, prefix=""):
        integrator = builder.AddNamedSystem(named(prefix, "double_integrator"), LinearSystem(
            A=np.array([[0.0, 1.0], [0.0, 0.0]]), B=np.array([[0.0], [1.0]]), C=np.eye(2),
            D=np.zeros((2, 1))))
        return Ports({"acceleration": [integrator.get_input_port()]},
                     {"state": integrator.get_output_port()}, {"integrator": integrator})

    def get_acceleration_input_port(self):
        return self.GetInputPort("acceleration")

    def get_state_output_port(self):
        return self.GetOutputPort("state")

    def set_initial_state(self, context, state):
        set_double_integrator_state(context, state)


def set_double_integrator_state(context, state):
    """Sets [z3, z4] in the context of the tool (or of its LinearSystem, added alone)."""
    state = np.asarray(state, dtype=float).ravel()
    if state.size != 2:
        raise ValueError(f"tool state must be [z3, z4], got {state.size} entries")
    context.SetContinuousState(state)
