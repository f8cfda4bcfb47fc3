"""Environment variants of a scenario (the ``environment`` block), by ``type``: the paper's
lumped chain of masses (``lumped``, the default), or the same chain as bodies of Drake's
MultibodyPlant (``multibody``), the box a rigid body on a spring mount under gravity.

Each config's ``add_to`` adds the simulated environment and the contact between it and the tool
(the scenario's ``contact`` block) and returns their :class:`PlantParts`. With ``contact.type:
drake`` the multibody plant holds the tool too, as a body, and its force sensor.
"""

import typing
from dataclasses import dataclass, field
from functools import partial

from active_damping.diagrams.scenario.parts import ToolParts
from active_damping.systems.parameters import (ParameterError, require_finite, require_length,
                                               require_non_negative, require_positive)
from active_damping.systems.parts import Ports
from active_damping.systems.plant.contact import add_contact_force
from active_damping.systems.plant.environment import (LumpedMassEnvironment, LumpedMassModel,
                                                      full_state)
from active_damping.systems.plant.multibody import add_workpiece_plant
from active_damping.systems.plant.workpiece import DEFAULT_BOX_SIZE, DEFAULT_NOMINAL_POSITION


# Masses beyond physical sense for a workpiece a robot presses on (kg).
MAX_MASS = 1.0e6


@dataclass
class PlantParts:
    """What an environment config added: the environment's and the contact's ports, the true
    [z1, z2] and contact force, the force the sensor reads (the contact force itself, or the
    multibody tool's weld reaction), and, for a multibody plant, its SceneGraph, the box centre,
    the sensor's whole wrench and the tool where the plant holds it."""

    environment: Ports
    contact: typing.Optional[Ports]
    environment_state: object
    contact_force: object
    sensed_force: object
    push: object = None
    scene_graph: object = None
    box_position: object = None
    sensor_wrench: object = None
    tool: typing.Optional[ToolParts] = None
    # The multibody plant's WorkpiecePlant (None for the lumped chain).
    workpiece: object = None
    # The environment's input of a force along +n on the box (the contact law's, a push).
    force_input: str = "contact_force"

    def set_environment_state(self, root_context, state):
        """Puts the environment at ``state`` ([z1, z2] with the rest of a chain at rest, or the
        chain's whole state, along the contact normal)."""
        full = full_state(self.environment.model, state)
        if self.workpiece is None:
            chain = self.environment.systems["chain"]
            chain.GetMyMutableContextFromRoot(root_context).SetContinuousState(full)
        else:
            # The chain's coordinates run along the mount axis; z1 is along the normal.
            self.workpiece.set_chain_state(
                root_context, full / float(self.workpiece.axis @ self.workpiece.normal))


@dataclass
class EnvironmentConfig:
    """The simulated environment: a chain of masses (kg), springs (N/m) and dampers (N s/m), the
    contact acting on the first; the workpiece box on it."""

    # What one of these is called in messages; each variant's ``type_name`` is its ``type``.
    variant_kind = "environment"
    type_name = "lumped"

    masses: list[float] = field(default_factory=partial(list, (10.0,)))
    stiffnesses: list[float] = field(default_factory=partial(list, (2000.0,)))
    dampings: list[float] = field(default_factory=partial(list, (3.0,)))
    # [z1, z2], or the whole chain state [x1, v1, x2, v2, ...].
    initial_state: list[float] = field(default_factory=partial(list, (0.02, 0.0)))
    # World position of the workpiece centre at rest (the box centre), m.
    nominal_position: list[float] = field(default_factory=partial(list, DEFAULT_NOMINAL_POSITION))
    box_size: float = DEFAULT_BOX_SIZE

    def validate(self):
        n = len(self.masses)
        if n == 0:
            raise ParameterError("masses", "must not be empty")
        for name in ("stiffnesses", "dampings"):
            if len(getattr(self, name)) != n:
                raise ParameterError(name, f"must have one entry per mass ({n}), got "
                                     f"{len(getattr(self, name))}")
        for i in range(n):
            require_positive(f"masses[{i}]", self.masses[i])
            if self.masses[i] > MAX_MASS:
                raise ParameterError(f"masses[{i}]", (
                    f"must be at most {MAX_MASS:g} kg (a workpiece a robot presses on), got "
                    f"{self.masses[i]:g} kg"))
            require_positive(f"stiffnesses[{i}]", self.stiffnesses[i])
            require_non_negative(f"dampings[{i}]", self.dampings[i])
        if len(self.initial_state) not in (2, 2 * n):
            lengths = "2" if n == 1 else f"2 or {2 * n}"
            raise ParameterError("initial_state", f"must have {lengths} entries, got "
                                 f"{len(self.initial_state)}")
        require_length("nominal_position", self.nominal_position, 3)
        require_positive("box_size", self.box_size)
        return self

    def add_to(self, builder, contact, contact_normal, pushed=False, tool=None,
               torque_limits=None) -> PlantParts:
        """The chain (in C++) and the contact law (the chain's coordinates along the normal).
        Drake's contact needs the multibody plant (schema's _validate_plant); ``tool`` and
        ``torque_limits`` are for a plant that holds the tool."""
        chain = LumpedMassEnvironment.add_to(builder, self.masses, self.stiffnesses,
                                             self.dampings, prefix="environment")
        law = add_contact_force(builder, contact.build())
        force = law.outputs["contact_force"]
        return PlantParts(chain, law, chain.outputs["contact_point_state"], force, force)


