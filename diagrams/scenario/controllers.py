"""Controller variants of a scenario (the ``controller`` block), by ``type``.

Every controller has the same ports on the tool side (``tool_state`` in, ``tool_acceleration``
out) and holds the tool with the hover law (:class:`active_damping.systems.control.backstepping.HoverParameters`) until
its damping law starts. Its model of the environment is the scenario's ``model``; its damping
function is built from ``damping`` and the model contact.

To add a controller: write its LeafSystem in ``systems/``, then here one config dataclass derived
from :class:`ControllerConfig` (its parameters with their defaults, ``validate`` and ``add_to``)
named by a ``type_name`` and listed in the field's ``typing.Union`` in :mod:`active_damping.diagrams.scenario.schema`.
"""

import dataclasses
import math
from functools import partial
from dataclasses import dataclass

from active_damping.diagrams.scenario.parts import ControllerParts, Signals
from active_damping.systems.control.backstepping import (
    FullStateParameters, HoverLaw, HoverParameters, SwitchedDampingLaw, SwitchedDampingParameters)
from active_damping.systems.control.controllers import (FullStateBacksteppingController, HoverController,
                                SwitchedDampingController, SymbolicFullStateController)
from active_damping.systems.control.damping import NoDamping, damping_function_for
from active_damping.systems.control.force_pi import ForcePIController, ForcePIParameters
from active_damping.systems.control.impedance import ImpedanceController, ImpedanceParameters
from active_damping.systems.parameters import ParameterError, errors_within
from active_damping.systems.parts import Ports


# The controllers `active-damping compare` runs by default: the method and its baselines.
COMPARED = ("switched", "force_regulation", "force_pi", "impedance", "full_state")


@dataclass
class ControllerConfig(HoverParameters):
    """A controller: the hover law's parameters, and how to add the controller to a diagram."""

    # What one of these is called in messages; each variant's ``type_name`` is its ``type``.
    variant_kind = "controller"

    def add_to(self, builder, scenario, signals: Signals) -> ControllerParts:
        raise NotImplementedError

    def check_with(self, scenario):
        """Checks what ties this controller to the rest of the scenario (its model, the damping
        function); raises ParameterError with the full dotted name of the field. Loading a
        scenario makes these checks; the law's own (:meth:`check_law`) come when it is built."""

    def check_law(self, scenario):
        """The checks the controller's law makes of its parameters, without building a system;
        raises ParameterError with the full dotted name of the field."""

    def parameters(self, cls=None):
        """This config's fields as the system's own parameter dataclass ``cls`` (one of its
        bases; by default its ``parameters_class``)."""
        cls = cls or self.parameters_class
        return cls(**{f.name: getattr(self, f.name) for f in dataclasses.fields(cls)})


# A ParameterError of a controller's law, named from the scenario's top: the damping
# function's as ``damping.*``, the others as ``controller.*``.
controller_errors = partial(errors_within, "controller", unless="damping.")


def _damping_for(scenario, model_contact, stationary_force):
    with errors_within("damping"):
        return damping_function_for(scenario.damping, model_contact, stationary_force)


