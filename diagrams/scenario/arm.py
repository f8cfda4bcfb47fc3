"""Builder for the three-link arm: a continuous MultibodyPlant with its SceneGraph, the tool
kinematics, the task-space feedback linearisation and the contact-force adapter.

``add_arm`` leaves open the ports a contact-transition diagram connects (see :class:`ArmHandles`):
the arm in, the tool state out, and three inputs (``tool_acceleration``, ``measured_force``,
``surface_target``) plus the true ``contact_force`` applied to the tip.
"""

import dataclasses
import typing
from functools import partial
from pathlib import Path

import numpy as np

from pydrake.geometry import SceneGraph
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.primitives import Saturation

from active_damping.systems.arm.feedback_linearization import (
    TaskSpaceFeedbackLinearization,
    TaskSpaceGains,
    ToolContactGeneralizedForce,
    ToolKinematics,
    ToolNormalState,
)
from active_damping.systems.arm.loop import normal_expressions
from active_damping.systems.arm.task import OutOfReach
from active_damping.models import MODELS
from active_damping.systems.parameters import ParameterError

# A relative model path starts where the models/ folder stands (the repository root in a
# checkout, the package in an installed copy).
_REPOSITORY = MODELS.parent


@dataclasses.dataclass
class ArmConfig(TaskSpaceGains):
    """The arm's model, placement and inner-loop gains (:class:`active_damping.systems.arm.feedback_linearization.TaskSpaceGains`).

    ``model`` is a path to the SDF/URDF, relative to the repository root unless absolute.
    ``base_position`` and ``base_pitch`` place the base frame in the world (the pitch is a rotation
    about world y, so the arm stays in the x-z plane). ``control_period`` is None for a continuous
    computed-torque loop or the period [s] of a sampled one with zero-order hold.
    ``initial_joint_guess`` selects the inverse-kinematics branch (elbow up for the default arm).
    ``tool_pitch`` is the tool's orientation target [rad] (0: pointing straight down).
    """

    model: str = "models/arm.sdf"
    base_frame: str = "base"
    tool_frame: str = "tool"
    base_position: list[float] = dataclasses.field(default_factory=partial(list, (0.0, 0.0, 0.0)))
    base_pitch: float = 0.0
    tool_pitch: float = 0.0
    control_period: typing.Optional[float] = None
    initial_joint_guess: list[float] = dataclasses.field(default_factory=partial(list, (-0.4, 1.3, 0.7)))

    def model_path(self):
        path = Path(self.model)
        return path if path.is_absolute() else _REPOSITORY / path

    def validate(self):
        """Raises ParameterError naming the first invalid field."""
        if not self.model_path().is_file():
            raise ParameterError("model", f"file not found: {self.model_path()}")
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
        if len(self.initial_joint_guess) != 3:
            raise ParameterError("initial_joint_guess",
                                 f"must have 3 entries, got {self.initial_joint_guess!r}")
        return self

    def base_pose(self):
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
    path = config.model_path()
    key = (str(path), path.stat().st_mtime_ns, config.base_frame, config.tool_frame,
           tuple(config.base_position), config.base_pitch, tuple(normal), tuple(origin))
    if key not in _KINEMATICS:
        _KINEMATICS[key] = normal_expressions(plant, normal, origin, config.tool_frame)
    return _KINEMATICS[key]


def add_arm(builder, config, contact_normal, surface_origin, initial_z3, scene_graph=None,
            torque_limits=None):
    """Adds the arm to ``builder`` and returns its :class:`ArmHandles`.

    Creates a continuous MultibodyPlant (time_step = 0) registered with ``scene_graph`` (a new
    SceneGraph is added when None), welds the model's base frame at ``config.base_pose()``,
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
    plant.RegisterAsSourceForSceneGraph(scene_graph)
    builder.Connect(plant.GetOutputPort("geometry_pose"), scene_graph.get_source_pose_port(plant.get_source_id()))
    builder.Connect(scene_graph.get_query_output_port(), plant.get_geometry_query_input_port())

    try:
        (model_instance,) = Parser(plant).AddModels(str(config.model_path()))
        plant.WeldFrames(plant.world_frame(),
                         plant.GetFrameByName(config.base_frame, model_instance),
                         config.base_pose())
        plant.Finalize()
        kinematics = builder.AddNamedSystem(
            "tool_kinematics", ToolKinematics(plant, normal, origin, config.tool_frame))
    except (RuntimeError, ValueError) as error:
        # Drake's parser reports over many lines; the first says what is wrong.
        first_line = next((line for line in str(error).splitlines() if line.strip()), "")
        raise ParameterError("model", f"{config.model_path()} is not a usable arm model: "
                             f"{first_line.strip()}") from None
    feedback = builder.AddNamedSystem(
        "task_space_feedback_linearization",
        TaskSpaceFeedbackLinearization(
            plant, normal, config.tool_frame,
            tangent_stiffness=config.tangent_stiffness, tangent_damping=config.tangent_damping,
            orientation_stiffness=config.orientation_stiffness,
            orientation_damping=config.orientation_damping,
            orientation_target=config.tool_pitch, period=config.control_period))
    # The continuous-time loop (tool state -> contact force -> force on the tip), evaluated at
    # every integrator stage, in C++; ToolKinematics gives the other kinematic outputs.
    tool_state = ToolNormalState.add_to(
        builder, plant, normal, origin, config.tool_frame, prefix="tool_normal_state",
        expressions=_normal_kinematics(plant, config, normal, origin))
    adapter = ToolContactGeneralizedForce.add_to(builder, plant.num_velocities(),
                                                 prefix="tool_contact_force")

    builder.Connect(plant.get_state_output_port(), kinematics.GetInputPort("arm_state"))
    tool_state.connect(builder, plant.get_state_output_port(), "arm_state")
    adapter.connect(builder, tool_state.outputs["normal_jacobian"], "normal_jacobian")
    builder.Connect(plant.get_state_output_port(), feedback.GetInputPort("arm_state"))
    actuation = feedback.GetOutputPort("actuation")
    if torque_limits:
        # Joint torques the motors cannot exceed (N m): the commanded torque, saturated.
        limits = np.asarray(torque_limits, dtype=float)
        saturation = builder.AddNamedSystem("torque_limits", Saturation(-limits, limits))
        builder.Connect(actuation, saturation.get_input_port())
        actuation = saturation.get_output_port()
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


def set_arm_initial_state(handles, diagram_context, z3, z4=0.0, pitch=None, tangential_offset=0.0):
    """Sets the arm in ``diagram_context`` so that the tool state is [z3, z4]: the tip on the line
    through the surface origin along n (shifted by ``tangential_offset`` along t), the given pitch
    (default ``config.tool_pitch``), moving along n at z4 with no tangential or angular velocity.
    Returns the joint positions."""
    plant = handles.plant
    q = handles.configuration_for(z3, pitch, tangential_offset)
    plant_context = plant.GetMyMutableContextFromRoot(diagram_context)
    plant.SetPositions(plant_context, q)
    J = handles.task().task_jacobian(plant_context)
    plant.SetVelocities(plant_context, np.linalg.solve(J, np.array([float(z4), 0.0, 0.0])))
    return q
