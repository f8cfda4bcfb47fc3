"""Composite systems that add themselves to the diagram being built.

A Diagram nested in a Diagram costs every integrator stage a little (its own pass over its
subsystems, and a hop at each exported port); a run's diagram evaluates its derivatives thousands
of times per simulated second. So the composite systems of the loop (the environment, the
contact, the tool, the force sensor, the C++ laws) are written as :meth:`PartDiagram.add_to`,
which adds their systems to a given builder and returns their :class:`Ports`; the scenario
builder adds them straight into the run's diagram, and the class itself, built with the same
arguments, is those systems as one Diagram with the ports exported (for use on its own).
"""

from dataclasses import dataclass, field

from pydrake.systems.framework import Diagram, DiagramBuilder


@dataclass
class Ports:
    """What a part added: each input by name (the ports it feeds: a source is connected to all
    of them), each output by name, and the systems by their short names."""

    inputs: dict = field(default_factory=dict)
    outputs: dict = field(default_factory=dict)
    systems: dict = field(default_factory=dict)
    # What the part computes with, where a reader needs it (the environment's LumpedMassModel).
    model: object = None

    def connect(self, builder, source, name):
        """Connects the output port ``source`` to the input ``name``."""
        for port in self.inputs[name]:
            builder.Connect(source, port)


def named(prefix, name):
    """A system's name within a part added under ``prefix`` (empty: the part's own Diagram)."""
    return f"{prefix}_{name}" if prefix else name


class PartDiagram(Diagram):
    """A Diagram of the systems that ``add_to(builder, *args, **kwargs)`` adds, its ports
    exported under their names (an input fed to several systems is exported once)."""

    @staticmethod
    def add_to(builder, *args, prefix="", **kwargs) -> Ports:
        raise NotImplementedError

    def __init__(self, *args, **kwargs):
        super().__init__()
        builder = DiagramBuilder()
        self.ports = type(self).add_to(builder, *args, **kwargs)
        for name, ports in self.ports.inputs.items():
            builder.ExportInput(ports[0], name)
            for port in ports[1:]:
                builder.ConnectInput(name, port)
        for name, port in self.ports.outputs.items():
            builder.ExportOutput(port, name)   # one port may be exported under two names
        builder.BuildInto(self)
