"""A Cartesian impedance controller of the tool along the contact normal: the baseline a robot
vendor's impedance mode gives.

The tool (feedback-linearised, z3'' = u) is made to behave like a mass-spring-damper pulled towards
a target z_t inside the surface:

    M_d z3'' + D_d z4 + K_d (z3 - z_t) = -f_m,   so   u = (K_d (z_t - z3) - D_d z4 - f_m) / M_d,

with f_m the measured contact force (the interaction force the impedance acts against). The target
is set for the stationary force f_s: at rest the box sits at z1 = f_s / k, the tool at
z1 + Psi^-1(f_s) (both from the controller's model), and the spring is pre-loaded by f_s / K_d:

    z_t = f_s / k + Psi^-1(f_s) + f_s / K_d.

With a correct model the contact force settles at f_s; a wrong k or Psi moves the stationary force
by K_d times the error in the tool's rest position. It has no knowledge of the environment's
oscillation: it damps the box only through the contact, by D_d acting on the tool's velocity.
"""

from dataclasses import dataclass

from active_damping.systems.control.controllers import (APPROACH, CONTACT, SampledController,
                                                       SampledLawParameters)
from active_damping.systems.parameters import require_non_negative, require_positive


@dataclass
class ImpedanceParameters(SampledLawParameters):
    """The impedance along the normal: ``stiffness`` K_d (N/m), ``damping`` D_d (N s/m), the
    apparent ``mass`` M_d (kg); and (:class:`SampledLawParameters`) the ``stationary_force`` f_s
    (N) the target is set for, the sampling period and the start time."""

    stiffness: float = 1000.0
    damping: float = 200.0
    mass: float = 10.0

    def validate(self):
        SampledLawParameters.validate(self)
        require_positive("stiffness", self.stiffness)
        require_positive("mass", self.mass)
        require_non_negative("damping", self.damping)
        return self


class ImpedanceLaw:
    """u of the impedance (see the module docstring), for the model environment stiffness
    ``model_stiffness`` (N/m) and model contact ``contact_model``."""

    def __init__(self, parameters: ImpedanceParameters, model_stiffness, contact_model):
        self.parameters = parameters.validate()
        self.model_stiffness = require_positive("model_stiffness", model_stiffness)
        f_s = parameters.stationary_force
        self.target = (f_s / self.model_stiffness + float(contact_model.inverse(f_s))
                       + f_s / parameters.stiffness)

    def spring_force(self, z3, z4):
        """The impedance's force on the tool, K_d (z_t - z3) - D_d z4 (N)."""
        p = self.parameters
        return p.stiffness * (self.target - z3) - p.damping * z4

    def control(self, z3, z4, measured_force):
        return (self.spring_force(z3, z4) - max(float(measured_force), 0.0)) / self.parameters.mass


class ImpedanceController(SampledController):
    """The impedance law (see the module docstring), sampled every ``control_period``.

    .. pydrake_system::

        name: ImpedanceController
        input_ports:
        - tool_state
        - measured_force
        output_ports:
        - tool_acceleration
        - desired_force
        - phase

    Before ``start_time`` the ``hover`` law holds the tool. ``desired_force`` is the force the
    impedance asks of the contact at rest at the current tool position, the spring's pull
    K_d (z_t - z3) (N, 0 while hovering); ``phase`` is 0 hover, 1 approach, 2 contact.
    """

    def __init__(self, parameters: ImpedanceParameters, model_stiffness, contact_model,
                 hover=None):
        self.law = ImpedanceLaw(parameters, model_stiffness, contact_model)
        super().__init__(parameters.control_period, parameters.start_time, hover)

    def law_output(self, context, z3, z4, force):
        p = self.law.parameters
        return (self.law.control(z3, z4, force), max(p.stiffness * (self.law.target - z3), 0.0),
                CONTACT if force > 0 else APPROACH)
