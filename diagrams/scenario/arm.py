"""Builder for the three-link arm (or any arm model): the tool kinematics, the task-space
feedback linearisation and, where the contact is a scalar law, the contact-force adapter.

- ``add_arm``: the arm in a continuous MultibodyPlant of its own, with its SceneGraph, the
  contact law's force applied to its tip.
- ``add_arm_to_workpiece`` and ``connect_arm``: the arm as bodies of the workpiece's multibody
  plant (Drake's contact): its links collide with the box, the tip is welded to its tool frame
  through the force sensor's joint, and the inner loop runs on a plant of its own (the arm and
  its tip's load: the model the controller has), fed the simulated arm's state.

Both leave open the ports a contact-transition diagram connects (see :class:`ArmHandles`): the
tool state out, and three inputs (``tool_acceleration``, ``measured_force``, ``surface_target``),
plus, on its own plant, the true ``contact_force`` applied to the tip.
"""

import dataclasses
import typing
from functools import partial

import numpy as np

from pydrake.geometry import RoleAssign, SceneGraph
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import SpatialInertia
from pydrake.systems.primitives import Adder, ConstantVectorSource, Saturation

from active_damping.systems.arm.feedback_linearization import (
    TaskSpaceFeedbackLinearization,
    TaskSpaceGains,
    ToolContactGeneralizedForce,
    ToolKinematics,
    ToolNormalState,
)
from active_damping.systems.arm.loop import normal_expressions
from active_damping.diagrams.scenario.arm_visuals import register_visual_geometry
from active_damping.systems.arm.model import ModelError, resolve_model
from active_damping.systems.arm.task import OutOfReach
from active_damping.models import MODELS
from active_damping.systems.parameters import ParameterError

# A relative model path starts where the models/ folder stands (the repository root in a
# checkout, the package in an installed copy).
_REPOSITORY = MODELS.parent


