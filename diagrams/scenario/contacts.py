"""Contact-model variants of a scenario (``contact`` and ``model.contact``), by ``type``.

Each config holds one contact law's parameters, with their defaults and checks (properties
8-11, the checks the model's constructor makes), and builds the
:class:`active_damping.systems.plant.contact.ContactModel` when the diagram is built.
"""

from dataclasses import dataclass

from active_damping.systems.parameters import require_positive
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
