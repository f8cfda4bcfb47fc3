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
import re
import xml.etree.ElementTree as ElementTree
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.parsing import PackageMap, Parser
from pydrake.multibody.tree import FixedOffsetFrame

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
    root = _xml_root(path)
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


# The mesh files Drake's contact can use (their convex hulls).
_CONTACT_MESHES = (".obj", ".vtk", ".gltf")
LOGGER = logging.getLogger("active_damping")


def _xml_root(path):
    """The model file's XML root; a Drake file's undeclared ``drake:`` prefix (which Drake's
    parser takes) declared for reading."""
    text = Path(path).read_text()
    if "drake:" in text and "xmlns:drake" not in text:
        text = re.sub(r"<(sdf|robot)\b", r'<\1 xmlns:drake="drake"', text, count=1)
    try:
        return ElementTree.fromstring(text)
    except ElementTree.ParseError as error:
        raise ModelError("model", f"{path} is not a usable arm model: {error}") from None


def _lock_urdf_joint(joint, position):
    """A URDF <joint> held at ``position``: a fixed joint whose origin is the old one moved by
    the joint's motion there."""
    kind = joint.get("type")
    if kind not in ("revolute", "continuous", "prismatic"):
        raise ModelError("locked_joints", f"{joint.get('name')} is a {kind} joint; only "
                                          f"revolute and prismatic joints can be locked")
    origin = joint.find("origin")
    xyz = [float(v) for v in (origin.get("xyz", "0 0 0") if origin is not None
                              else "0 0 0").split()]
    rpy = [float(v) for v in (origin.get("rpy", "0 0 0") if origin is not None
                              else "0 0 0").split()]
    axis_element = joint.find("axis")
    axis = np.array([float(v) for v in (axis_element.get("xyz", "1 0 0")
                                        if axis_element is not None else "1 0 0").split()])
    axis = axis / np.linalg.norm(axis)
    motion = (RigidTransform(RotationMatrix.MakeAxisAngle(axis, position), np.zeros(3))
              if kind != "prismatic" else RigidTransform(axis * position))
    from pydrake.math import RollPitchYaw
    X = RigidTransform(RollPitchYaw(*rpy), np.array(xyz)).multiply(motion)
    for child in list(joint):
        if child.tag in ("axis", "limit", "dynamics", "mimic", "safety_controller",
                         "calibration", "origin"):
            joint.remove(child)
    joint.set("type", "fixed")
    ElementTree.SubElement(joint, "origin", {
        "xyz": " ".join(f"{v:.17g}" for v in X.translation()),
        "rpy": " ".join(f"{v:.17g}" for v in RollPitchYaw(X.rotation()).vector())})


@functools.lru_cache(maxsize=None)
def _usable_text(path, mtime, locked):
    """(the model's text as Drake can use it, the collision elements left out) from a URDF or
    SDF file: collision meshes in a format Drake's contact does not take (STL) left out; the
    ``locked`` joints ((name, position) pairs) made fixed (URDF); a URDF's own weld of its base
    to the world (a link named "world") left out, so that the scenario places the base;
    relative mesh paths made absolute, so the text parses as the file does. The text is None
    where the file needs none of this (it is parsed as it is)."""
    del mtime
    root = _xml_root(path)
    changed = bool(locked)
    folder = Path(path).parent
    removed = 0
    for parent in list(root.iter()):
        for collision in list(parent.findall("collision")):
            files = [mesh.get("filename") for mesh in collision.iter("mesh")
                     if mesh.get("filename")] + [uri.text for uri in collision.iter("uri")
                                                  if uri.text]
            if any(Path(name.strip()).suffix.lower() not in _CONTACT_MESHES for name in files):
                parent.remove(collision)
                removed += 1
                changed = True
    if root.tag == "robot":
        joints = {joint.get("name"): joint for joint in root.findall("joint")}
        for name, position in locked:
            if name not in joints:
                raise ModelError("locked_joints", f"no joint {name!r} in {Path(path).name}")
            _lock_urdf_joint(joints[name], position)
        for link in root.findall("link"):
            if link.get("name") == "world":
                changed = True
                root.remove(link)
                for joint in root.findall("joint"):
                    if joint.find("parent") is not None and joint.find("parent").get(
                            "link") == "world":
                        root.remove(joint)
    elif locked:
        raise ModelError("locked_joints", f"{Path(path).name}: joints are locked in URDF models")
    if not changed:
        return None, 0
    for element, attribute in ([(mesh, "filename") for mesh in root.iter("mesh")]
                               + [(uri, None) for uri in root.iter("uri")]):
        value = element.get(attribute) if attribute else element.text
        if value and "://" not in value and not Path(value.strip()).is_absolute():
            absolute = str(folder / value.strip())
            if attribute:
                element.set(attribute, absolute)
            else:
                element.text = absolute
    return ElementTree.tostring(root, encoding="unicode"), removed


