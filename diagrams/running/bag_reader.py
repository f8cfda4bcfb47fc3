"""A ROS 2 bag read back for ``replay``: ours (the topics ``run`` writes, see
:mod:`active_damping.diagrams.running.bag`) or a cell's, its topics named by a :class:`TopicMap`,
into the arrays :class:`active_damping.systems.recording.StampedPlayer` plays.
"""

import tempfile
import typing
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from active_damping.diagrams.running.bag import (TOOL_FRAME, TOPICS, _scenario_error, _typestore,
                                                 bag_layout)

@dataclass
class TopicMap:
    """Where a bag holds what ``replay`` reads (a small YAML file, ``--topics``); the defaults
    are the topics ``run`` writes. ``force_axis`` is the direction, in the wrench's frame, along
    which its force is the force pressing the tool (None: -contact_normal, the world frame's, as
    ``run`` writes it). The tool's state along the normal is ``tool_state`` (a JointState whose
    first joint is z3, z4), or, where ``tool_pose`` names a topic, the tool tip's pose in the
    world (a PoseStamped, a TransformStamped, or the frame ``tool_frame`` of a tf2
    TFMessage): z3 its position along the normal from the pressed face at rest, z4 its rate by
    differences; or, where ``joint_states`` names a topic and the scenario's tool is an arm, the
    arm's JointState (joints by name), through the scenario's own arm model and kinematics.
    ``image`` is read for a scenario whose measurement renders (the tracker runs on it),
    ``tracked`` for a synthetic one; ``truth`` (the true box centre) is optional, for the
    report."""

    wrench: str = TOPICS["wrench"]
    force_axis: typing.Optional[typing.List[float]] = None
    tool_state: str = TOPICS["tool_state"]
    tool_pose: typing.Optional[str] = None
    tool_frame: str = TOOL_FRAME
    joint_states: typing.Optional[str] = None
    image: str = TOPICS["image"]
    tracked: str = TOPICS["tracked"]
    truth: typing.Optional[str] = TOPICS["truth"]


def load_topic_map(path) -> TopicMap:
    """A TopicMap from a YAML file; an unknown key or a wrong value is one ScenarioError line."""
    from pydrake.common.yaml import yaml_load_typed
    if path is None:
        return TopicMap()
    path = Path(path)
    if not path.is_file():
        raise _scenario_error(f"--topics {path}: not found")
    try:
        topics = yaml_load_typed(schema=TopicMap, data=path.read_text(), defaults=TopicMap())
    except OSError as error:
        raise _scenario_error(f"--topics {path}: cannot read it ({error.strerror})") from None
    except UnicodeDecodeError:
        raise _scenario_error(f"--topics {path}: not a text file (UTF-8)") from None
    except Exception as error:     # the YAML parser's and the typed loader's own errors
        first = next((line for line in str(error).splitlines() if line.strip()), "")
        if "cannot be instantiated" in first:
            first = "a value of the wrong kind (force_axis is a list of 3 numbers, a topic a name)"
        raise _scenario_error(f"--topics {path}: {first.strip()}") from None
    if topics.force_axis is not None:
        axis = np.asarray(topics.force_axis, dtype=float)
        if axis.shape != (3,) or not np.all(np.isfinite(axis)) or np.linalg.norm(axis) < 1e-9:
            raise _scenario_error(f"--topics {path}: force_axis: must be a nonzero 3-vector, got "
                                f"{topics.force_axis}")
    return topics


@dataclass
class Recording:
    """What ``replay`` plays, as arrays (stamps in integer ns, in increasing order)."""

    force: tuple                          # (stamps, readings N)
    tool_state: tuple                     # (stamps, [z3, z4])
    frames: tuple | None = None           # (stamps, a sequence of HxWx4 uint8 frames)
    tracked: tuple | None = None          # (arrival stamps, capture stamps, positions)
    truth: tuple | None = None            # (stamps, positions)
    topics: dict = field(default_factory=dict)   # topic: (type, count)
    # The bag's stamp (ns) of replay's time 0: its first wrench's.
    origin_ns: int = 0

    @property
    def end_ns(self):
        return int(self.force[0][-1])