@dataclasses.dataclass
class ArmConfig(TaskSpaceGains):
    """The arm's model, placement and inner-loop gains (:class:`active_damping.systems.arm.feedback_linearization.TaskSpaceGains`).

    ``model`` is a path to the SDF/URDF, relative to the repository root unless absolute, or a
    ``package://NAME/...`` URI of an installed package (:mod:`active_damping.systems.arm.model`).
    ``base_position`` and ``base_pitch`` place the base frame in the world (the pitch is a rotation
    about world y, so the arm stays in the x-z plane); ``base_pose`` [x, y, z, roll, pitch, yaw]
    (m, rad) places it anywhere instead. ``control_period`` is None for a continuous
    computed-torque loop or the period [s] of a sampled one with zero-order hold.
    ``initial_joint_guess`` selects the inverse-kinematics branch (elbow up for the default arm).
    ``tool_pitch`` is the tool's orientation target [rad] (0: pointing straight down).

    A spatial arm (a Panda, a UR5: any arm that is not the planar three-link one) sets
    ``tool_orientation``, the tool frame's orientation target [roll, pitch, yaw] in the world,
    and is driven by the operational-space loop
    (:mod:`active_damping.systems.arm.operational_space`) at the probe's tip, ``probe_offset``
    (m, in the tool frame) from the tool frame; ``posture`` is the joints' target in its null
    space and the inverse kinematics' seed (default ``initial_joint_guess``), held with
    ``posture_stiffness`` and ``posture_damping``. ``locked_joints`` welds joints at a position
    (a gripper's fingers under a probe). ``lower_limits``, ``upper_limits``, ``velocity_limits``
    and ``torque_limits`` (one per moving joint) tighten the model's; ``joint_damping`` sets its
    joints' damping (N m s/rad), ``joint_friction`` their Coulomb friction (N m) on the
    simulated arm alone (the controller's model has none). ``manipulability_threshold``: the task Jacobian's
    sqrt(det(J J^T)) below which the start is refused and a path warned of (0: unchecked).
    ``inertia_errors``: the simulated arm's links off the controller's model, each named body's
    mass and inertia scaled by its factor. ``disturbance_time_constant`` (s; None: off): the
    sampled loop's disturbance observer, which takes out what the model does not explain.
    """

    model: str = "models/arm.sdf"
    base_frame: str = "base"
    tool_frame: str = "tool"
    base_position: list[float] = dataclasses.field(default_factory=partial(list, (0.0, 0.0, 0.0)))
    base_pitch: float = 0.0
    tool_pitch: float = 0.0
    control_period: typing.Optional[float] = None
    initial_joint_guess: list[float] = dataclasses.field(default_factory=partial(list, (-0.4, 1.3, 0.7)))
    base_pose: typing.Optional[list[float]] = None
    tool_orientation: typing.Optional[list[float]] = None
    probe_offset: list[float] = dataclasses.field(default_factory=partial(list, (0.0, 0.0, 0.0)))
    posture: typing.Optional[list[float]] = None
    posture_stiffness: float = 25.0
    posture_damping: float = 10.0
    locked_joints: dict[str, float] = dataclasses.field(default_factory=dict)
    lower_limits: typing.Optional[list[float]] = None
    upper_limits: typing.Optional[list[float]] = None
    velocity_limits: typing.Optional[list[float]] = None
    torque_limits: typing.Optional[list[float]] = None
    joint_damping: typing.Optional[list[float]] = None
    joint_friction: typing.Optional[list[float]] = None
    manipulability_threshold: float = 0.0
    inertia_errors: dict[str, float] = dataclasses.field(default_factory=dict)
    disturbance_time_constant: typing.Optional[float] = None

    @property
    def spatial(self):
        """An arm driven by the operational-space loop (``tool_orientation`` set)."""
        return self.tool_orientation is not None

    def resolved_model(self):
        """(the model file's path, {package: folder}); raises ParameterError naming ``model``."""
        try:
            return resolve_model(self.model, _REPOSITORY)
        except ModelError as error:
            raise ParameterError(error.field, error.message) from None

    def posture_for(self, count):
        posture = self.posture if self.posture is not None else self.initial_joint_guess
        if len(posture) != count:
            raise ParameterError("posture" if self.posture is not None else
                                 "initial_joint_guess",
                                 f"must have one entry per joint of the arm ({count}), got "
                                 f"{len(posture)}")
        return np.asarray(posture, dtype=float)

    def validate(self):
        """Raises ParameterError naming the first invalid field."""
        self.resolved_model()
        for name, length in (("base_pose", 6), ("tool_orientation", 3), ("probe_offset", 3)):
            value = getattr(self, name)
            if value is not None and (len(value) != length or not np.all(np.isfinite(value))):
                raise ParameterError(name, f"must be a finite {length}-vector, got {value!r}")
        for name in ("posture", "lower_limits", "upper_limits", "velocity_limits",
                     "torque_limits", "joint_damping", "joint_friction"):
            value = getattr(self, name)
            if value is not None and (not value or not np.all(np.isfinite(value))):
                raise ParameterError(name, f"must be a list of finite numbers, got {value!r}")
        for name in ("velocity_limits", "torque_limits"):
            if getattr(self, name) is not None and min(getattr(self, name)) <= 0:
                raise ParameterError(name, "must be positive")
        for name in ("joint_damping", "joint_friction"):
            if getattr(self, name) is not None and min(getattr(self, name)) < 0:
                raise ParameterError(name, "must be non-negative")
        if self.joint_friction is not None and not self.spatial:
            raise ParameterError("joint_friction", "is for a spatial arm (tool_orientation set)")
        for name in ("posture_stiffness", "posture_damping", "manipulability_threshold"):
            if not (np.isfinite(getattr(self, name)) and getattr(self, name) >= 0):
                raise ParameterError(name, f"must be non-negative, got {getattr(self, name)!r}")
        if self.disturbance_time_constant is not None:
            if not (np.isfinite(self.disturbance_time_constant)
                    and self.disturbance_time_constant > 0):
                raise ParameterError("disturbance_time_constant", "must be None or positive, got "
                                     f"{self.disturbance_time_constant!r}")
            if self.control_period is None:
                raise ParameterError("disturbance_time_constant", "needs a sampled loop "
                                                                  "(control_period)")
        for name, scale in self.inertia_errors.items():
            if not (np.isfinite(scale) and scale > 0):
                raise ParameterError(f"inertia_errors.{name}", f"must be positive, got {scale!r}")
        if len(self.base_position) != 3 or not np.all(np.isfinite(self.base_position)):
            raise ParameterError("base_position",
                                 f"must be a finite 3-vector, got {self.base_position!r}")
        TaskSpaceGains.validate(self)
        for name in ("base_pitch", "tool_pitch"):
            if not np.isfinite(getattr(self, name)):
                raise ParameterError(name, "must be finite")
        if self.control_period is not None and not (
                np.isfinite(self.control_period) and self.control_period > 0):
            raise ParameterError("control_period",
                                 f"must be None or positive, got {self.control_period!r}")
        if not self.spatial and len(self.initial_joint_guess) != 3:
            raise ParameterError("initial_joint_guess",
                                 f"must have 3 entries, got {self.initial_joint_guess!r}")
        return self

    def base_transform(self):
        if self.base_pose is not None:
            x, y, z, roll, pitch, yaw = self.base_pose
            return RigidTransform(RollPitchYaw(roll, pitch, yaw), np.array([x, y, z]))
        return RigidTransform(RollPitchYaw(0.0, self.base_pitch, 0.0), np.asarray(self.base_position))