def parse_model(parser, path, locked_joints=None, field_name="model"):
    """Adds the model at ``path`` with ``parser`` (its package map set), as
    :func:`_usable_text` makes it, and returns its model instance; collision shapes left out
    are warned of once."""
    path = Path(path)
    locked = tuple(sorted((name, float(value)) for name, value in (locked_joints or {}).items()))
    text, removed = _usable_text(str(path), path.stat().st_mtime_ns, locked)
    if removed:
        _warn_once(path, removed, field_name)
    with quiet_ignored_tags():
        if text is None:
            (instance,) = parser.AddModels(str(path))
        else:
            (instance,) = parser.AddModelsFromString(text, path.suffix.lstrip(".").lower())
    return instance


@functools.lru_cache(maxsize=None)
def _warn_once(path, removed, field_name):
    LOGGER.warning("tool.arm.%s: %s has %d collision meshes Drake's contact cannot use (STL): "
                   "left out (those links take no part in Drake's contact, and the camera sees "
                   "them only as their visual meshes allow)", field_name, path.name, removed)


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
    locked = dict(locked_joints or {})
    efforts, mimics = joint_facts_of(path)
    # A mimic joint is a coupler constraint, which the continuous plant does not take: both
    # joints locked (the mimic gone with them), or bad input.
    for follower, leader in mimics.items():
        if not (follower in locked and leader in locked):
            raise ModelError("locked_joints", f"{follower} mimics {leader} in {path.name}; the "
                                              f"continuous plant takes no mimic constraint: "
                                              f"lock both")
    try:
        instance = parse_model(parser, path, locked)
    except (RuntimeError, ValueError, ElementTree.ParseError) as error:
        if isinstance(error, ModelError):
            raise
        first_line = next((line for line in str(error).splitlines() if line.strip()), "")
        raise ModelError("model", f"{path} is not a usable arm model: {first_line.strip()}") \
            from None
    for name, frame_field in ((base_frame, "base_frame"), (tool_frame, "tool_frame")):
        if not plant.HasFrameNamed(name, instance):
            frames = sorted({plant.get_frame(index).name()
                             for index in plant.GetFrameIndices(instance)})
            raise ModelError(frame_field, f"no frame {name!r} in {path.name} (its frames: "
                                          f"{', '.join(frames[:12])}{', ...' if len(frames) > 12 else ''})")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(base_frame, instance),
                     base_pose)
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

    for values, name in ((damping, "joint_damping"),):
        if values is not None and len(values) != count:
            raise ModelError(name, f"must have one entry per moving joint ({count}), got "
                                   f"{len(values)}")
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
        # (Before Finalize the plant lists its actuators only as a whole.)
        if not any(plant.get_joint_actuator(index).joint().index() == joint.index()
                   for index in plant.GetJointActuatorIndices()):
            plant.AddJointActuator(f"{joint.name()}_motor", joint, float(torque_limits[i]))
    return ArmModel(instance, moving, lower_limits, upper_limits, velocity_limits,
                    torque_limits, task, tool, locked)