@dataclass
class SwitchedControllerConfig(SwitchedDampingParameters, ControllerConfig):
    """The switched force/vision damping law of Section IV-B (Eqs. 55-56), sampled every
    ``control_period``, on the estimated environment state and the measured force."""

    type_name = "switched"

    def validate(self):
        HoverParameters.validate(self)
        SwitchedDampingParameters.validate(self)
        return self

    def check_with(self, scenario):
        observer = scenario.sensing.observer
        if self.use_estimated_parameters and not (scenario.sensing.estimate == "observer"
                                                  and observer.estimate_parameters):
            raise ParameterError("controller.use_estimated_parameters", (
                "needs an observer that estimates them (sensing.estimate: observer, "
                "sensing.observer.estimate_parameters: true)"))
        if not self.stationary_force < scenario.damping.max_force:
            raise ParameterError("controller.stationary_force", (
                f"must be below damping.max_force ({scenario.damping.max_force:g} N), got "
                f"{self.stationary_force:g} N"))
        # A two-sided damping function may release at most part of the stationary force, so
        # that contact is kept.
        d = scenario.damping
        if d.two_sided:
            release = d.max_force if d.release_force is None else d.release_force
            if release >= self.stationary_force:
                raise ParameterError("damping.release_force", (
                    f"must be below controller.stationary_force ({self.stationary_force:g} N) "
                    f"with a two-sided damping function, got {release:g} N"))

    def check_law(self, scenario):
        """The law's own checks (the damping function's pieces among them), on the plain law: what
        building the controller would refuse, refused without building it."""
        with controller_errors():
            self.make_law(scenario)

    def damping_function(self, scenario, model_contact):
        """h of the law: the scenario's damping function for the model contact."""
        return _damping_for(scenario, model_contact, self.stationary_force)

    def _law_arguments(self, scenario):
        m = scenario.model
        model_contact = scenario.model.contact.build()
        return ((m.mass, m.stiffness, m.damping, model_contact,
                 self.damping_function(scenario, model_contact)),
                dict(k3=self.k3, k4=self.k4, p3=self.p3, stationary_force=self.stationary_force,
                     approach_speed=self.approach_speed,
                     contact_threshold=self.contact_threshold))

    def make_law(self, scenario) -> SwitchedDampingLaw:
        """The plain law (Eqs. 55-56) with this scenario's model and damping function."""
        arguments, keywords = self._law_arguments(scenario)
        return SwitchedDampingLaw(*arguments, **keywords)

    def add_to(self, builder, scenario, signals):
        arguments, keywords = self._law_arguments(scenario)
        controller = builder.AddNamedSystem("controller", SwitchedDampingController(
            *arguments, **keywords, control_period=self.control_period,
            start_time=self.start_time, hover=HoverLaw.from_parameters(self),
            estimated_parameters=self.use_estimated_parameters))
        builder.Connect(signals.estimated_environment_state,
                        controller.GetInputPort("estimated_environment_state"))
        if self.use_estimated_parameters:
            builder.Connect(signals.environment_parameters,
                            controller.GetInputPort("environment_parameters"))
        return _sampled_parts(builder, controller, self, signals)


def _sampled_parts(builder, controller, config, signals):
    """Connects a sampled law's force and tool inputs; its parts, with its desired force and
    phase outputs."""
    builder.Connect(signals.force_sample, controller.GetInputPort("measured_force"))
    builder.Connect(signals.tool_state, controller.GetInputPort("tool_state"))
    return ControllerParts(
        controller, controller.GetOutputPort("tool_acceleration"), config.start_time,
        config.stationary_force, desired_force=controller.GetOutputPort("desired_force"),
        phase=controller.GetOutputPort("phase"),
        law_terms=controller.get_law_terms_output_port(), law_term_names=controller.law_terms)


@dataclass
class FullStateControllerConfig(FullStateParameters, ControllerConfig):
    """The full-state backstepping law of Section III-A (Eq. 30), continuous time, on the TRUE
    environment state: the bound that perfect sensing gives."""

    type_name = "full_state"

    def validate(self):
        HoverParameters.validate(self)
        FullStateParameters.validate(self)
        return self

    def add_to(self, builder, scenario, signals):
        m = scenario.model
        model_contact = scenario.model.contact.build()
        damping_function = _damping_for(scenario, model_contact, 0.0)
        python = FullStateBacksteppingController(
            m.mass, m.stiffness, m.damping, model_contact, damping_function, k3=self.k3,
            k4=self.k4, p3=self.p3, p4=self.p4, start_time=self.start_time,
            hover=HoverLaw.from_parameters(self))
        # The continuous law runs at every integrator stage: in C++ where it has a symbolic form.
        law = SymbolicFullStateController.symbolic_law(python)
        if law is None:
            system = builder.AddNamedSystem("controller", python)
            ports = Ports({"environment_state": [python.GetInputPort("environment_state")],
                           "tool_state": [python.GetInputPort("tool_state")]},
                          {"tool_acceleration": python.GetOutputPort("tool_acceleration")})
        else:
            ports = SymbolicFullStateController.add_to(builder, python, *law, prefix="controller")
            system = ports.systems["law"]
        # Section III-A assumes the full state is measured.
        ports.connect(builder, signals.environment_state, "environment_state")
        ports.connect(builder, signals.tool_state, "tool_state")
        return ControllerParts(system, ports.outputs["tool_acceleration"], self.start_time, 0.0,
                               lyapunov=python.lyapunov, inputs=ports.inputs)