@dataclass
class MultibodyEnvironmentConfig(EnvironmentConfig):
    """The chain as bodies of Drake's MultibodyPlant: the box (the first mass, a cube of
    ``box_size``) on prismatic joints along ``mount_axis`` (world; None: the contact normal),
    each with a ``PrismaticSpring`` and the joint's damping, under ``gravity`` (m/s^2, world),
    the springs' free lengths putting the loaded box at ``nominal_position``. With
    ``tilt_stiffness`` (N m/rad) the box sits on a ball joint at the centre of its far face,
    held by a ``LinearBushingRollPitchYaw`` of that stiffness and ``tilt_damping`` (N m s/rad).
    The tool presses at the face's centre moved by ``contact_offset`` (m, world, across the
    normal). ``initial_state`` is along the normal, as for the lumped chain."""

    type_name = "multibody"

    mount_axis: typing.Optional[list[float]] = None
    gravity: list[float] = field(default_factory=partial(list, (0.0, 0.0, -9.81)))
    tilt_stiffness: typing.Optional[float] = None
    tilt_damping: float = 0.0
    contact_offset: list[float] = field(default_factory=partial(list, (0.0, 0.0, 0.0)))

    def validate(self):
        EnvironmentConfig.validate(self)
        if self.mount_axis is not None:
            require_length("mount_axis", self.mount_axis, 3)
            if not sum(value * value for value in self.mount_axis) > 1e-18:
                raise ParameterError("mount_axis", "must not have zero length")
        require_length("gravity", self.gravity, 3)
        for index, value in enumerate(self.gravity):
            require_finite(f"gravity[{index}]", value)
        if self.tilt_stiffness is not None:
            require_positive("tilt_stiffness", self.tilt_stiffness)
        require_non_negative("tilt_damping", self.tilt_damping)
        require_length("contact_offset", self.contact_offset, 3)
        for index, value in enumerate(self.contact_offset):
            require_finite(f"contact_offset[{index}]", value)
        return self

    def add_to(self, builder, contact, contact_normal, pushed=False, tool=None,
               torque_limits=None) -> PlantParts:
        """The plant (with the tool's bodies for Drake's contact: ``tool``'s ``add_to_plant``,
        given ``torque_limits``) and, for a scalar contact law, the law; ``pushed``: the box
        takes an external force too (a push)."""
        drake = contact.type_name == "drake"
        plant_config = contact.plant if drake else None
        # The axis and the normal are checked when the scenario is loaded (schema's
        # _validate_plant).
        workpiece = add_workpiece_plant(
            builder, self.masses, self.stiffnesses, self.dampings, self.nominal_position,
            self.box_size, contact_normal, mount_axis=self.mount_axis, gravity=self.gravity,
            tilt_stiffness=self.tilt_stiffness, tilt_damping=self.tilt_damping,
            contact_offset=self.contact_offset,
            time_step=plant_config.time_step if drake else 0.0,
            discrete_contact_approximation=(
                plant_config.discrete_contact_approximation if drake else ""),
            contact_model=("hydroelastic_with_fallback"
                           if drake and contact.model == "hydroelastic" else "point"))
        if drake:
            # The config is the contact's material (it derives from ContactMaterial).
            connect_tool = tool.add_to_plant(workpiece, contact, torque_limits)
        ports = workpiece.finalize(builder, point_force=pushed or not drake)
        ports.model = LumpedMassModel(self.masses, self.stiffnesses, self.dampings)
        parts = PlantParts(ports, None, ports.outputs["environment_state"], None, None,
                           scene_graph=workpiece.scene_graph,
                           box_position=ports.outputs["box_position"], workpiece=workpiece,
                           force_input="point_force")
        if not drake:
            parts.contact = add_contact_force(builder, contact.build())
            parts.contact_force = parts.sensed_force = parts.contact.outputs["contact_force"]
            return parts
        parts.contact_force = ports.outputs["contact_force"]
        parts.sensed_force = ports.outputs["sensor_force"]
        parts.sensor_wrench = ports.outputs["sensor_wrench"]
        parts.tool = connect_tool(builder, ports)
        return parts