@dataclasses.dataclass
class ArmHandles:
    """What :func:`add_arm` added to the builder, and the ports to connect.

    Inputs to connect: ``tool_acceleration`` (u along n), ``measured_force`` (f_c as the inner loop
    sees it), ``surface_target`` (world position, only its components orthogonal to n are used),
    ``contact_force`` (the true f_c, applied to the tip). ``orientation_target`` may stay
    unconnected (``config.tool_pitch`` is used). Outputs: ``tool_state`` [z3, z4],
    ``tool_position`` (world), ``arm_state`` (plant state).
    """

    config: ArmConfig
    plant: MultibodyPlant
    scene_graph: SceneGraph
    model_instance: object
    contact_normal: np.ndarray
    surface_origin: np.ndarray
    kinematics: ToolKinematics
    feedback_linearization: TaskSpaceFeedbackLinearization
    # The contact force's adapter to the plant (ToolContactGeneralizedForce's ports).
    contact_force_adapter: object
    tool_acceleration: object
    measured_force: object
    surface_target: object
    orientation_target: object
    contact_force: object
    tool_state: object
    tool_position: object
    arm_state: object
    joint_torque: object = None
    # Where the arm is simulated, when not in ``plant`` (the controller's model): the workpiece's
    # multibody plant and the arm's model instance in it.
    simulation_plant: object = None
    simulation_instance: object = None

    def task(self):
        return self.kinematics.task()

    def tool_position_for(self, z3, tangential_offset=0.0):
        """World tip position at z3 along n from the surface origin, displaced by
        ``tangential_offset`` along the in-plane tangent t = n x y."""
        return (self.surface_origin + self.contact_normal * float(z3)
                + self.task().tangent * float(tangential_offset))

    def configuration_for(self, z3, pitch=None, tangential_offset=0.0):
        """Joint positions with the tip at :meth:`tool_position_for` and the tool pitch ``pitch``
        (default ``config.tool_pitch``)."""
        pitch = self.config.tool_pitch if pitch is None else pitch
        q = self.task().configuration_for(
            self.tool_position_for(z3, tangential_offset), pitch, self.config.initial_joint_guess)
        lower = self.plant.GetPositionLowerLimits()
        upper = self.plant.GetPositionUpperLimits()
        if np.any(q < lower) or np.any(q > upper):
            raise OutOfReach(f"z3={z3} (tangential_offset={tangential_offset}, pitch={pitch}) is "
                             f"outside the arm's reach within its joint limits: q={q}")
        return q


# The tool's kinematics along the normal as expressions (normal_expressions), by the arm's model
# file (and its modification time), placement, frames, normal and surface origin: building a
# sweep's thousand diagrams of one arm derives them once.
_KINEMATICS = {}


def _normal_kinematics(plant, config, normal, origin):
    path = config.resolved_model()[0]
    key = (str(path), path.stat().st_mtime_ns, config.base_frame, config.tool_frame,
           tuple(config.base_position), config.base_pitch, tuple(normal), tuple(origin))
    if key not in _KINEMATICS:
        _KINEMATICS[key] = normal_expressions(plant, normal, origin, config.tool_frame)
    return _KINEMATICS[key]