class _FrameSpool:
    """A bag's frames decoded to RGBA in an anonymous temporary file, read back through a memory
    map: a long recording's frames (1.2 MB each at 640x480) stay on disk, not in memory."""

    def __init__(self, height, width):
        self._file = tempfile.TemporaryFile()
        self._shape = (int(height), int(width), 4)
        self._count = 0

    def append(self, image) -> int:
        """Spools ``image``; returns its index."""
        self._file.write(np.ascontiguousarray(image, dtype=np.uint8).tobytes())
        self._count += 1
        return self._count - 1

    def frames(self, order):
        """The frames, in the order of the indices ``order``."""
        self._file.flush()
        return _Frames(np.memmap(self._file, dtype=np.uint8, mode="r",
                                 shape=(self._count, *self._shape)), np.asarray(order))


class _Frames:
    """A sequence of the spooled frames (an HxWx4 array each), in a given order."""

    def __init__(self, frames, order):
        self._frames, self._order = frames, order

    def __len__(self):
        return len(self._order)

    def __getitem__(self, index):
        return self._frames[self._order[index]]


_ENCODINGS = {"rgb8": (3, [0, 1, 2]), "bgr8": (3, [2, 1, 0]), "rgba8": (4, [0, 1, 2]),
              "bgra8": (4, [2, 1, 0]), "mono8": (1, [0, 0, 0])}


def _rgba(message, topic):
    encoding = message.encoding.lower()
    if encoding not in _ENCODINGS:
        raise _scenario_error(f"{topic}: images of encoding {message.encoding!r}; replay reads "
                            f"{', '.join(_ENCODINGS)}")
    channels, order = _ENCODINGS[encoding]
    data = np.asarray(message.data, dtype=np.uint8)
    rows = data.reshape(message.height, message.step)[:, :message.width * channels]
    pixels = rows.reshape(message.height, message.width, channels)
    image = np.empty((message.height, message.width, 4), dtype=np.uint8)
    image[:, :, :3] = pixels[:, :, order]
    image[:, :, 3] = 255
    return image


_POSE_TYPES = ("geometry_msgs/msg/PoseStamped", "geometry_msgs/msg/TransformStamped",
               "tf2_msgs/msg/TFMessage")


def _ns_of(header):
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def _tool_position(message, frame):
    """(stamp ns, world position) of the tool tip in a pose message; None for a TFMessage
    without ``frame``."""
    if hasattr(message, "pose"):
        position = message.pose.position
        return _ns_of(message.header), (position.x, position.y, position.z)
    transforms = [message] if hasattr(message, "transform") else [
        t for t in message.transforms if t.child_frame_id == frame]
    if not transforms:
        return None
    t = transforms[0]
    return _ns_of(t.header), (t.transform.translation.x, t.transform.translation.y,
                              t.transform.translation.z)


def _normal_state(entries, scenario):
    """[(stamp, (z3, z4))] of the tool tip's world positions: z3 along the normal from the
    pressed face at rest, z4 its rate by (second-order) differences."""
    stamps = np.array([e[0] for e in entries], dtype=np.int64)
    keep = np.concatenate(([True], np.diff(stamps) > 0))      # one pose an instant
    stamps = stamps[keep]
    positions = np.array([e[1] for e in entries], dtype=float)[keep]
    layout = bag_layout(scenario)
    z3 = (positions - np.asarray(layout.surface)) @ np.asarray(layout.normal)
    z4 = np.gradient(z3, stamps * 1e-9) if len(z3) > 1 else np.zeros_like(z3)
    return list(zip(stamps.tolist(), zip(z3, z4)))


def _arm_normal_state(entries, scenario, path, topic):
    """[(stamp, (z3, z4))] of an arm's joint states, through the scenario's own diagram: its arm's
    state set from each message (joints by name) and its ``tool_state`` evaluated."""
    from active_damping.diagrams.builder import build_diagram

    built = build_diagram(scenario)
    port = built.tool.joint_state
    if port is None:
        raise _scenario_error(f"bag {path}: topics.joint_states needs a scenario whose tool is "
                              f"an arm (tool.type: arm); its tool has no joints")
    plant = port.get_system()
    instance = next((i for i in range(plant.num_model_instances())
                     if plant.num_positions(_instance(i)) and
                     plant.get_state_output_port(_instance(i)) == port), None)
    instance = None if instance is None else _instance(instance)
    names = (plant.GetPositionNames(instance, add_model_instance_prefix=False,
                                    always_add_suffix=False) if instance is not None else
             plant.GetPositionNames(add_model_instance_prefix=False, always_add_suffix=False))
    context = built.diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    tool_state = built.diagram.GetOutputPort("tool_state")
    out = []
    for stamp, joint_names, positions, velocities in entries:
        index = {name: k for k, name in enumerate(joint_names)}
        missing = [name for name in names if name not in index]
        if missing:
            raise _scenario_error(f"bag {path}: {topic} lacks the arm's joints "
                                  f"{', '.join(missing)} (it names {', '.join(joint_names)})")
        order = [index[name] for name in names]
        if len(velocities) != len(positions):
            raise _scenario_error(f"bag {path}: {topic} needs a velocity for each position")
        state = np.concatenate((positions[order], velocities[order]))
        if instance is None:
            plant.SetPositionsAndVelocities(plant_context, state)
        else:
            plant.SetPositionsAndVelocities(plant_context, instance, state)
        out.append((stamp, tuple(tool_state.Eval(context)[:2])))
    built.close()
    return out


