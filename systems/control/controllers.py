"""The damping controllers as LeafSystems: the full-state law of Section III-A (Eq. 30), the
switched force/vision law of Section IV-B (Eqs. 55-56), and the hover law alone. The maths lives in
:mod:`active_damping.systems.control.backstepping`.
"""

from dataclasses import dataclass

import numpy as np
from pydrake.symbolic import MakeVectorVariable, Variable, if_then_else
from pydrake.systems.framework import BasicVector, LeafSystem

from active_damping.systems.control.backstepping import (BacksteppingGains, BacksteppingLaw, BacksteppingTerms,
                                  FullStateParameters, HoverLaw, HoverParameters,
                                  LAW_TERMS, SwitchedDampingLaw, SwitchedDampingParameters,
                                  _start_time)
from active_damping.systems.parameters import require_non_negative, require_positive
from active_damping.systems.parts import PartDiagram
from active_damping.systems.symbolic import add_state_function

__all__ = ["BacksteppingGains", "BacksteppingLaw", "BacksteppingTerms", "FullStateParameters",
           "HoverLaw", "HoverParameters", "LAW_TERMS", "SwitchedDampingLaw",
           "SwitchedDampingParameters",
           "FullStateBacksteppingController", "SwitchedDampingController", "HoverController",
           "SampledController", "SampledLawParameters", "HOVER", "APPROACH", "CONTACT"]

# The phases of a damping law, as its ``phase`` output gives them.
HOVER, APPROACH, CONTACT = 0.0, 1.0, 2.0


class _FullStateLaw:
    """What both full-state controllers give of their law (``self.law``)."""

    @property
    def p4(self):
        return self.law.p4

    def lyapunov(self, z):
        """V3 at z = [z1, z2, z3, z4]."""
        return self.law.lyapunov(np.asarray(z, dtype=float))


class FullStateBacksteppingController(_FullStateLaw, LeafSystem):
    """The full-state backstepping damping controller of Section III-A (Eq. 30), continuous time.

    .. pydrake_system::

        name: FullStateBacksteppingController
        input_ports:
        - environment_state
        - tool_state
        output_ports:
        - tool_acceleration

    ``environment_state`` is [z1, z2], ``tool_state`` is [z3, z4]; ``tool_acceleration`` is u (m/s^2),
    with direct feedthrough. ``mass``, ``stiffness``, ``damping`` and ``contact_model`` are the
    controller's model of the environment, which may differ from the simulated one. Before
    ``start_time`` the output is the ``hover`` law (a :class:`HoverLaw`), from it on Eq. (30).
    """

    def __init__(self, mass, stiffness, damping, contact_model, damping_function,
                 k3=BacksteppingGains.k3, k4=BacksteppingGains.k4, p3=BacksteppingGains.p3,
                 p4=FullStateParameters.p4, start_time=FullStateParameters.start_time, hover=None):
        super().__init__()
        self.law = BacksteppingLaw(mass, stiffness, damping, contact_model, damping_function,
                                   k3=k3, k4=k4, p3=p3, p4=p4)
        self.start_time = _start_time(start_time)
        self.hover = hover if hover is not None else HoverLaw()
        self._environment_state = self.DeclareVectorInputPort("environment_state", 2)
        self._tool_state = self.DeclareVectorInputPort("tool_state", 2)
        self._tool_acceleration = self.DeclareVectorOutputPort(
            "tool_acceleration", 1, self._calc_tool_acceleration)

    def get_environment_state_input_port(self):
        return self._environment_state

    def get_tool_state_input_port(self):
        return self._tool_state

    def get_tool_acceleration_output_port(self):
        return self._tool_acceleration

    def _calc_tool_acceleration(self, context, output: BasicVector):
        z3, z4 = self._tool_state.Eval(context).tolist()
        if context.get_time() < self.start_time:
            output.SetAtIndex(0, self.hover.control(z3, z4))
            return
        z1, z2 = self._environment_state.Eval(context).tolist()
        output.SetAtIndex(0, self.law.control((z1, z2, z3, z4)))


