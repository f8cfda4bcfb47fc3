"""A run as a ROS 2 bag (MCAP storage), and a bag read back for ``replay``.

Every ``run`` writes ``run.mcap``: standard ROS 2 message types, stamped with the simulated time
(the MCAP log time of each message is its stamp, except ``/box/tracked``, logged when the
measurement reached the observer), written with the ``rosbags`` library, so that Foxglove,
PlotJuggler, ``ros2 bag`` and ``rosbags`` read it without this project's code:

======================================  =====================================  =====================
topic                                   type                                   what
======================================  =====================================  =====================
``/camera/image``                       sensor_msgs/msg/Image (rgb8)           each frame the tracker
                                                                               tracked, at its capture
``/camera/camera_info``                 sensor_msgs/msg/CameraInfo             the intrinsics, with
                                                                               each frame
``/force_torque``                       geometry_msgs/msg/WrenchStamped        the force sensor's
                                                                               reading (frame world)
``/force_torque/plant``                 geometry_msgs/msg/WrenchStamped        the multibody plant's
                                                                               whole wrench
``/tool/normal_state``                  sensor_msgs/msg/JointState             z3, z4 as joint
                                                                               ``tool_normal``
``/joint_states``                       sensor_msgs/msg/JointState             an arm's joints
``/box/tracked``                        geometry_msgs/msg/PointStamped         the measured box centre
``/box/estimate``                       geometry_msgs/msg/PointStamped         the observer's estimate
``/box/true``                           geometry_msgs/msg/PointStamped         the true box centre
``/tf``, ``/tf_static``                 tf2_msgs/msg/TFMessage                 world -> box, tool;
                                                                               world -> camera
``/law/desired_force``                  std_msgs/msg/Float64                   N
``/law/tool_acceleration``              std_msgs/msg/Float64                   the law's u, m/s^2
``/law/phase``                          std_msgs/msg/Int32                     the law's phase, when
                                                                               it changes
``/supervisor/mode``                    std_msgs/msg/Int32                     the supervisor's mode,
                                                                               when it changes
``/observer/nis``                       std_msgs/msg/Float64                   each innovation's NIS
======================================  =====================================  =====================

The wrench and the tool's state come at the force sensor's instants (every 4 ms, as a cell records
them); the estimate, the truth, the law's outputs, the arm's joints and ``/tf`` every 16 ms
(``log.csv`` keeps every sample); the phase, the mode and the NIS when they change; the frames
at the camera's captures. Images are raw (rgb8), stored losslessly and uncompressed (a bag
without them in zstd-compressed chunks); ``run --bag no-images`` leaves them out.

:mod:`active_damping.diagrams.running.bag_reader` reads a bag back (ours or a cell's) for
``replay``.
"""


import bisect
import os
import shutil
import tempfile
import typing
from dataclasses import dataclass
from pathlib import Path

import numpy as np


# The topics `run` writes, by what they carry.
TOPICS = {"image": "/camera/image", "camera_info": "/camera/camera_info",
          "wrench": "/force_torque", "plant_wrench": "/force_torque/plant",
          "tool_state": "/tool/normal_state", "joint_states": "/joint_states",
          "tracked": "/box/tracked", "estimate": "/box/estimate", "truth": "/box/true",
          "tf": "/tf", "tf_static": "/tf_static", "desired_force": "/law/desired_force",
          "tool_acceleration": "/law/tool_acceleration", "phase": "/law/phase",
          "mode": "/supervisor/mode",
          "nis": "/observer/nis"}

WORLD, CAMERA_FRAME, BOX_FRAME, TOOL_FRAME = "world", "camera_optical", "box", "tool_tip"


def stamp_ns(time):
    """A time in s as integer nanoseconds (a bag's stamps)."""
    return int(round(float(time) * 1e9))


def _scenario_error(message):
    from active_damping.diagrams.scenario.documents import ScenarioError
    return ScenarioError(message)


@dataclass
class BagLayout:
    """What the writer needs of a scenario, as plain numbers (the writer may run in a process
    of its own, which imports no Drake): the contact normal, the box's nominal centre and the
    pressed surface's point (world, m); the camera's image size, intrinsics (fx, fy, cx, cy),
    period and pose (translation, quaternion x y z w) where it renders; the arm's joint names."""

    normal: tuple
    nominal: tuple
    surface: tuple
    camera: typing.Optional[dict] = None
    joint_names: tuple = ()