def add_arm(builder, config, contact_normal, surface_origin, initial_z3, scene_graph=None,
            torque_limits=None):
    """Adds the arm to ``builder`` and returns its :class:`ArmHandles`.

    Creates a continuous MultibodyPlant (time_step = 0) registered with ``scene_graph`` (a new
    SceneGraph is added when None), welds the model's base frame at ``config.base_transform()``,
    finalises the plant, and sets its default joint positions so that the tip is at z3 =
    ``initial_z3`` on the line through ``surface_origin`` along ``contact_normal``, at rest.
    The plant's ``actuation``, ``applied_generalized_force`` and the kinematics' ``arm_state`` are
    connected here; with ``torque_limits`` (N m per joint) the actuation is saturated on the way.
    """
    config.validate()
    normal = np.asarray(contact_normal, dtype=float)
    if normal.shape != (3,) or np.linalg.norm(normal) < 1e-12:
        raise ValueError(f"contact_normal must be a nonzero 3-vector, got {contact_normal!r}")
    normal = normal / np.linalg.norm(normal)
    origin = np.asarray(surface_origin, dtype=float)
    if origin.shape != (3,) or not np.all(np.isfinite(origin)):
        raise ValueError(f"surface_origin must be a finite 3-vector, got {surface_origin!r}")

    if scene_graph is None:
        scene_graph = builder.AddNamedSystem("scene_graph", SceneGraph())
    plant = builder.AddNamedSystem("arm_plant", MultibodyPlant(time_step=0.0))
    try:
        # Parsed before the plant is a geometry source: its bodies and joints alone. The contact
        # is the scalar law at the tip, so the model's collision shapes take no part (a plant
        # with collision shapes queries them at every step); its visual ones are registered.
        (model_instance,) = Parser(plant).AddModels(str(config.resolved_model()[0]))
        plant.WeldFrames(plant.world_frame(),
                         plant.GetFrameByName(config.base_frame, model_instance),
                         config.base_transform())
        plant.RegisterAsSourceForSceneGraph(scene_graph)
        register_visual_geometry(plant, model_instance, config)
        plant.Finalize()
    except (RuntimeError, ValueError) as error:
        raise _model_error(config, error) from None
    kinematics, feedback, tool_state, actuation = _add_inner_loop(
        builder, plant, config, normal, origin, plant.get_state_output_port(), torque_limits)
    # The continuous-time loop (tool state -> contact force -> force on the tip), evaluated at
    # every integrator stage, in C++; ToolKinematics gives the other kinematic outputs.
    adapter = ToolContactGeneralizedForce.add_to(builder, plant.num_velocities(),
                                                 prefix="tool_contact_force")
    builder.Connect(plant.get_geometry_pose_output_port(),
                    scene_graph.get_source_pose_port(plant.get_source_id()))
    builder.Connect(scene_graph.get_query_output_port(), plant.get_geometry_query_input_port())
    adapter.connect(builder, tool_state.outputs["normal_jacobian"], "normal_jacobian")
    builder.Connect(actuation, plant.get_actuation_input_port())
    builder.Connect(adapter.outputs["generalized_force"],
                    plant.get_applied_generalized_force_input_port())

    handles = ArmHandles(
        config=config, plant=plant, scene_graph=scene_graph, model_instance=model_instance,
        contact_normal=normal, surface_origin=origin, kinematics=kinematics,
        feedback_linearization=feedback, contact_force_adapter=adapter,
        tool_acceleration=feedback.GetInputPort("tool_acceleration"),
        measured_force=feedback.GetInputPort("measured_force"),
        surface_target=feedback.GetInputPort("surface_target"),
        orientation_target=feedback.GetInputPort("orientation_target"),
        contact_force=adapter.inputs["contact_force"][0],
        tool_state=tool_state.outputs["tool_state"],
        tool_position=kinematics.GetOutputPort("tool_position"),
        arm_state=plant.get_state_output_port(), joint_torque=actuation)
    plant.SetDefaultPositions(handles.configuration_for(initial_z3))
    return handles


