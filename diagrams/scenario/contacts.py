"""Contact-model variants of a scenario (``contact`` and ``model.contact``), by ``type``.

Each config holds one contact law's parameters, with their defaults and checks (properties
8-11, the checks the model's constructor makes), and builds the
:class:`active_damping.systems.plant.contact.ContactModel` when the diagram is built.
"""

from dataclasses import dataclass, field

from active_damping.systems.parameters import (ParameterError, require_non_negative,
                                               require_positive)
from active_damping.systems.plant.multibody import ContactMaterial
from active_damping.systems.plant.contact import (ContactModel, HertzContact, LinearContact,
                                                  SmoothLinearContact, hertz_exponent)


@dataclass
class ContactModelConfig:
    """A contact law f_c = Psi(delta) = K(delta) delta (paper Eqs. 6-11)."""

    # What one of these is called in messages; each variant's ``type_name`` is its ``type``.
    variant_kind = "contact model"

    def build(self) -> ContactModel:
        raise NotImplementedError


@dataclass
class LinearContactConfig(ContactModelConfig):
    """K(delta) = stiffness (N/m) for delta > 0: the paper's true contact of Section V."""

    type_name = "linear"

    stiffness: float = 10000.0

    def validate(self):
        require_positive("stiffness", self.stiffness)
        return self

    def build(self):
        return LinearContact(self.stiffness)


@dataclass
class SmoothLinearContactConfig(ContactModelConfig):
    """A linear spring whose stiffness (N/m) rises smoothly from 0 over ``transition`` (m): twice
    continuously differentiable, as the controller's model of Section V."""

    type_name = "smooth_linear"

    stiffness: float = 10000.0
    transition: float = 0.0005

    def validate(self):
        require_positive("stiffness", self.stiffness)
        require_positive("transition", self.transition)
        return self

    def build(self):
        return SmoothLinearContact(self.stiffness, self.transition)


@dataclass
class HertzContactConfig(ContactModelConfig):
    """f_c = coefficient delta^exponent (N, m; exponent >= 1): elastic contact (Section II)."""

    type_name = "hertz"

    coefficient: float = 1.0e6
    exponent: float = 1.5

    def validate(self):
        require_positive("coefficient", self.coefficient)
        hertz_exponent(self.exponent)
        return self

    def build(self):
        return HertzContact(self.coefficient, self.exponent)


TIPS = ("sphere", "probe")
DISCRETE_APPROXIMATIONS = ("sap", "tamsi", "similar", "lagged")


@dataclass
class PlantConfig:
    """The multibody plant's integration, as Drake's ``MultibodyPlantConfig`` names it:
    ``time_step`` 0 (the continuous plant, integrated by the run's error-controlled integrator)
    or the discrete plant's step (s), with its ``discrete_contact_approximation``."""

    time_step: float = 0.0
    discrete_contact_approximation: str = "sap"

    def validate(self):
        require_non_negative("time_step", self.time_step)
        if self.discrete_contact_approximation not in DISCRETE_APPROXIMATIONS:
            raise ParameterError("discrete_contact_approximation", (
                f"must be one of {', '.join(DISCRETE_APPROXIMATIONS)}, got "
                f"{self.discrete_contact_approximation!r}"))
        return self


@dataclass
class DrakeContactConfig(ContactModelConfig, ContactMaterial):
    """Drake's own contact as the truth (``environment.type: multibody``, the ideal tool): the
    contact's material (:class:`active_damping.systems.plant.multibody.ContactMaterial`: point
    or hydroelastic, stiffness or modulus, dissipation, friction) and the tool, a body of the
    plant: a carriage of ``tool_mass`` (kg) driven along the normal, and a tip of ``tip_mass``
    welded to it through the force sensor, ``probe_length`` (m) from the sensor to its front; the
    tip's collision geometry (``tip``: a ``sphere`` of ``tip_radius`` m, or a flat ``probe`` of
    that radius) touches the box's cube. The controller and the observer keep the ``model``
    block's law."""

    type_name = "drake"

    tip: str = "sphere"
    tip_radius: float = 0.01
    probe_length: float = 0.05
    # The ideal tool's carriage: heavy enough that what its drive cannot know between the force
    # sensor's 4 ms samples (the contact force's change, up to some 20 N at impact) moves it by
    # about a micrometre; a 10 kg carriage departs from the double integrator by 0.3 mm.
    tool_mass: float = 100.0
    # The probe beyond the sensor (kg); the sensor's reading has its weight and inertia taken out.
    tip_mass: float = 0.05
    plant: PlantConfig = field(default_factory=PlantConfig)

    def validate(self):
        ContactMaterial.validate(self)
        if self.tip not in TIPS:
            raise ParameterError("tip", f"must be one of {', '.join(TIPS)}, got {self.tip!r}")
        if self.model == "point" and self.tip == "probe":
            raise ParameterError("tip", "a flat probe needs hydroelastic contact (point contact "
                                 "on a flat face is ill-posed); use tip: sphere or model: "
                                 "hydroelastic")
        require_positive("tip_radius", self.tip_radius)
        require_positive("probe_length", self.probe_length)
        if self.probe_length < self.tip_radius:
            raise ParameterError("probe_length", (
                f"must be at least tip_radius ({self.tip_radius:g} m), got "
                f"{self.probe_length:g}"))
        require_positive("tool_mass", self.tool_mass)
        require_positive("tip_mass", self.tip_mass)
        return self

    def build(self):
        raise ParameterError("type", "drake contact is computed by the multibody plant; it has "
                             "no scalar law")
