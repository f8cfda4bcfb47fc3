"""Contact-model variants of a scenario (``contact`` and ``model.contact``), by ``type``.

Each config holds one contact law's parameters, with their defaults, and builds the
:class:`active_damping.systems.plant.contact.ContactModel`; the model's constructor checks them (properties 8-11).
"""

from dataclasses import dataclass

from active_damping.diagrams.scenario.variants import new_registry
from active_damping.systems.plant.contact import ContactModel, HertzContact, LinearContact, SmoothLinearContact


@dataclass
class ContactModelConfig:
    """A contact law f_c = Psi(delta) = K(delta) delta (paper Eqs. 6-11)."""

    def build(self) -> ContactModel:
        raise NotImplementedError

    def validate(self):
        self.build()
        return self


CONTACT_MODELS = new_registry("contact model", ContactModelConfig)


@CONTACT_MODELS.register("linear")
@dataclass
class LinearContactConfig(ContactModelConfig):
    """K(delta) = stiffness (N/m) for delta > 0: the paper's true contact of Section V."""

    stiffness: float = 10000.0

    def build(self):
        return LinearContact(self.stiffness)


@CONTACT_MODELS.register("smooth_linear")
@dataclass
class SmoothLinearContactConfig(ContactModelConfig):
    """A linear spring whose stiffness (N/m) rises smoothly from 0 over ``transition`` (m): twice
    continuously differentiable, as the controller's model of Section V."""

    stiffness: float = 10000.0
    transition: float = 0.0005

    def build(self):
        return SmoothLinearContact(self.stiffness, self.transition)


@CONTACT_MODELS.register("hertz")
@dataclass
class HertzContactConfig(ContactModelConfig):
    """f_c = coefficient delta^exponent (N, m; exponent >= 1): elastic contact (Section II)."""

    coefficient: float = 1.0e6
    exponent: float = 1.5

    def build(self):
        return HertzContact(self.coefficient, self.exponent)
