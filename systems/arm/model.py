"""An arm's model from its URDF or SDF file, into a MultibodyPlant: ``package://`` paths resolved
from an installed package, the base welded at its pose, joints locked, the task frame at the
probe's tip, an actuator on every joint that moves (with the model's effort limit), and the
limits and damping the scenario sets.

A ``package://NAME/...`` model is found in the package NAME that Drake's package map knows (its
``ROS_PACKAGE_PATH``), or in an installed Python distribution of that name which holds a
``package.xml`` of that name (``pip install example-robot-data`` gives ``example-robot-data``).
"""

import contextlib
import functools
import importlib.metadata
import logging
import xml.etree.ElementTree as ElementTree
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.parsing import PackageMap, Parser
from pydrake.multibody.tree import FixedOffsetFrame, PrismaticJoint, RevoluteJoint, WeldJoint

# The task frame's name: the tool frame moved by the probe's offset.
TASK_FRAME = "probe_tip"


class ModelError(ValueError):
    """A model the project cannot use; ``field`` names the config field at fault."""

    def __init__(self, field_name, message):
        super().__init__(message)
        self.field = field_name
        self.message = message


@functools.lru_cache(maxsize=None)
def _distribution_package(name):
    """The folder of the package.xml named ``name`` in the installed distribution ``name``, or
    None."""
    try:
        distribution = importlib.metadata.distribution(name)
    except importlib.metadata.PackageNotFoundError:
        return None
    for file in distribution.files or ():
        if file.name == "package.xml" and file.parent.name == name:
            return Path(distribution.locate_file(file)).parent
    return None


def package_root(name):
    """The folder of the package ``name`` (see the module docstring), or None."""
    packages = PackageMap()
    packages.PopulateFromRosPackagePath()
    if packages.Contains(name):
        return Path(packages.GetPath(name))
    return _distribution_package(name)


def resolve_model(model, relative_to):
    """(the model file's path, {package name: folder}) for ``model``: a ``package://`` URI, an
    absolute path, or a path relative to ``relative_to``. Raises ModelError naming ``model``."""
    packages = {}
    if model.startswith("package://"):
        name, _, rest = model[len("package://"):].partition("/")
        root = package_root(name)
        if root is None:
            raise ModelError("model", f"unknown package {name!r} in {model} (install it: "
                                      f"pip install {name}, or active-damping[robots])")
        packages[name] = root
        path = root / rest
    else:
        path = Path(model)
        if not path.is_absolute():
            path = Path(relative_to) / path
    if not path.is_file():
        raise ModelError("model", f"file not found: {path}")
    return path, packages


@functools.lru_cache(maxsize=None)
def _joint_facts_of_file(path, mtime):
    """({joint name: effort limit (N m or N)}, {joint: the joint it mimics}) as the model file
    writes them (URDF's <limit effort> and <mimic>, SDF's <axis><limit><effort>): Drake keeps the
    efforts only on actuators it makes from a URDF <transmission>."""
    del mtime
    limits, mimics = {}, {}
    root = ElementTree.parse(path).getroot()
    for joint in root.iter("joint"):
        name = joint.get("name")
        limit = joint.find("limit")
        if limit is not None and limit.get("effort") is not None:
            limits[name] = float(limit.get("effort"))
        effort = joint.find("axis/limit/effort")
        if effort is not None and effort.text:
            limits[name] = float(effort.text)
        mimic = joint.find("mimic")
        if mimic is not None and mimic.get("joint"):
            mimics[name] = mimic.get("joint")
    return limits, mimics


def joint_facts_of(path):
    path = Path(path)
    return _joint_facts_of_file(str(path), path.stat().st_mtime_ns)


class _IgnoredTagFilter(logging.Filter):
    """Drops Drake's parser warnings about tags it ignores (a URDF's <safety_controller>,
    ROS's controller settings): they do not change the model."""

    def filter(self, record):
        return "is currently unsupported and will be ignored" not in record.getMessage()


@contextlib.contextmanager
def quiet_ignored_tags():
    logger = logging.getLogger("drake")
    quiet = _IgnoredTagFilter()
    logger.addFilter(quiet)
    try:
        yield
    finally:
        logger.removeFilter(quiet)


@dataclass
class ArmModel:
    """What :func:`add_arm_model` put in a plant: the arm's model instance, its moving joints
    (in order of their velocities), their limits (after the scenario's) and the task frame."""

    instance: object
    joints: list
    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    torque: np.ndarray
    task_frame: object
    tool_frame: object
    locked: dict = field(default_factory=dict)


def _locked_pose(joint, position):
    """The child frame's pose in the parent frame of ``joint`` held at ``position``."""
    if isinstance(joint, RevoluteJoint):
        return RigidTransform(RotationMatrix.MakeAxisAngle(joint.revolute_axis(), position),
                              np.zeros(3))
    if isinstance(joint, PrismaticJoint):
        return RigidTransform(joint.translation_axis() * position)
    raise ModelError("locked_joints", f"{joint.name()} is a {joint.type_name()} joint; only "
                                      f"revolute and prismatic joints can be locked")