class SymbolicFullStateController(_FullStateLaw, PartDiagram):
    """:class:`FullStateBacksteppingController`'s law (Eq. 30, and the hover law before
    ``start_time``) evaluated in C++: the law's own formulas taken once as a symbolic expression
    of [z1, z2, z3, z4] and time (:meth:`BacksteppingLaw.symbolic_control`) in a
    SymbolicVectorSystem. The same ports; ``lyapunov(z)`` as the Python controller's. Build it
    with :meth:`from_controller` (None when the law has no symbolic form); :meth:`add_to` adds
    its systems to a builder.

    .. pydrake_system::

        name: SymbolicFullStateController
        input_ports:
        - environment_state
        - tool_state
        output_ports:
        - tool_acceleration
    """

    def __init__(self, controller, u_law, z, time):
        super().__init__(controller, u_law, z, time)
        self.law = controller.law
        self.start_time = controller.start_time
        self.hover = controller.hover

    @staticmethod
    def symbolic_law(controller: "FullStateBacksteppingController"):
        """(u, z, t): the controller's law as an expression of the Variables z = [z1, z2, z3,
        z4] and t, or None when the law has no symbolic form."""
        z = MakeVectorVariable(4, "z")
        u = controller.law.symbolic_control(z)
        return None if u is None else (u, z, Variable("t"))

    @staticmethod
    def add_to(builder, controller, u_law, z, time, prefix=""):
        hover = controller.hover.control(z[2], z[3])
        u = u_law if controller.start_time <= 0.0 else if_then_else(
            time < controller.start_time, hover, u_law)
        return add_state_function(builder, z, [u], "tool_acceleration", time=time,
                                  prefix=prefix)

    @classmethod
    def from_controller(cls, controller: "FullStateBacksteppingController"):
        law = cls.symbolic_law(controller)
        return None if law is None else cls(controller, *law)

    def get_environment_state_input_port(self):
        return self.GetInputPort("environment_state")

    def get_tool_state_input_port(self):
        return self.GetInputPort("tool_state")

    def get_tool_acceleration_output_port(self):
        return self.GetOutputPort("tool_acceleration")


@dataclass
class SampledLawParameters:
    """What the sampled baseline laws share: the ``stationary_force`` f_s (N) they hold, their
    sampling period and their start time (s; the hover law before)."""

    stationary_force: float = 15.0
    control_period: float = 0.004
    start_time: float = 2.0

    def validate(self):
        require_positive("control_period", self.control_period)
        require_non_negative("stationary_force", self.stationary_force)
        require_non_negative("start_time", self.start_time)
        return self


class SampledController(LeafSystem):
    """The common part of the sampled laws: a periodic discrete update every ``control_period``
    computes (u, desired contact force, phase) with :meth:`evaluate` and the three outputs hold
    them until the next update (they depend on the state only). Every such law reads the
    ``tool_state`` and the ``measured_force``; before ``start_time`` it uses ``hover`` (a
    :class:`HoverLaw`). Subclasses declare their other inputs and :meth:`law`.
    """

    def __init__(self, control_period, start_time, hover=None, law_terms=()):
        super().__init__()
        self.control_period = require_positive("control_period", control_period)
        self.start_time = _start_time(start_time)
        self.hover = hover if hover is not None else HoverLaw()
        self.law_terms = tuple(law_terms)
        self._tool_state = self.DeclareVectorInputPort("tool_state", 2)
        self._measured_force = self.DeclareVectorInputPort("measured_force", 1)
        # u, the desired force and the phase, each a state group of its own so that each output
        # is the state itself (evaluated in C++, no Python callback).
        self._command = list(map(self.DeclareDiscreteState, (1, 1, 1)))
        self.DeclarePeriodicDiscreteUpdateEvent(self.control_period, 0.0, self._update)
        self._tool_acceleration, self._desired_force, self._phase = map(
            self.DeclareStateOutputPort, ("tool_acceleration", "desired_force", "phase"),
            self._command)
        self._terms = self._law_terms = None
        if self.law_terms:
            self._terms = self.DeclareDiscreteState(len(self.law_terms))
            self._law_terms = self.DeclareStateOutputPort("law_terms", self._terms)

    def get_tool_state_input_port(self):
        return self._tool_state

    def get_measured_force_input_port(self):
        return self._measured_force

    def get_tool_acceleration_output_port(self):
        return self._tool_acceleration

    def get_desired_force_output_port(self):
        return self._desired_force

    def get_phase_output_port(self):
        return self._phase

    def get_law_terms_output_port(self):
        """The terms of u named by ``law_terms`` (m/s^2; zero while hovering), held like u;
        None for a law without them."""
        return self._law_terms

    def evaluate(self, context, time):
        """(u, desired force, phase) at ``time`` from the inputs in ``context``, and, for a law
        with ``law_terms``, the terms of u as a fourth element."""
        # Plain floats: the laws' scalar arithmetic is several times slower on numpy scalars.
        z3, z4 = self._tool_state.Eval(context).tolist()
        # A small tolerance so that the update at exactly start_time already runs the law.
        if time < self.start_time - 1e-9:
            return self.hover.control(z3, z4), 0.0, HOVER, (0.0,) * len(self.law_terms)
        return self.law_output(context, z3, z4, float(self._measured_force.Eval(context)[0]))

    def law_output(self, context, z3, z4, force):
        """(u, desired force, phase) of the law itself, from the tool state and the force, and
        the terms of u for a law with ``law_terms``."""
        raise NotImplementedError

    def _update(self, context, discrete_state):
        values = self.evaluate(context, context.get_time())
        # Written through each group's array view: one call to Drake a group.
        for group, value in zip(self._command, values[:3]):
            discrete_state.get_mutable_value(group)[0] = value
        if self._terms is not None:
            discrete_state.get_mutable_value(self._terms)[:] = values[3]


