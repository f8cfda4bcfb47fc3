"""Checks of the systems' parameters, with errors that name the parameter.

Every system and model checks its parameters when it is made and raises :class:`ParameterError`
(a ValueError) whose ``field`` is the parameter's name as its parameter dataclass and the scenario
spell it. A scenario that embeds the dataclass at ``damping`` reports ``damping.max_force: must be
positive, got -1`` from the same check.
"""

from __future__ import annotations

import math
from contextlib import contextmanager


class ParameterError(ValueError):
    """An invalid parameter. ``field`` names it (dotted for nested ones), ``message`` says why."""

    def __init__(self, field: str, message: str):
        super().__init__(f"{field}: {message}")
        self.field = field
        self.message = message

    def within(self, prefix: str) -> "ParameterError":
        """The same error, named from an enclosing group: ``within("damping")``."""
        return ParameterError(f"{prefix}.{self.field}" if prefix else self.field, self.message)


@contextmanager
def errors_within(prefix: str, unless: str | None = None):
    """Re-raises a ParameterError raised inside as named from an enclosing group,
    ``error.within(prefix)`` (a part's error named from the scenario's top, ``tool.arm.model``);
    one whose field starts with ``unless`` is named so already and passes as it is."""
    try:
        yield
    except ParameterError as error:
        if unless is not None and error.field.startswith(unless):
            raise error from None
        raise error.within(prefix) from None


def require_finite(name, value) -> float:
    """``value`` as a float; a ParameterError unless it is a finite number."""
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ParameterError(name, f"must be a number, got {value!r}") from None
    if not math.isfinite(value):
        raise ParameterError(name, f"must be a finite number, got {value!r}")
    return value


def require_positive(name, value) -> float:
    value = require_finite(name, value)
    if value <= 0:
        raise ParameterError(name, f"must be positive, got {value:g}")
    return value


def require_non_negative(name, value) -> float:
    value = require_finite(name, value)
    if value < 0:
        raise ParameterError(name, f"must be non-negative, got {value:g}")
    return value


def require_optional_positive(name, value):
    """None, or a positive number."""
    return None if value is None else require_positive(name, value)


def require_length(name, values, length) -> list:
    values = list(values)
    if len(values) != length:
        raise ParameterError(name, f"must have {length} entries, got {len(values)}")
    for index, value in enumerate(values):
        values[index] = require_finite(f"{name}[{index}]", value)
    return values