def _add_inner_loop(builder, plant, config, normal, origin, arm_state, torque_limits):
    """The arm's inner loop on ``plant`` (the arm's own, or the controller's model of it), each
    part fed the simulated ``arm_state``: ToolKinematics, the task-space feedback linearisation
    and the tool's normal state (C++). Returns them and the actuation port, saturated at
    ``torque_limits`` (N m per joint: what the motors cannot exceed) where given."""
    try:
        kinematics = builder.AddNamedSystem(
            "tool_kinematics", ToolKinematics(plant, normal, origin, config.tool_frame))
    except (RuntimeError, ValueError) as error:
        raise _model_error(config, error) from None
    feedback = builder.AddNamedSystem(
        "task_space_feedback_linearization",
        TaskSpaceFeedbackLinearization(
            plant, normal, config.tool_frame,
            tangent_stiffness=config.tangent_stiffness, tangent_damping=config.tangent_damping,
            orientation_stiffness=config.orientation_stiffness,
            orientation_damping=config.orientation_damping,
            orientation_target=config.tool_pitch, period=config.control_period))
    tool_state = ToolNormalState.add_to(
        builder, plant, normal, origin, config.tool_frame, prefix="tool_normal_state",
        expressions=_normal_kinematics(plant, config, normal, origin))
    builder.Connect(arm_state, kinematics.GetInputPort("arm_state"))
    tool_state.connect(builder, arm_state, "arm_state")
    builder.Connect(arm_state, feedback.GetInputPort("arm_state"))
    actuation = feedback.GetOutputPort("actuation")
    if torque_limits:
        limits = np.asarray(torque_limits, dtype=float)
        saturation = builder.AddNamedSystem("torque_limits", Saturation(-limits, limits))
        builder.Connect(actuation, saturation.get_input_port())
        actuation = saturation.get_output_port()
    return kinematics, feedback, tool_state, actuation


def _model_error(config, error):
    # Drake's parser reports over many lines; the first says what is wrong.
    first_line = next((line for line in str(error).splitlines() if line.strip()), "")
    return ParameterError("model", f"{config.resolved_model()[0]} is not a usable arm model: "
                          f"{first_line.strip()}")


def tool_direction(config, contact_normal):
    """The tool's pointing direction in its tool frame: the contact normal seen from the tool at
    its orientation target (R_WT = Ry(tool_pitch))."""
    R_WT = RollPitchYaw(0.0, config.tool_pitch, 0.0).ToRotationMatrix()
    return R_WT.inverse().multiply(np.asarray(contact_normal, dtype=float))


def add_arm_to_workpiece(workpiece, config, material, tip="sphere", tip_radius=0.01,
                         tip_mass=0.05, probe_length=0.05):
    """Adds the arm model to the workpiece's multibody plant (not yet finalised), its base
    frame welded at ``config.base_transform()``; its links' collision geometries get the contact's
    ``material``, and the tip (:meth:`WorkpiecePlant.add_tip`) is welded to its tool frame,
    pointing along the contact normal at the tool's orientation target. Returns the arm's model
    instance; :func:`connect_arm` wires it once the plant is finalised."""
    config.validate()
    plant, scene_graph = workpiece.plant, workpiece.scene_graph
    try:
        parser = Parser(plant)
        parser.SetAutoRenaming(True)
        (instance,) = parser.AddModels(str(config.resolved_model()[0]))
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(config.base_frame, instance),
                         config.base_transform())
        tool_frame = plant.GetFrameByName(config.tool_frame, instance)
    except (RuntimeError, ValueError) as error:
        raise _model_error(config, error) from None
    # What touches the box is contact: the links as the model describes them, in the contact's
    # material.
    for index in plant.GetBodyIndices(instance):
        for geometry in plant.GetCollisionGeometriesForBody(plant.get_body(index)):
            scene_graph.AssignRole(plant.get_source_id(), geometry, material.properties(),
                                   RoleAssign.kReplace)
    workpiece.add_tip(tool_frame, tool_direction(config, workpiece.normal), material, tip,
                      tip_radius, tip_mass, probe_length)
    from active_damping.diagrams.scenario.spatial_arm import exclude_self_collisions
    exclude_self_collisions(plant, scene_graph, instance, workpiece.tip)
    return instance