@dataclass
class HoverControllerConfig(ControllerConfig):
    """No damping law: the tool keeps hovering at ``hover_z3`` and the environment oscillates
    on its own."""

    type_name = "hover"

    def add_to(self, builder, scenario, signals):
        controller = builder.AddNamedSystem("controller",
                                            HoverController(HoverLaw.from_parameters(self)))
        builder.Connect(signals.tool_state, controller.GetInputPort("tool_state"))
        return ControllerParts(controller, controller.GetOutputPort("tool_acceleration"),
                               math.inf, 0.0)


@dataclass
class ForceRegulationControllerConfig(SwitchedControllerConfig):
    """The switched law of Eqs. (55)-(56) with h = 0: the same approach and stationary force,
    no active damping. The baseline of a force controller that ignores the environment's
    dynamics."""

    type_name = "force_regulation"

    def damping_function(self, scenario, model_contact):
        return NoDamping(scenario.damping.max_force)


@dataclass
class ImpedanceControllerConfig(ImpedanceParameters, ControllerConfig):
    """A Cartesian impedance of the tool along the normal (:mod:`active_damping.systems.control.impedance`): a
    spring-damper to a target inside the surface, set for the stationary force, as robot vendors'
    impedance modes do. The defaults: 1000 N/m, a compliant vendor setting well below the
    10000 N/m contact so that the impact is soft; 200 N s/m, the damping the method injects for
    small speeds, so that both add the same damping once the tool moves with the box; 10 kg of
    apparent mass, which makes the impedance critically damped (D = 2 sqrt(K M))."""

    type_name = "impedance"
    parameters_class = ImpedanceParameters

    def validate(self):
        HoverParameters.validate(self)
        ImpedanceParameters.validate(self)
        return self

    def add_to(self, builder, scenario, signals):
        parameters = self.parameters()
        controller = builder.AddNamedSystem("controller", ImpedanceController(
            parameters, scenario.model.stiffness, scenario.model.contact.build(),
            hover=HoverLaw.from_parameters(self)))
        return _sampled_parts(builder, controller, self, signals)


@dataclass
class ForcePIControllerConfig(ForcePIParameters, ControllerConfig):
    """A PI loop on the measured force alone, through a velocity loop, with no environment model
    (:mod:`active_damping.systems.control.force_pi`): the baseline that isolates what the
    switched law's model-based feed-forward adds. The defaults: k_p = 0.003 m/s per N, a force
    loop of 30 1/s on the true 10000 N/m contact (60 1/s on the model's 20000 N/m), twice the box's
    14 rad/s and below the 100 1/s velocity loop; k_i = 0.03 m/s^2 per N puts the integral's
    corner at k_i / k_p = 10 1/s, below the force loop; out of contact the tool closes at
    k_p f_s = 0.045 m/s, the closing speed the switched law meets the box with."""

    type_name = "force_pi"
    parameters_class = ForcePIParameters

    def validate(self):
        HoverParameters.validate(self)
        ForcePIParameters.validate(self)
        return self

    def check_with(self, scenario):
        contact = scenario.model.contact.build()
        stiffness = float(contact.stiffness(contact.inverse(self.stationary_force)))
        try:
            self.check_contact(stiffness)
        except ParameterError as error:
            raise error.within("controller") from None

    def add_to(self, builder, scenario, signals):
        parameters = self.parameters()
        controller = builder.AddNamedSystem(
            "controller", ForcePIController(parameters, hover=HoverLaw.from_parameters(self)))
        return _sampled_parts(builder, controller, self, signals)
