"""Functions y = f(u) evaluated in C++: symbolic expressions in a Drake ``SymbolicVectorSystem``,
for the parts of the continuous-time loop that are evaluated at every integrator stage."""

from pydrake.symbolic import MakeVectorVariable
from pydrake.systems.primitives import Multiplexer, SymbolicVectorSystem

from active_damping.systems.parts import Ports, named


def symbolic_function(inputs, outputs, time=None):
    """y = f(u) (or f(t, u) with ``time`` the Variable of t in ``outputs``) as a
    SymbolicVectorSystem (one input port u = ``inputs``, one output port y = ``outputs``, direct
    feedthrough). Drake 1.51's SymbolicVectorSystem demands dynamics when a Diagram asks for its
    derivatives, so it carries one constant continuous state (derivative 0, no integration error)
    that the outputs do not read."""
    (unused,) = MakeVectorVariable(1, "unused")
    return SymbolicVectorSystem(state=[unused], dynamics=[0.0 * unused], input=inputs,
                                output=outputs, time=time)


def add_state_function(builder, z, outputs, output_name, time=None, prefix=""):
    """Adds to ``builder`` the function of the contact's state z = [z1, z2, z3, z4] (symbolic
    Variables) in ``outputs``: a Multiplexer of the inputs ``environment_state`` [z1, z2] and
    ``tool_state`` [z3, z4] and the function (see :func:`symbolic_function` for ``time``), its
    output ``output_name``; returns their :class:`active_damping.systems.parts.Ports`."""
    states = builder.AddNamedSystem(named(prefix, "states"), Multiplexer([2, 2]))
    law = builder.AddNamedSystem(named(prefix, "law"), symbolic_function(z, outputs, time=time))
    builder.Connect(states.get_output_port(), law.get_input_port())
    return Ports({"environment_state": [states.get_input_port(0)],
                  "tool_state": [states.get_input_port(1)]},
                 {output_name: law.get_output_port()}, {"states": states, "law": law})