def _control_plant(config, tip_mass, tip_pose):
    """The controller's model of the arm: a MultibodyPlant of the arm alone (no geometry), its
    tip's load (``tip_mass`` at ``tip_pose`` in the tool frame) welded on, as a robot's
    controller is told its tool's load. Returns the plant and the arm's model instance."""
    plant = MultibodyPlant(time_step=0.0)
    try:
        (instance,) = Parser(plant).AddModels(str(config.resolved_model()[0]))
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(config.base_frame, instance),
                         config.base_transform())
        load = plant.AddRigidBody("tool_load", instance,
                                  SpatialInertia.SolidSphereWithMass(tip_mass, 0.01))
        plant.WeldFrames(plant.GetFrameByName(config.tool_frame, instance), load.body_frame(),
                         tip_pose)
        plant.Finalize()
    except (RuntimeError, ValueError) as error:
        raise _model_error(config, error) from None
    return plant, instance


def connect_arm(builder, workpiece, instance, config, initial_z3, torque_limits=None,
                contact_offset=(0.0, 0.0, 0.0)):
    """Wires the arm of :func:`add_arm_to_workpiece` once the workpiece's plant is finalised:
    the inner loop on the controller's own plant, fed the simulated arm's state, its torques to
    the arm's actuators (saturated at ``torque_limits``, N m per joint, when given); z3 is
    measured from the pressed point at rest. The tangential target (the workpiece's position) is
    moved by ``contact_offset`` (the pressed point's offset from the face's centre). Returns
    the :class:`ArmHandles`; the arm's default positions put the tip at z3 = ``initial_z3``."""
    plant, normal = workpiece.plant, workpiece.normal
    origin = workpiece.rest_contact_point
    control, control_instance = _control_plant(
        config, workpiece.tip_mass,
        RigidTransform(-tool_direction(config, normal) * workpiece.probe_length))
    arm_state = plant.get_state_output_port(instance)
    kinematics, feedback, tool_state, actuation = _add_inner_loop(
        builder, control, config, normal, origin, arm_state, torque_limits)
    builder.Connect(actuation, plant.get_actuation_input_port(instance))
    surface_target = feedback.GetInputPort("surface_target")
    offset = np.asarray(contact_offset, dtype=float)
    if np.any(offset != 0.0):
        moved = builder.AddNamedSystem("surface_target_offset", Adder(2, 3))
        constant = builder.AddNamedSystem("contact_offset", ConstantVectorSource(offset))
        builder.Connect(constant.get_output_port(), moved.get_input_port(1))
        builder.Connect(moved.get_output_port(), surface_target)
        surface_target = moved.get_input_port(0)
    handles = ArmHandles(
        config=config, plant=control, scene_graph=workpiece.scene_graph,
        model_instance=control_instance,
        contact_normal=normal, surface_origin=origin, kinematics=kinematics,
        feedback_linearization=feedback, contact_force_adapter=None,
        tool_acceleration=feedback.GetInputPort("tool_acceleration"),
        measured_force=feedback.GetInputPort("measured_force"),
        surface_target=surface_target,
        orientation_target=feedback.GetInputPort("orientation_target"),
        contact_force=None, tool_state=tool_state.outputs["tool_state"],
        tool_position=kinematics.GetOutputPort("tool_position"), arm_state=arm_state,
        joint_torque=actuation, simulation_plant=plant, simulation_instance=instance)
    plant.SetDefaultPositions(instance, handles.configuration_for(initial_z3))
    return handles


def set_arm_initial_state(handles, diagram_context, z3, z4=0.0, pitch=None, tangential_offset=0.0):
    """Sets the arm in ``diagram_context`` so that the tool state is [z3, z4]: the tip on the line
    through the surface origin along n (shifted by ``tangential_offset`` along t), the given pitch
    (default ``config.tool_pitch``), moving along n at z4 with no tangential or angular velocity.
    Returns the joint positions."""
    q = handles.configuration_for(z3, pitch, tangential_offset)
    control = handles.plant
    control_context = control.CreateDefaultContext()
    control.SetPositions(control_context, q)
    J = handles.task().task_jacobian(control_context)
    v = np.linalg.solve(J, np.array([float(z4), 0.0, 0.0]))
    plant = handles.simulation_plant or control
    instance = handles.simulation_instance or handles.model_instance
    plant_context = plant.GetMyMutableContextFromRoot(diagram_context)
    plant.SetPositions(plant_context, instance, q)
    plant.SetVelocities(plant_context, instance, v)
    return q
