"""A PI loop on the measured force alone: the baseline that isolates the law's feed-forward.

The tool (feedback-linearised, z3'' = u) follows a commanded speed v_d through a velocity loop,
and v_d comes from the force error e = f_s - f_m alone, with no model of the environment:

    v_d = k_p e + k_i sum(e T)      in contact (f_m > 0),
    v_d = approach_speed            out of it (the sum held),
    u   = k_v (v_d - z4).

It knows nothing of the box's state or dynamics: whatever it does to the box's energy it does
through the force error it sees. A force held exactly at f_s does no net work on a box that
oscillates about a fixed rest position, so a perfect force loop leaves the box to its own damper;
what this loop takes out comes from its own lag.
"""

from dataclasses import dataclass
from typing import Optional

from active_damping.systems.control.controllers import (APPROACH, CONTACT, SampledController,
                                                       SampledLawParameters)
from active_damping.systems.parameters import (ParameterError, require_non_negative,
                                               require_optional_positive, require_positive)


@dataclass
class ForcePIParameters(SampledLawParameters):
    """The force loop: ``proportional_gain`` k_p (m/s per N), ``integral_gain`` k_i (m/s^2 per N),
    the inner ``velocity_gain`` k_v (1/s); the ``approach_speed`` (m/s) out of contact (None:
    k_p f_s, the speed the loop would ask for at zero force); and (:class:`SampledLawParameters`)
    the ``stationary_force`` f_s (N) it holds, the sampling period and the start time."""

    proportional_gain: float = 0.003
    integral_gain: float = 0.03
    velocity_gain: float = 100.0
    approach_speed: Optional[float] = None

    def validate(self):
        SampledLawParameters.validate(self)
        require_positive("proportional_gain", self.proportional_gain)
        require_positive("velocity_gain", self.velocity_gain)
        require_non_negative("integral_gain", self.integral_gain)
        require_optional_positive("approach_speed", self.approach_speed)
        if self.approach_speed is None and self.stationary_force == 0.0:
            raise ParameterError("approach_speed", (
                "must be given when stationary_force is 0 (the default, k_p f_s, would be 0: the "
                "tool would never reach the surface)"))
        # The sampled velocity loop z4(k+1) = z4(k) + T k_v (v_d - z4(k)) is stable for k_v T < 2.
        if self.velocity_gain * self.control_period >= 2.0:
            raise ParameterError("velocity_gain", (
                f"must be below 2 / control_period = {2.0 / self.control_period:g} 1/s for a "
                f"stable sampled velocity loop, got {self.velocity_gain:g}"))
        return self

    def check_contact(self, contact_stiffness):
        """The force loop (k_p times the contact's stiffness, 1/s) must be slower than the
        velocity loop it commands (k_v)."""
        bandwidth = self.proportional_gain * contact_stiffness
        if bandwidth >= self.velocity_gain:
            raise ParameterError("proportional_gain", (
                f"times the model contact's stiffness at the stationary force "
                f"({contact_stiffness:g} N/m) is {bandwidth:g} 1/s, must be below velocity_gain "
                f"({self.velocity_gain:g} 1/s) for the force loop to ride on the velocity loop"))


class ForcePILaw:
    """u of the force PI (see the module docstring) for a given integral of the error."""

    def __init__(self, parameters: ForcePIParameters):
        self.parameters = parameters.validate()
        p = self.parameters
        self.approach_speed = (p.proportional_gain * p.stationary_force
                               if p.approach_speed is None else p.approach_speed)

    def commanded_speed(self, measured_force, integral):
        """v_d (m/s) at the measured force (N) and the integral of the error (N s)."""
        p = self.parameters
        f_m = max(float(measured_force), 0.0)
        if f_m <= 0.0:
            return self.approach_speed
        return p.proportional_gain * (p.stationary_force - f_m) + p.integral_gain * integral

    def control(self, z4, measured_force, integral):
        return self.parameters.velocity_gain * (self.commanded_speed(measured_force, integral) - z4)

    def integral_step(self, measured_force, integral):
        """The integral of the error after one period: it grows in contact only."""
        p = self.parameters
        f_m = max(float(measured_force), 0.0)
        if f_m <= 0.0:
            return integral
        return integral + (p.stationary_force - f_m) * p.control_period


class ForcePIController(SampledController):
    """The force PI (see the module docstring), sampled every ``control_period``.

    .. pydrake_system::

        name: ForcePIController
        input_ports:
        - tool_state
        - measured_force
        output_ports:
        - tool_acceleration
        - desired_force
        - phase

    Before ``start_time`` the ``hover`` law holds the tool. ``desired_force`` is f_s in contact
    and while approaching (0 while hovering); ``phase`` is 0 hover, 1 approach, 2 contact. The
    integral of the force error is a discrete state, updated with the command (its value before
    the update enters u).
    """

    def __init__(self, parameters: ForcePIParameters, hover=None):
        self.law = ForcePILaw(parameters)
        super().__init__(parameters.control_period, parameters.start_time, hover)
        self._integral = self.DeclareDiscreteState(1)

    def integral(self, context):
        return float(context.get_discrete_state(self._integral).GetAtIndex(0))

    def law_output(self, context, z3, z4, force):
        return (self.law.control(z4, force, self.integral(context)),
                self.law.parameters.stationary_force, CONTACT if force > 0 else APPROACH)

    def _update(self, context, discrete_state):
        super()._update(context, discrete_state)
        if context.get_time() >= self.start_time - 1e-9:
            force = float(self.GetInputPort("measured_force").Eval(context)[0])
            discrete_state.get_mutable_vector(self._integral).SetAtIndex(
                0, self.law.integral_step(force, self.integral(context)))