def _instance(index):
    from pydrake.multibody.tree import ModelInstanceIndex
    return ModelInstanceIndex(index)


def read_recording(path, topics: TopicMap, scenario) -> Recording:
    """The bag at ``path`` (a .mcap file or a rosbag2 folder) as a Recording for ``scenario``;
    a file that is not a bag, a topic the map names and the bag lacks, a topic of the wrong
    type, or images of a size the scenario's camera does not take, is one ScenarioError line."""
    from rosbags.highlevel import AnyReader

    from active_damping.diagrams.scenario.documents import ScenarioError as ScenarioErrorType

    path = Path(path)
    if not path.exists():
        raise _scenario_error(f"bag {path}: not found")
    renders = scenario.sensing.measurement.renders
    wanted = {"wrench": (topics.wrench, ("geometry_msgs/msg/WrenchStamped",))}
    if topics.joint_states:
        wanted["joint_states"] = (topics.joint_states, ("sensor_msgs/msg/JointState",))
    elif topics.tool_pose:
        wanted["tool_pose"] = (topics.tool_pose, _POSE_TYPES)
    else:
        wanted["tool_state"] = (topics.tool_state, ("sensor_msgs/msg/JointState",))
    if renders:
        wanted["image"] = (topics.image, ("sensor_msgs/msg/Image",))
    else:
        wanted["tracked"] = (topics.tracked, ("geometry_msgs/msg/PointStamped",))
    try:
        reader = AnyReader([path], default_typestore=_typestore())
        reader.open()
    except Exception as error:    # rosbags' and the storage's own errors, of many kinds
        reason = " ".join(str(error).split()) or type(error).__name__
        raise _scenario_error(f"bag {path}: not a ROS 2 bag rosbags can read ({reason})") from None
    try:
        held = {c.topic: c for c in reader.connections}
        listing = {topic: (c.msgtype, c.msgcount) for topic, c in held.items()}
        connections = {}
        for name, (topic, msgtype) in wanted.items():
            if topic not in held:
                what = ("the force sensor's wrench" if name == "wrench" else
                        "the camera's images (the scenario's measurement renders)"
                        if name == "image" else name.replace("_", " "))
                raise _scenario_error(
                    f"bag {path}: no topic {topic} ({what}, topics.{name}); it holds "
                    f"{', '.join(sorted(held)) or 'no topics'}")
            if held[topic].msgtype not in msgtype:
                raise _scenario_error(f"bag {path}: topic {topic} (topics.{name}) is "
                                      f"{held[topic].msgtype}, not {' or '.join(msgtype)}")
            connections[name] = held[topic]
        if topics.truth and topics.truth in held and \
                held[topics.truth].msgtype == "geometry_msgs/msg/PointStamped":
            connections["truth"] = held[topics.truth]
        streams = {name: [] for name in connections}
        spool = None
        by_topic = {c.topic: name for name, c in connections.items()}
        camera = getattr(scenario.sensing.measurement, "camera", None)
        for connection, log_time, raw in reader.messages(connections=list(connections.values())):
            name = by_topic[connection.topic]
            message = reader.deserialize(raw, connection.msgtype)
            if name == "tool_pose":
                pose = _tool_position(message, topics.tool_frame)
                if pose is not None:
                    streams[name].append(pose)
                continue
            if name == "joint_states":
                streams[name].append((_ns_of(message.header), list(message.name),
                                      np.asarray(message.position, dtype=float),
                                      np.asarray(message.velocity, dtype=float)))
                continue
            stamp = _ns_of(message.header)
            if name == "image":
                if (message.width, message.height) != (camera.width, camera.height):
                    raise _scenario_error(
                        f"bag {path}: the images on {connection.topic} are "
                        f"{message.width}x{message.height}; the scenario's camera takes "
                        f"{camera.width}x{camera.height} (sensing.measurement.camera)")
                if spool is None:
                    spool = _FrameSpool(message.height, message.width)
                streams[name].append((stamp, spool.append(_rgba(message, connection.topic))))
            elif name == "wrench":
                force = message.wrench.force
                streams[name].append((stamp, (force.x, force.y, force.z)))
            elif name == "tool_state":
                if not len(message.position) or not len(message.velocity):
                    raise _scenario_error(f"bag {path}: {connection.topic} needs a position and a "
                                        f"velocity (z3, z4) in each message")
                streams[name].append((stamp, (message.position[0], message.velocity[0])))
            elif name == "tracked":
                point = message.point
                streams[name].append((log_time, stamp, (point.x, point.y, point.z)))
            else:
                point = message.point
                streams[name].append((stamp, (point.x, point.y, point.z)))
    except ScenarioErrorType:
        raise
    except Exception as error:
        reason = " ".join(str(error).split()) or type(error).__name__
        raise _scenario_error(f"bag {path}: cannot read its messages ({reason})") from None
    finally:
        reader.close()
    if "truth" in streams and not streams["truth"]:
        del streams["truth"]          # optional: an empty one is none
    for name, entries in streams.items():
        if not entries:
            what = (f" with the frame {topics.tool_frame} (topics.tool_frame)"
                    if name == "tool_pose" else "")
            raise _scenario_error(f"bag {path}: topic {connections[name].topic} holds no "
                                  f"messages{what}")
        entries.sort(key=lambda entry: entry[0])
    if "tool_pose" in streams:
        streams["tool_state"] = _normal_state(streams.pop("tool_pose"), scenario)
    if "joint_states" in streams:
        streams["tool_state"] = _arm_normal_state(streams.pop("joint_states"), scenario, path,
                                                  connections["joint_states"].topic)
    axis = (-np.asarray(scenario.contact_normal, dtype=float) if topics.force_axis is None
            else np.asarray(topics.force_axis, dtype=float))
    axis = axis / np.linalg.norm(axis)
    wrench = streams["wrench"]
    recording = Recording(
        force=(np.array([e[0] for e in wrench], dtype=np.int64),
               np.array([e[1] for e in wrench], dtype=float) @ axis),
        tool_state=(np.array([e[0] for e in streams["tool_state"]], dtype=np.int64),
                    np.array([e[1] for e in streams["tool_state"]], dtype=float)),
        topics=listing)
    if "image" in streams:
        recording.frames = (np.array([e[0] for e in streams["image"]], dtype=np.int64),
                            spool.frames([e[1] for e in streams["image"]]))
    if "tracked" in streams:
        entries = streams["tracked"]
        recording.tracked = (np.array([e[0] for e in entries], dtype=np.int64),
                             np.array([e[1] for e in entries], dtype=np.int64),
                             np.array([e[2] for e in entries], dtype=float))
    if "truth" in streams:
        recording.truth = (np.array([e[0] for e in streams["truth"]], dtype=np.int64),
                           np.array([e[1] for e in streams["truth"]], dtype=float))
    return _from_first_wrench(recording, path)


# The longest recording replay plays (s): the longest run (the scenario's bound on a duration).
MAX_SPAN = 86400.0


def _from_first_wrench(recording, path):
    """The recording with every stamp from its first wrench's on: replay's time 0 (a run's own
    bag starts at 0; a cell's is stamped with the wall clock or its own sim time). A span beyond
    MAX_SPAN is refused."""
    origin = int(recording.force[0][0])
    span = (recording.force[0][-1] - origin) * 1e-9
    if span > MAX_SPAN:
        raise _scenario_error(f"bag {path}: its wrenches span {span:.0f} s; replay plays at most "
                              f"{MAX_SPAN:.0f} s")
    recording.origin_ns = origin
    if origin == 0:
        return recording
    recording.force = (recording.force[0] - origin, recording.force[1])
    recording.tool_state = (recording.tool_state[0] - origin, recording.tool_state[1])
    if recording.frames is not None:
        recording.frames = (recording.frames[0] - origin, recording.frames[1])
    if recording.tracked is not None:
        arrival, capture, positions = recording.tracked
        recording.tracked = (arrival - origin, capture - origin, positions)
    if recording.truth is not None:
        recording.truth = (recording.truth[0] - origin, recording.truth[1])
    return recording
