"""Functions y = f(u) evaluated in C++: symbolic expressions in a Drake ``SymbolicVectorSystem``,
for the parts of the continuous-time loop that are evaluated at every integrator stage."""

from pydrake.symbolic import MakeVectorVariable
from pydrake.systems.primitives import SymbolicVectorSystem


def symbolic_function(inputs, outputs, time=None):
    """y = f(u) (or f(t, u) with ``time`` the Variable of t in ``outputs``) as a
    SymbolicVectorSystem (one input port u = ``inputs``, one output port y = ``outputs``, direct
    feedthrough). Drake 1.51's SymbolicVectorSystem demands dynamics when a Diagram asks for its
    derivatives, so it carries one constant continuous state (derivative 0, no integration error)
    that the outputs do not read."""
    (unused,) = MakeVectorVariable(1, "unused")
    return SymbolicVectorSystem(state=[unused], dynamics=[0.0 * unused], input=inputs,
                                output=outputs, time=time)
