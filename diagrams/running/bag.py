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

:func:`read_recording` reads a bag (ours or a cell's, its topics named by a :class:`TopicMap`)
into the arrays :class:`active_damping.systems.recording.StampedPlayer` plays.
"""


import bisect
import os
import shutil
import tempfile
import typing
from dataclasses import dataclass, field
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
# What replay reads (the force sensor's wrench, the tool's state) comes at every sample, every 4
# ms; what a viewer shows (the estimate, the truth, the law's outputs, the arm's joints, /tf)
# every 16 ms (62.5 Hz, meshcat's rate here), log.csv keeping every sample. (Each message costs
# about 20 us to make and write with rosbags: at 4 ms they all made a synthetic run about 20 %
# slower.)
VIEW_PERIOD_NS = 16_000_000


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


class DeferredBag:
    """The sink a run attaches to its recorders, writing ``run.mcap`` once the simulation is
    over: it keeps each instant's samples (as the run's log keeps its own) and spools the frames
    to a file beside the bag, and :meth:`write_in_background` then writes the bag in a child
    process forked at that moment, on the other core while the run makes its figures. (With
    rosbags a message costs about 20 us to make and write, and the first of each type 5 ms:
    written inline, the bag made a synthetic run about 15 % slower.)

    Lifetime: the child is forked after the simulation. Of the run's threads (meshcat's
    server, the renderer's) it has none, and it takes none of their locks: it runs Python,
    numpy, rosbags and file writes only. It ignores SIGINT (the run handles Ctrl-C), ends when
    the run's process is gone (killed outright), writes the bag at ``path`` and ends with
    ``os._exit``. The run waits for it (:meth:`BagJob.wait`) before its outputs move into place,
    and kills it (:meth:`BagJob.cancel`) if it stops before. Where there is no fork, the bag is
    written in the run's own process."""

    def __init__(self, path, layout: BagLayout, images=True):
        self.path = Path(path)
        self.layout = layout
        self.images = images
        self._kinds = {}        # the signals' names and sizes: the blocks of their rows
        self._filled = {}       # ... and the rows filled in the last block
        self._frames_path = self.path.with_name(f".{self.path.name}.frames")
        self._frames = None
        self._frame_stamps = []
        self._frame_shape = None
        self._job = None

    # Rows a block of a recorder's samples.
    _BLOCK = 4096

    def record(self, time, samples):
        # One row an instant, [time, the values...], in blocks by recorder (the names and sizes
        # of its signals kept once): about 8 bytes a value, as the run's log keeps its own.
        key = tuple((name, len(values)) for name, values in samples.items())
        blocks = self._kinds.setdefault(key, [])
        if not blocks or self._filled[key] == self._BLOCK:
            blocks.append(np.empty((self._BLOCK, 1 + sum(size for _, size in key))))
            self._filled[key] = 0
        row = blocks[-1][self._filled[key]]
        row[0] = time
        row[1:] = np.concatenate(list(samples.values()))
        self._filled[key] += 1

    def _unpacked(self):
        """(time, {name: values}) of every recorded instant, in time order."""
        import heapq

        def rows(key, blocks):
            for number, block in enumerate(blocks):
                count = self._filled[key] if number == len(blocks) - 1 else self._BLOCK
                for row in block[:count]:
                    samples, start = {}, 1
                    for name, size in key:
                        samples[name] = row[start:start + size]
                        start += size
                    yield row[0], samples

        streams = [rows(key, blocks) for key, blocks in self._kinds.items()]
        yield from heapq.merge(*streams, key=lambda entry: entry[0])

    def record_frame(self, capture_time, image):
        if not self.images:
            return
        if self._frames is None:
            self._frames = open(self._frames_path, "wb")
            self._frame_shape = image.shape
        self._frames.write(np.ascontiguousarray(image).tobytes())
        self._frame_stamps.append(capture_time)

    def write(self):
        """Writes the bag, in this process."""
        frames = None
        if self._frame_stamps:
            frames = np.memmap(self._frames_path, dtype=np.uint8, mode="r",
                               shape=(len(self._frame_stamps), *self._frame_shape))
        # Each frame where the run recorded it: at the next capture, a period after its own.
        period = self.layout.camera["period"] if self.layout.camera else 0.0
        with BagWriter(self.path, self.layout, self.images) as writer:
            index = 0
            for time, samples in self._unpacked():
                while (index < len(self._frame_stamps)
                       and self._frame_stamps[index] + period <= time + 1e-9):
                    writer.record_frame(self._frame_stamps[index], frames[index])
                    index += 1
                writer.record(time, samples)
            for index in range(index, len(self._frame_stamps)):
                writer.record_frame(self._frame_stamps[index], frames[index])
        del frames

    def write_in_background(self) -> "BagJob":
        import signal

        if self._frames is not None:
            self._frames.close()
        if not hasattr(os, "fork"):
            self.write()
            self._job = BagJob(self, None, None)
            return self._job
        read, write = os.pipe()
        # SIGINT and SIGTERM wait until each side knows its part: the child that it ignores
        # Ctrl-C (and ends by os._exit, never through the run's own code), the run that it has
        # a writer to stop.
        held = signal.pthread_sigmask(signal.SIG_BLOCK, (signal.SIGINT, signal.SIGTERM))
        pid = os.fork()
        if pid == 0:
            code = 1
            try:
                signal.signal(signal.SIGINT, signal.SIG_IGN)
                signal.signal(signal.SIGTERM, signal.SIG_DFL)
                signal.pthread_sigmask(signal.SIG_SETMASK, held)
                os.close(read)
                from active_damping.diagrams.commands.pool import end_with_parent
                end_with_parent(os.getppid())
                self.write()
                code = 0
            except BaseException as error:     # told to the run, which reports it
                try:
                    os.write(write, f"{type(error).__name__}: {error}".encode()[:4000])
                except OSError:
                    pass
            finally:
                os._exit(code)
        try:
            os.close(write)
            # Known before a held Ctrl-C arrives: cancel() then stops it.
            self._job = BagJob(self, pid, read)
            return self._job
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, held)

    def cancel(self):
        """Stops the writer if one runs, and removes the spooled frames."""
        if self._job is not None:
            self._job.cancel()
        self.discard()

    def discard(self):
        Path(self._frames_path).unlink(missing_ok=True)


class BagJob:
    """The bag being written by :meth:`DeferredBag.write_in_background`'s child."""

    def __init__(self, bag, pid, pipe):
        self._bag, self._pid, self._pipe = bag, pid, pipe

    def wait(self):
        """Waits for the bag; raises OSError with the writer's error where it failed."""
        if self._pid is None:
            self._bag.discard()
            return
        chunks = []
        while True:
            chunk = os.read(self._pipe, 4096)
            if not chunk:
                break
            chunks.append(chunk)
        _, status = os.waitpid(self._pid, 0)
        self._finish()
        code = os.waitstatus_to_exitcode(status)
        if code != 0:
            message = b"".join(chunks).decode(errors="replace") or (
                f"the writer ended by signal {-code}" if code < 0 else f"exit status {code}")
            raise OSError(f"run.mcap: {message}")

    def cancel(self):
        """Stops the writer if it still runs (the run stopped before its outputs were whole)."""
        if self._pid is not None:
            import signal
            try:
                os.kill(self._pid, signal.SIGKILL)
                os.waitpid(self._pid, 0)
            except (ProcessLookupError, ChildProcessError):
                pass
            self._finish()

    def _finish(self):
        if self._pipe is not None:
            os.close(self._pipe)
        self._pid = self._pipe = None
        self._bag.discard()


# Reading a bag back.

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
