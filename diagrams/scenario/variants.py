"""Typed variants: the config classes of one kind of part, chosen in a scenario by ``type``.

Each kind (contact model, controller, tool, position measurement) has one :class:`Variants`
registry. A config class joins it with ``@REGISTRY.register("name")`` and knows how to build (and
check) its own systems; a scenario selects it with ``type: name`` in the part's block::

    controller:
      type: impedance
      stiffness: 1000.0

The registry also types the scenario fields that hold such a part (``attach``), so that
``pydrake.common.yaml.yaml_load_typed`` loads them as the ``typing.Union`` of the registered
classes, with Drake's ``!ClassName`` tags, as Drake's ``examples/hardware_sim`` does with its
driver configs. Adding a variant is one class and one registration; a name nobody registered is
an error naming the field, never a fallback.
"""

import dataclasses
import typing


class UnknownVariant(KeyError):
    """``type`` names no registered variant."""

    def __init__(self, kind, name, known):
        super().__init__(name)
        self.message = f"unknown {kind} type {name!r} (known: {', '.join(known)})"

    def __str__(self):
        return self.message


class Variants:
    """The registered config classes of one kind of part, by type name."""

    def __init__(self, kind: str, base: type):
        self.kind = kind
        self.base = base
        self._classes: dict[str, type] = {}
        self._slots: list[tuple[type, str]] = []

    def register(self, name: str):
        """Class decorator: adds a dataclass derived from ``base`` under ``name``."""
        def add(cls):
            if not (dataclasses.is_dataclass(cls) and issubclass(cls, self.base)):
                raise TypeError(f"{cls.__name__}: a {self.kind} variant must be a dataclass "
                                f"derived from {self.base.__name__}")
            if name in self._classes and self._classes[name] is not cls:
                raise ValueError(f"{self.kind} type {name!r} is registered already "
                                 f"({self._classes[name].__name__})")
            self._classes[name] = cls
            cls.type_name = name
            self._retype_slots()
            return cls
        return add

    def names(self) -> list[str]:
        return list(self._classes)

    def get(self, name) -> type:
        """The class registered as ``name``; UnknownVariant otherwise."""
        if not isinstance(name, str) or name not in self._classes:
            raise UnknownVariant(self.kind, name, self.names())
        return self._classes[name]

    def name_of(self, config) -> str:
        for name, cls in self._classes.items():
            if type(config) is cls:
                return name
        raise UnknownVariant(self.kind, type(config).__name__, self.names())

    def default(self, name):
        return dataclasses.field(default_factory=lambda: self.get(name)())

    def attach(self, owner: type, field_name: str):
        """Types ``owner.field_name`` (a dataclass field) as the union of this registry."""
        self._slots.append((owner, field_name))
        self._retype_slots()

    def _retype_slots(self):
        if not self._classes:
            return
        union = typing.Union[tuple(self._classes.values())]
        for owner, field_name in self._slots:
            owner.__dataclass_fields__[field_name].type = union
            owner.__annotations__[field_name] = union


def slot_registry(owner: type, field_name: str):
    """The Variants registry attached to ``owner.field_name``, or None."""
    for registry in _REGISTRIES:
        if (owner, field_name) in registry._slots:
            return registry
    return None


_REGISTRIES: list[Variants] = []


def new_registry(kind: str, base: type) -> Variants:
    registry = Variants(kind, base)
    _REGISTRIES.append(registry)
    return registry