def add_arm_model(plant, path, packages, base_frame, base_pose, tool_frame, probe_offset,
                  locked_joints=None, lower=None, upper=None, velocity=None, torque=None,
                  damping=None, auto_rename=False):
    """Parses the arm model at ``path`` into ``plant`` (not finalised) and prepares it (see the
    module docstring); returns its :class:`ArmModel`. Limits and damping, when given, are one
    entry per moving joint and may only tighten the model's (or set damping). Raises
    ModelError naming the field at fault."""
    parser = Parser(plant)
    parser.SetAutoRenaming(auto_rename)
    for name, root in packages.items():
        if not parser.package_map().Contains(name):
            parser.package_map().Add(name, str(root))
    try:
        with quiet_ignored_tags():
            (instance,) = parser.AddModels(str(path))
    except (RuntimeError, ValueError) as error:
        first_line = next((line for line in str(error).splitlines() if line.strip()), "")
        raise ModelError("model", f"{path} is not a usable arm model: {first_line.strip()}") \
            from None
    for name, frame_field in ((base_frame, "base_frame"), (tool_frame, "tool_frame")):
        if not plant.HasFrameNamed(name, instance):
            frames = sorted({plant.get_frame(index).name()
                             for index in plant.GetFrameIndices(instance)})
            raise ModelError(frame_field, f"no frame {name!r} in {path.name} (its frames: "
                                          f"{', '.join(frames[:12])}{', ...' if len(frames) > 12 else ''})")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(base_frame, instance), base_pose)
    joints = [plant.get_joint(index) for index in plant.GetJointIndices(instance)]
    names = {joint.name(): joint for joint in joints}
    locked = dict(locked_joints or {})
    efforts, mimics = joint_facts_of(path)
    # A mimic joint is a coupler constraint, which the continuous plant does not take: both
    # joints locked (the constraint dropped with them), or bad input.
    for follower, leader in mimics.items():
        if not (follower in locked and leader in locked):
            raise ModelError("locked_joints", f"{follower} mimics {leader} in {path.name}; the "
                                              f"continuous plant takes no mimic constraint: "
                                              f"lock both")
    for constraint in plant.GetConstraintIds() if mimics else ():
        plant.RemoveConstraint(constraint)
    for name, position in locked.items():
        if name not in names:
            raise ModelError("locked_joints", f"no joint {name!r} in {path.name}")
        joint = names[name]
        pose = _locked_pose(joint, float(position))
        plant.RemoveJoint(joint)
        plant.AddJoint(WeldJoint(f"{name}_locked", joint.frame_on_parent(),
                                 joint.frame_on_child(), pose))
    moving = [joint for joint in (plant.get_joint(index)
                                  for index in plant.GetJointIndices(instance))
              if joint.num_velocities() == 1]
    others = [joint.name() for joint in (plant.get_joint(index)
                                         for index in plant.GetJointIndices(instance))
              if joint.num_velocities() > 1]
    if others:
        raise ModelError("model", f"{path.name} has joints of more than one degree of freedom "
                                  f"({', '.join(others)}): weld its base (base_frame)")
    tool = plant.GetFrameByName(tool_frame, instance)
    task = plant.AddFrame(FixedOffsetFrame(TASK_FRAME, tool, RigidTransform(
        np.asarray(probe_offset, dtype=float))))
    count = len(moving)
    model_torque = np.array([efforts.get(joint.name(), np.inf) for joint in moving])
    model_lower = np.array([joint.position_lower_limits()[0] for joint in moving])
    model_upper = np.array([joint.position_upper_limits()[0] for joint in moving])
    model_velocity = np.array([joint.velocity_upper_limits()[0] for joint in moving])

    def tightened(values, model_values, name, tighter):
        if values is None:
            return model_values
        values = np.asarray(values, dtype=float)
        if values.shape != (count,):
            raise ModelError(name, f"must have one entry per moving joint ({count}: "
                                   f"{', '.join(joint.name() for joint in moving)}), got "
                                   f"{values.size}")
        loose = ~tighter(values, model_values)
        if np.any(loose):
            i = int(np.argmax(loose))
            raise ModelError(name, f"may only tighten the model's limits: {moving[i].name()} "
                                   f"{values[i]:g} against the model's {model_values[i]:g}")
        return values

    lower_limits = tightened(lower, model_lower, "lower_limits", np.greater_equal)
    upper_limits = tightened(upper, model_upper, "upper_limits", np.less_equal)
    velocity_limits = tightened(velocity, model_velocity, "velocity_limits", np.less_equal)
    torque_limits = tightened(torque, model_torque, "torque_limits", np.less_equal)
    if not np.all(lower_limits < upper_limits):
        raise ModelError("lower_limits", "must be below upper_limits for every joint")
    if not np.all(np.isfinite(torque_limits)):
        missing = [joint.name() for joint, limit in zip(moving, torque_limits)
                   if not np.isfinite(limit)]
        raise ModelError("torque_limits", f"the model gives no effort limit for "
                                          f"{', '.join(missing)}: set torque_limits")
    for i, joint in enumerate(moving):
        joint.set_position_limits([lower_limits[i]], [upper_limits[i]])
        joint.set_velocity_limits([-velocity_limits[i]], [velocity_limits[i]])
        if damping is not None:
            joint.set_default_damping(float(damping[i]))
        if not any(plant.get_joint_actuator(index).joint().index() == joint.index()
                   for index in plant.GetJointActuatorIndices(instance)):
            plant.AddJointActuator(f"{joint.name()}_motor", joint, float(torque_limits[i]))
    return ArmModel(instance, moving, lower_limits, upper_limits, velocity_limits,
                    torque_limits, task, tool, locked)