def bag_layout(scenario, joint_names=()) -> BagLayout:
    """The BagLayout of ``scenario`` (and of the arm's ``joint_names``)."""
    normal = np.asarray(scenario.contact_normal, dtype=float)
    normal = normal / np.linalg.norm(normal)
    nominal = np.asarray(scenario.environment.nominal_position, dtype=float)
    surface = nominal - normal * scenario.environment.box_size / 2
    camera = None
    config = getattr(scenario.sensing.measurement, "camera", None)
    if config is not None and scenario.sensing.measurement.renders:
        from active_damping.diagrams.scenario.camera import tracker_intrinsics
        X_WC = config.X_WC()
        q = X_WC.rotation().ToQuaternion()
        camera = {"width": int(config.width), "height": int(config.height),
                  "intrinsics": tuple(float(v) for v in tracker_intrinsics(config)),
                  "period": float(config.period),
                  "translation": tuple(float(v) for v in X_WC.translation()),
                  "quaternion": (q.x(), q.y(), q.z(), q.w())}
    return BagLayout(tuple(normal), tuple(nominal), tuple(surface), camera, tuple(joint_names))


def _typestore():
    from rosbags.typesys import Stores, get_typestore
    return get_typestore(Stores.ROS2_HUMBLE)


def _stamp(types, ns):
    return types["builtin_interfaces/msg/Time"](sec=int(ns // 1_000_000_000),
                                                nanosec=int(ns % 1_000_000_000))


class BagWriter:
    """Writes a run's ROS 2 bag to ``path`` (a single .mcap file) as the run records it: the
    sink of the diagram's :class:`SignalRecorder` and :class:`FrameRecorder`
    (:meth:`record`, :meth:`record_frame`). Messages are buffered and written in time order;
    the file appears at ``path`` only once the bag is closed whole (an interrupted run leaves
    none)."""

    def __init__(self, path, layout: BagLayout, images=True):
        from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer

        self.path = Path(path)
        self.images = images
        self.joint_names = list(layout.joint_names)
        self._store = _typestore()
        self._types = self._store.types
        self._folder = Path(tempfile.mkdtemp(prefix=".bag-", dir=self.path.parent))
        # Version 8 of rosbag2's metadata: the same MCAP file, without a YAML dump a topic.
        self._writer = Writer(self._folder / "run", version=8, storage_plugin=StoragePlugin.MCAP)
        self._camera = layout.camera
        if not (images and self._camera is not None):
            # zstd chunks for the signals (about 5x smaller); not for the frames, whose pixel
            # noise zstd shrinks by 16 % at 1.5 s of CPU a 6 s run.
            self._writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        self._writer.open()
        self._connections = {}
        self._pending = []      # (log time ns, topic, type, message), in time order
        self._pending_times = []
        self._last = {}         # the last value of each state topic
        self._header_now = self._transforms = None
        self._last_measurement = None
        self._measured, self._valid = np.zeros(3), False
        self._flushed = 0
        self._normal = np.asarray(layout.normal, dtype=float)
        self._nominal = np.asarray(layout.nominal, dtype=float)
        self._surface = np.asarray(layout.surface, dtype=float)
        self._margin = 0 if self._camera is None else stamp_ns(2 * self._camera["period"])

    # The sink's interface.
    def record(self, time, samples):
        """One instant's samples of the diagram's signals, by name."""
        ns = stamp_ns(time)
        self._header_now = self._header(ns)
        self._transforms = []
        for name, values in samples.items():
            handler = getattr(self, f"_on_{name}", None)
            if handler is not None:
                handler(ns, values)
        if self._transforms:
            self._queue(ns, TOPICS["tf"], "tf2_msgs/msg/TFMessage",
                        self._types["tf2_msgs/msg/TFMessage"](transforms=self._transforms))
        if ns - self._flushed > 500_000_000:
            # The signals come in time order, a frame up to two periods after its capture:
            # what is older than that is written, so that the buffer stays short.
            self._flushed = ns
            self._flush(until=ns - self._margin)

    def record_frame(self, capture_time, image):
        if not self.images:
            return
        ns = stamp_ns(capture_time)
        self._flush(until=ns)
        T = self._types
        header = self._header(ns, CAMERA_FRAME)
        height, width = image.shape[:2]
        rgb = np.ascontiguousarray(image[:, :, :3]).reshape(-1)
        self._write(TOPICS["image"], "sensor_msgs/msg/Image", ns, T["sensor_msgs/msg/Image"](
            header=header, height=height, width=width, encoding="rgb8", is_bigendian=0,
            step=3 * width, data=rgb))
        self._write(TOPICS["camera_info"], "sensor_msgs/msg/CameraInfo", ns,
                    self._camera_info(header, width, height))

    # Each recorded signal, as its messages.
    def _header(self, ns, frame=WORLD):
        T = self._types
        return T["std_msgs/msg/Header"](stamp=_stamp(T, ns), frame_id=frame)

    def _point(self, ns, topic, position, header=None):
        T = self._types
        x, y, z = (float(v) for v in position)
        self._queue(ns, topic, "geometry_msgs/msg/PointStamped", T["geometry_msgs/msg/PointStamped"](
            header=header or self._header_now, point=T["geometry_msgs/msg/Point"](x=x, y=y, z=z)))

    def _scalar(self, ns, topic, value, integer=False, on_change=False):
        # A state (the law's phase, the supervisor's mode, the last innovation's NIS) is
        # published when it changes.
        if on_change:
            if self._last.get(topic) == value:
                return
            self._last[topic] = value
        T = self._types
        if integer:
            self._queue(ns, topic, "std_msgs/msg/Int32",
                        T["std_msgs/msg/Int32"](data=int(round(float(value)))))
        else:
            self._queue(ns, topic, "std_msgs/msg/Float64", T["std_msgs/msg/Float64"](
                data=float(value)))

    def _wrench(self, ns, topic, force, torque, frame=None):
        T = self._types
        vector = T["geometry_msgs/msg/Vector3"]
        self._queue(ns, topic, "geometry_msgs/msg/WrenchStamped",
                    T["geometry_msgs/msg/WrenchStamped"](
                        header=self._header_now if frame is None else self._header(ns, frame),
                        wrench=T["geometry_msgs/msg/Wrench"](
                            force=vector(*(float(v) for v in force)),
                            torque=vector(*(float(v) for v in torque)))))

    def _joint_state(self, ns, topic, names, positions, velocities):
        T = self._types
        self._queue(ns, topic, "sensor_msgs/msg/JointState", T["sensor_msgs/msg/JointState"](
            header=self._header_now, name=list(names),
            position=np.asarray(positions, dtype=np.float64),
            velocity=np.asarray(velocities, dtype=np.float64),
            effort=np.zeros(0, dtype=np.float64)))

    def _transform(self, ns, child, translation, quaternion=(0.0, 0.0, 0.0, 1.0), header=None):
        T = self._types
        x, y, z = (float(v) for v in translation)
        qx, qy, qz, qw = quaternion
        return T["geometry_msgs/msg/TransformStamped"](
            header=header or self._header_now, child_frame_id=child,
            transform=T["geometry_msgs/msg/Transform"](
                translation=T["geometry_msgs/msg/Vector3"](x=x, y=y, z=z),
                rotation=T["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw)))

    def _on_force_sample(self, ns, value):
        # The workpiece pushes the tool back along -n: the reading is the force on the sensor.
        self._wrench(ns, TOPICS["wrench"], -self._normal * value[0], (0.0, 0.0, 0.0))

    def _on_sensor_wrench(self, ns, value):
        self._wrench(ns, TOPICS["plant_wrench"], value[3:6], value[0:3], "force_sensor")

    def _on_tool_state(self, ns, value):
        self._joint_state(ns, TOPICS["tool_state"], ["tool_normal"], value[:1], value[1:2])

    def _on_tool_pose(self, ns, value):
        self._transforms.append(self._transform(ns, TOOL_FRAME,
                                                self._surface + self._normal * value[0]))

    def _on_joint_state(self, ns, value):
        count = value.size // 2
        names = self.joint_names or [f"joint_{index + 1}" for index in range(count)]
        self._joint_state(ns, TOPICS["joint_states"], names, value[:count], value[count:])

    def _on_box_position(self, ns, value):
        self._point(ns, TOPICS["truth"], value)
        self._transforms.append(self._transform(ns, BOX_FRAME, value))

    def _on_environment_state(self, ns, value):
        self._on_box_position(ns, self._nominal + self._normal * value[0])

    def _on_workpiece_position(self, ns, value):
        self._point(ns, TOPICS["estimate"], value)

    def _on_desired_force(self, ns, value):
        self._scalar(ns, TOPICS["desired_force"], value[0])

    def _on_tool_acceleration(self, ns, value):
        self._scalar(ns, TOPICS["tool_acceleration"], value[0])

    def _on_controller_phase(self, ns, value):
        self._scalar(ns, TOPICS["phase"], value[0], integer=True, on_change=True)

    def _on_supervisor_mode(self, ns, value):
        self._scalar(ns, TOPICS["mode"], value[0], integer=True, on_change=True)

    def _on_innovation_nis(self, ns, value):
        if np.isfinite(value[0]):
            self._scalar(ns, TOPICS["nis"], value[0], on_change=True)

    def _on_position_measurement(self, ns, value):
        self._measured = value

    def _on_measurement_valid(self, ns, value):
        self._valid = value[0] >= 0.5

    def _on_measurement_time(self, ns, value):
        # A new capture, as the observer reads it (after the position and its validity): a
        # valid one is stamped with its capture and logged when it arrived.
        stamp = value[0]
        key = (stamp, self._valid)
        if not np.isfinite(stamp) or key == self._last_measurement:
            return
        self._last_measurement = key
        if self._valid:
            self._point(ns, TOPICS["tracked"], self._measured,
                        header=self._header(stamp_ns(stamp)))

    def _camera_info(self, header, width, height):
        fx, fy, cx, cy = self._camera["intrinsics"]
        T = self._types
        return T["sensor_msgs/msg/CameraInfo"](
            header=header, height=height, width=width, distortion_model="plumb_bob",
            d=np.zeros(5), k=np.array([fx, 0, cx, 0, fy, cy, 0, 0, 1], dtype=float),
            r=np.eye(3).reshape(-1), p=np.array([fx, 0, cx, 0, 0, fy, cy, 0, 0, 0, 1, 0],
                                                dtype=float),
            binning_x=0, binning_y=0, roi=T["sensor_msgs/msg/RegionOfInterest"](
                x_offset=0, y_offset=0, height=0, width=0, do_rectify=False))

    # Writing.
    def _queue(self, ns, topic, msgtype, message):
        # The signals come in time order: the queue stays sorted by appending.
        self._pending.append((ns, topic, msgtype, message))
        self._pending_times.append(ns)

    def _flush(self, until=None):
        count = len(self._pending) if until is None else bisect.bisect_right(
            self._pending_times, until)
        for ns, topic, msgtype, message in self._pending[:count]:
            self._write(topic, msgtype, ns, message)
        del self._pending[:count]
        del self._pending_times[:count]

    def _write(self, topic, msgtype, ns, message):
        connection = self._connections.get(topic)
        if connection is None:
            connection = self._connections[topic] = self._writer.add_connection(
                topic, msgtype, typestore=self._store)
        self._writer.write(connection, ns, self._store.serialize_cdr(message, msgtype))

    def _static(self):
        if self._camera is None:
            return
        T = self._types
        self._write(TOPICS["tf_static"], "tf2_msgs/msg/TFMessage", 0, T["tf2_msgs/msg/TFMessage"](
            transforms=[self._transform(0, CAMERA_FRAME, self._camera["translation"],
                                        self._camera["quaternion"], header=self._header(0))]))

    def __enter__(self):
        self._static()
        return self

    def __exit__(self, kind, error, trace):
        try:
            if kind is None:
                self._flush()
            self._writer.close()
            if kind is None:
                os.replace(self._folder / "run" / "run.mcap", self.path)
        finally:
            shutil.rmtree(self._folder, ignore_errors=True)
        return False