class SwitchedDampingController(SampledController):
    """The switched force/vision damping controller of Section IV-B (Eqs. 55-56), sampled.

    .. pydrake_system::

        name: SwitchedDampingController
        input_ports:
        - estimated_environment_state
        - tool_state
        - measured_force
        output_ports:
        - tool_acceleration
        - desired_force
        - phase
        - law_terms

    A periodic discrete update every ``control_period`` samples the inputs and computes u, which the
    output holds until the next update (zero-order hold; the output depends on the state only).
    ``desired_force`` holds the law's desired contact force Psi(Psi^-1(f_s) + h(z2_hat)) (N; 0
    while hovering) and ``phase`` the law's phase at the same update: 0 hover (before
    ``start_time``), 1 approach (no measured force), 2 contact. ``law_terms`` holds the five
    terms of u (``LAW_TERMS``: velocity, position, feed_forward, cross, cross_rate; m/s^2, zero
    while hovering), whose sum is u. With ``estimated_parameters`` it
    has an ``environment_parameters`` input (m, k, d), read at every update in place of the model's
    (from an observer that learns them).
    Before ``start_time`` the ``hover`` law holds the tool clear of the surface; from it on, the law
    of :class:`SwitchedDampingLaw`. Sampled at the same instants as an observer whose held output is
    its prediction for the next instant, the estimate read at t_k is the one for t_k. Connect
    ``measured_force`` to a sample taken at the same instants (ForceSensor's ``force_sample``); a
    held sample on the same clock would be read one period late (Drake's simultaneous updates see
    pre-instant values).
    """

    def __init__(self, mass, stiffness, damping, contact_model, damping_function,
                 k3=BacksteppingGains.k3, k4=BacksteppingGains.k4, p3=BacksteppingGains.p3,
                 stationary_force=SwitchedDampingParameters.stationary_force,
                 control_period=SwitchedDampingParameters.control_period,
                 start_time=SwitchedDampingParameters.start_time, hover=None,
                 approach_speed=SwitchedDampingParameters.approach_speed,
                 estimated_parameters=SwitchedDampingParameters.use_estimated_parameters,
                 contact_threshold=SwitchedDampingParameters.contact_threshold):
        self.law = SwitchedDampingLaw(mass, stiffness, damping, contact_model, damping_function,
                                      k3=k3, k4=k4, p3=p3, stationary_force=stationary_force,
                                      approach_speed=approach_speed,
                                      contact_threshold=contact_threshold)
        super().__init__(control_period, start_time, hover, law_terms=LAW_TERMS)
        self._estimated_environment_state = self.DeclareVectorInputPort(
            "estimated_environment_state", 2)
        self._environment_parameters = (self.DeclareVectorInputPort("environment_parameters", 3)
                                        if estimated_parameters else None)

    def get_estimated_environment_state_input_port(self):
        return self._estimated_environment_state

    def get_environment_parameters_input_port(self):
        return self._environment_parameters

    def law_output(self, context, z3, z4, force):
        z1_hat, z2_hat = self._estimated_environment_state.Eval(context).tolist()
        parameters = None
        if self._environment_parameters is not None:
            parameters = tuple(float(value) for value in self._environment_parameters.Eval(context))
        touching = self.law.contact_force(force) > 0.0
        terms = self.law.control_terms(z1_hat, z2_hat, z3, z4, force, parameters)
        return (sum(terms), self.law.desired_force(z2_hat), CONTACT if touching else APPROACH,
                terms)


class HoverController(LeafSystem):
    """The hover law alone (a :class:`HoverLaw`): the tool is held clear of the surface and no
    damping law ever starts; for runs of the environment on its own.

    .. pydrake_system::

        name: HoverController
        input_ports:
        - tool_state
        output_ports:
        - tool_acceleration

    ``tool_acceleration`` = -hover_stiffness (z3 - hover_z3) - hover_damping z4, continuous time.
    """

    def __init__(self, hover=None):
        super().__init__()
        self.hover = hover if hover is not None else HoverLaw()
        self._tool_state = self.DeclareVectorInputPort("tool_state", 2)
        self._tool_acceleration = self.DeclareVectorOutputPort(
            "tool_acceleration", 1, self._calc_tool_acceleration)

    def get_tool_state_input_port(self):
        return self._tool_state

    def get_tool_acceleration_output_port(self):
        return self._tool_acceleration

    def _calc_tool_acceleration(self, context, output: BasicVector):
        z3, z4 = self._tool_state.Eval(context)
        output.SetAtIndex(0, self.hover.control(z3, z4))
