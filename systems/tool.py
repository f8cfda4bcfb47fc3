"""The ideal robot of Section III: a feedback-linearised tool tip, a double integrator (Eqs. 4-5)."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem


class DoubleIntegratorTool(LeafSystem):
    """Tool tip position z3 along the contact normal with dz3/dt = z4, dz4/dt = u (Eqs. 4-5).

    .. pydrake_system::

        name: DoubleIntegratorTool
        input_ports:
        - acceleration
        output_ports:
        - state
    """

    def __init__(self):
        super().__init__()
        self.DeclareContinuousState(2)
        self._acceleration = self.DeclareVectorInputPort("acceleration", 1)
        self._state = self.DeclareVectorOutputPort(
            "state", 2, self._calc_state, prerequisites_of_calc={self.xc_ticket()})

    def get_acceleration_input_port(self):
        return self._acceleration

    def get_state_output_port(self):
        return self._state

    def set_initial_state(self, context, state):
        state = np.asarray(state, dtype=float).ravel()
        if state.size != 2:
            raise ValueError(f"tool state must be [z3, z4], got {state.size} entries")
        context.SetContinuousState(state)

    def DoCalcTimeDerivatives(self, context, derivatives):
        z = context.get_continuous_state_vector().CopyToVector()
        u = self._acceleration.Eval(context)[0]
        derivatives.get_mutable_vector().SetFromVector([z[1], u])

    def _calc_state(self, context, output: BasicVector):
        output.SetFromVector(context.get_continuous_state_vector().CopyToVector())
