"""What the parts of a contact-transition diagram hand to one another while it is built."""

from dataclasses import dataclass, field
from typing import Callable, Optional

from pydrake.systems.framework import OutputPort


@dataclass
class Signals:
    """The output ports of a diagram under construction that a part may read.

    ``environment_state`` is the true [z1, z2]; ``estimated_environment_state`` what the
    controller is to use (the observer's estimate, or the truth without an observer);
    ``measured_force`` the force sensor's held sample and ``force_sample`` the sample of the
    current instant (for consumers sampled on the sensor's clock); ``workpiece_position`` the
    observer's estimate of the box centre and ``environment_parameters`` its (m, k, d) (None
    without an observer); ``box_position`` the true box centre where the plant gives it.
    """

    environment_state: OutputPort
    tool_state: OutputPort
    contact_force: OutputPort
    measured_force: OutputPort
    force_sample: OutputPort
    estimated_environment_state: OutputPort
    workpiece_position: Optional[OutputPort] = None
    environment_parameters: Optional[OutputPort] = None
    # The true box centre (world) where the plant gives it (a multibody environment).
    box_position: Optional[OutputPort] = None


@dataclass
class ControllerParts:
    """What a controller config added: the system, its command and what the run reports.

    ``start_time`` is when its damping law starts (inf: never); ``stationary_force`` the contact
    force it holds at rest (N; 0 when it holds none); ``desired_force`` and ``phase`` its desired
    contact force and phase outputs where it has them; ``law_terms`` the terms of its u, named by
    ``law_term_names``, where it gives them; ``lyapunov(z)`` V3 of Eq. (28) at
    z = [z1, z2, z3, z4] where it has one.
    """

    system: object
    tool_acceleration: OutputPort
    start_time: float
    stationary_force: float
    desired_force: Optional[OutputPort] = None
    phase: Optional[OutputPort] = None
    lyapunov: Optional[Callable] = None
    # The terms of u where the law gives them (``law_terms`` output), and their names.
    law_terms: Optional[OutputPort] = None
    law_term_names: tuple = ()
    # The input ports each input name feeds (where the controller's systems are added to the
    # diagram itself); None: the ports of ``system``, by those names.
    inputs: Optional[dict] = None

    def input_ports(self, name):
        """The input ports the signal ``name`` feeds ([] where the controller does not read
        it)."""
        if self.inputs is not None:
            return self.inputs.get(name, [])
        return [self.system.GetInputPort(name)] if self.system.HasInputPort(name) else []


@dataclass
class ToolParts:
    """What a tool config added. ``tool_state`` [z3, z4] out and ``tool_acceleration`` in are
    always there; the arm also takes the true ``contact_force`` (applied to its tip), the
    ``measured_force`` (force feed-forward) and a ``surface_target`` (world position), and gives
    ``tool_position`` (world), ``joint_state`` and ``joint_torque`` (the applied torques). ``set_initial_state(context, z3, z4)`` puts the
    tool at [z3, z4] in a root context. ``scene_graph`` is the SceneGraph the tool registered
    geometry with (None if it has none)."""

    tool_state: OutputPort
    tool_acceleration: object
    set_initial_state: Callable
    handles: object = None
    scene_graph: object = None
    contact_force: object = None
    measured_force: object = None
    surface_target: object = None
    tool_position: Optional[OutputPort] = None
    joint_state: Optional[OutputPort] = None
    joint_torque: Optional[OutputPort] = None
    # More signals the tool gives to log, by name (a spatial arm's saturation, task errors and
    # manipulability).
    signals: dict = field(default_factory=dict)


@dataclass
class MeasurementParts:
    """What a position-measurement config added: its three output ports (by name:
    ``position_measurement``, ``measurement_covariance``, ``measurement_valid``), and the camera
    and edge tracker where it renders."""

    ports: dict = field(default_factory=dict)
    camera: object = None
    tracker: object = None
