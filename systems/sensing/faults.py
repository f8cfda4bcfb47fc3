"""Faults of a real cell, as systems to put in a diagram: lost, wrong, late and wrongly stamped camera
frames, a push on the workpiece, an occluder in front of it.

- :class:`MeasurementFaults` sits between a position measurement (camera and tracker, or the
  synthetic sensor) and the observer, as the link between a camera and its consumer: it drops
  frames (at random and in a window), displaces some (tracker outliers), hands every frame over
  later than it arrives (a longer true latency), some later still (late frames, jitter) or after
  the next one (out of order), each with its true capture time, and can stamp them wrong by a
  constant (a clock offset). Every draw comes from a generator seeded by (seed, frame index).
- :class:`PushForce` is a force pulse on the environment along the contact normal.
- :class:`Occluder` is a plate registered as perception geometry that covers part of the box,
  as the camera sees it, for a time window.

Each exposes what it does as an output, so a run's log shows where the fault acted.
"""

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import (Box, FramePoseVector, GeometryFrame, GeometryInstance,
                              IllustrationProperties, PerceptionProperties, RenderLabel, Rgba)
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem

from active_damping.systems.parameters import (ParameterError, require_finite, require_non_negative,
                                require_positive)

# What MeasurementFaults did to the frame it hands over (its ``fault`` output).
NO_FAULT, DROPPED, OUTLIER, LATE, OUT_OF_ORDER = 0.0, 1.0, 2.0, 3.0, 4.0


def _rate(name, value):
    value = require_non_negative(name, value)
    if value > 1.0:
        raise ParameterError(name, f"must be a fraction in [0, 1], got {value:g}")
    return value


def _window(name, window):
    window = [float(value) for value in (window or [])]
    if window and (len(window) != 2 or not window[0] < window[1]):
        raise ParameterError(name, f"must be [start, end] with start < end, or empty; got {window}")
    return window


# A frame in the link: [arrival time, capture time, position (3), covariance (9), valid, fault].
_ARRIVAL, _TIME, _POSITION, _COVARIANCE, _VALID, _FAULT = 0, 1, slice(2, 5), slice(5, 14), 14, 15
_WIDTH = 16
_NO_FRAME = np.concatenate([[-np.inf, np.nan], np.zeros(3), np.eye(3).ravel(), [0.0, NO_FAULT]])


class MeasurementFaults(LeafSystem):
    """The link from a position measurement to the observer, with the faults of a real one.

    .. pydrake_system::

        name: MeasurementFaults
        input_ports:
        - position_measurement
        - measurement_covariance
        - measurement_valid
        - measurement_time
        output_ports:
        - position_measurement
        - measurement_covariance
        - measurement_valid
        - measurement_time
        - fault

    A frame is new on the inputs when its ``measurement_time`` (its capture time) changes. Its
    index is ``round(capture time / period) + 1`` (the camera period at which an observer would
    read it with the paper's timing), and the draws of a generator seeded by (seed, index) decide
    its fate: lost with probability ``drop_rate``, and always when captured inside ``drop_window``
    ([start, end] s): handed over marked invalid (``fault`` 1); else displaced by
    ``outlier_magnitude`` (m) in a random direction with probability ``outlier_rate`` (``fault``
    2). Independently it is late with probability ``late_rate``: ``late_delay`` (s) later than
    the others (``fault`` 3), in order (the frames behind it wait); else out of order with
    probability ``out_of_order_rate``: one period and one ``step`` late, after the next frame
    (``fault`` 4). Every frame arrives ``latency`` (s) after the first ``step`` instant at which
    it is on the inputs, plus up to ``jitter`` (s, uniform, in order), plus its lateness; frames
    in order arrive at least one ``step`` apart. The outputs show the frame that arrived last
    (a frame on time with no latency at once, as it appears on the inputs), with its capture time
    plus ``timestamp_offset`` (s: a clock that is off by a constant; the physical timing is not).
    Two frames due in the same ``step`` are handed over one step apart, so none is lost.
    An observer that updates every ``step`` reads each frame at the first update at or after its
    arrival. Before any frame, the outputs say invalid, captured at NaN.
    """

    def __init__(self, period, step=0.004, seed=0, drop_rate=0.0, drop_window=(),
                 outlier_rate=0.0, outlier_magnitude=0.05, late_rate=0.0, late_delay=None,
                 out_of_order_rate=0.0, jitter=0.0, latency=0.0, timestamp_offset=0.0):
        super().__init__()
        self.period = require_positive("period", period)
        self.step = require_positive("step", step)
        self.seed = int(seed)
        self.drop_rate = _rate("frame_drop_rate", drop_rate)
        self.drop_window = _window("frame_drop_window", drop_window)
        self.outlier_rate = _rate("outlier_rate", outlier_rate)
        self.outlier_magnitude = require_non_negative("outlier_magnitude", outlier_magnitude)
        self.late_rate = _rate("late_frame_rate", late_rate)
        self.late_delay = require_positive(
            "late_frame_delay", self.period if late_delay is None else late_delay)
        self.out_of_order_rate = _rate("out_of_order_rate", out_of_order_rate)
        self.jitter = require_non_negative("latency_jitter", jitter)
        self.latency = require_non_negative("latency", latency)
        self.timestamp_offset = require_finite("timestamp_offset", timestamp_offset)
        # The most frames in the link at once: those of the longest lateness, and one.
        longest = self.latency + self.jitter + max(self.late_delay, self.period + self.step)
        self.capacity = int(math.ceil(longest / self.period)) + 2
        self._inputs = [self.DeclareVectorInputPort(name, size) for name, size in (
            ("position_measurement", 3), ("measurement_covariance", 9), ("measurement_valid", 1),
            ("measurement_time", 1))]
        # [capture time of the last frame taken from the inputs, arrival of the last in order],
        # the frame shown, and the frames on their way (arrival +inf: an empty slot).
        self._taken = self.DeclareDiscreteState(np.array([np.nan, -np.inf]))
        self._shown = self.DeclareDiscreteState(_NO_FRAME)
        empty = np.tile(_NO_FRAME, self.capacity)
        empty[_ARRIVAL::_WIDTH] = np.inf
        self._queue = self.DeclareDiscreteState(empty)
        self.DeclarePeriodicDiscreteUpdateEvent(self.step, 0.0, self._update)
        self._outputs = [
            self.DeclareVectorOutputPort(name, size, lambda context, output, part=part:
                                         output.SetFromVector(np.atleast_1d(
                                             self.frame(context)[part])))
            for name, size, part in (("position_measurement", 3, _POSITION),
                                     ("measurement_covariance", 9, _COVARIANCE),
                                     ("measurement_valid", 1, _VALID),
                                     ("measurement_time", 1, _TIME), ("fault", 1, _FAULT))]

    def get_fault_output_port(self):
        return self._outputs[4]

    def frame_index(self, capture_time):
        """The index of the frame captured at ``capture_time``."""
        return int(round(capture_time / self.period)) + 1

    def fate_of(self, index):
        """(fault, displacement, extra delay, in order) of frame ``index``: the same draws however
        often it is asked. ``fault`` is what shows on the ``fault`` output (a lost or displaced
        frame may also be late)."""
        rng = np.random.default_rng([self.seed, index])
        draws = rng.random(3)
        direction = rng.normal(size=3)
        order_draw, jitter_draw = rng.random(2)
        capture = (index - 1) * self.period
        in_window = bool(self.drop_window) and self.drop_window[0] <= capture < self.drop_window[1]
        fault, displacement = NO_FAULT, None
        if in_window or draws[0] < self.drop_rate:
            fault = DROPPED
        elif draws[1] < self.outlier_rate:
            fault = OUTLIER
            displacement = self.outlier_magnitude * direction / np.linalg.norm(direction)
        extra, in_order = self.latency + self.jitter * jitter_draw, True
        if draws[2] < self.late_rate:
            extra += self.late_delay
            fault = fault if fault != NO_FAULT else LATE
        elif order_draw < self.out_of_order_rate:
            extra, in_order = extra + self.period + self.step, False
            fault = fault if fault != NO_FAULT else OUT_OF_ORDER
        return fault, displacement, extra, in_order

    def _incoming(self, context):
        """The frame on the inputs as it will travel ([arrival, ...] row) and whether it arrives
        in order, or None when it was taken already (or there is none)."""
        position, covariance, valid, time = (port.Eval(context) for port in self._inputs)
        capture = float(time[0])
        taken, last_in_order = context.get_discrete_state(self._taken).get_value()
        if not capture == capture or capture == taken:
            return None
        fault, displacement, extra, in_order = self.fate_of(self.frame_index(capture))
        # It is taken at the first step instant at or after now.
        now = context.get_time()
        seen = math.ceil(now / self.step - 1e-9) * self.step
        arrival = seen + extra
        if in_order:
            arrival = max(arrival, last_in_order + self.step)
        # One frame an observer step: a frame due in the step of one on its way comes a step
        # later (the ports hold one frame; two due together would lose one).
        queue = context.get_discrete_state(self._queue).get_value().reshape(-1, _WIDTH)
        due = queue[np.isfinite(queue[:, _ARRIVAL]), _ARRIVAL]
        while due.size and np.any(np.abs(due - arrival) < 0.5 * self.step):
            arrival += self.step
        if fault == DROPPED:
            valid = np.zeros(1)
        elif displacement is not None:
            position = position + displacement
        row = np.concatenate([[arrival if extra > 0 or arrival > seen else now, capture],
                              position, covariance, valid, [fault]])
        return row, in_order

    def _arrived(self, context):
        """(the frame to show now, the incoming frame and whether it is in order, the queue)."""
        now = context.get_time()
        queue = context.get_discrete_state(self._queue).get_value().reshape(-1, _WIDTH)
        shown = context.get_discrete_state(self._shown).get_value()
        incoming = self._incoming(context)
        latest = shown
        due = queue[queue[:, _ARRIVAL] <= now + 1e-9]
        if due.shape[0]:
            latest = due[np.argmax(due[:, _ARRIVAL])]
        if incoming is not None and incoming[0][_ARRIVAL] <= now + 1e-9:
            if incoming[0][_ARRIVAL] >= latest[_ARRIVAL]:
                latest = incoming[0]
        return latest, incoming, queue

    def frame(self, context):
        """The row of the frame shown now, its capture time offset by ``timestamp_offset``."""
        row = self._arrived(context)[0].copy()
        row[_TIME] += self.timestamp_offset
        return row

    def _update(self, context, discrete_state):
        now = context.get_time()
        shown, incoming, queue = self._arrived(context)
        queue = queue[(queue[:, _ARRIVAL] > now + 1e-9) & np.isfinite(queue[:, _ARRIVAL])]
        taken = context.get_discrete_state(self._taken).get_value().copy()
        if incoming is not None:
            row, in_order = incoming
            taken[0] = row[_TIME]
            if in_order:
                taken[1] = row[_ARRIVAL]
            if row[_ARRIVAL] > now + 1e-9:
                queue = np.vstack([queue, row[None, :]])
        if queue.shape[0] > self.capacity:
            raise RuntimeError(f"MeasurementFaults: more than {self.capacity} frames in the link "
                               f"at t = {now:.4f} s")
        padded = np.tile(_NO_FRAME, (self.capacity, 1))
        padded[:, _ARRIVAL] = np.inf
        padded[:queue.shape[0]] = queue
        discrete_state.get_mutable_vector(self._queue).SetFromVector(padded.ravel())
        discrete_state.get_mutable_vector(self._shown).SetFromVector(shown)
        discrete_state.get_mutable_vector(self._taken).SetFromVector(taken)


def _switch_events(system, start, duration, state_index):
    """Discrete updates that set ``state_index`` to 1 at ``start`` and back to 0 at
    ``start + duration`` (events at those instants, so integration steps end there)."""
    def update(context, discrete_state):
        on = abs(context.get_time() - start) < 1e-9
        discrete_state.get_mutable_vector(state_index).SetAtIndex(0, 1.0 if on else 0.0)
    system.DeclarePeriodicDiscreteUpdateEvent(duration, start, update)


class PushForce(LeafSystem):
    """A force pulse ``force`` (N, along the contact normal: positive pushes the environment the
    way the tool does) from ``start`` for ``duration`` seconds; 0 otherwise.

    .. pydrake_system::

        name: PushForce
        output_ports:
        - force
    """

    def __init__(self, force, start, duration):
        super().__init__()
        self.force = float(force)
        self.start = require_non_negative("push_time", start)
        self.duration = require_positive("push_duration", duration)
        self._on = self.DeclareDiscreteState(1)
        _switch_events(self, self.start, self.duration, self._on)
        self._output = self.DeclareVectorOutputPort(
            "force", 1, lambda context, output: output.SetAtIndex(
                0, self.force * context.get_discrete_state(self._on).GetAtIndex(0)),
            prerequisites_of_calc={self.xd_ticket()})

    def get_force_output_port(self):
        return self._output


class Occluder(LeafSystem):
    """A plate between the camera and the workpiece that covers part of the box for a window.

    .. pydrake_system::

        name: Occluder
        output_ports:
        - geometry_pose
        - occluded

    The plate is perception (and illustration) geometry of ``size`` (m, its sides, thin along
    the viewing direction), placed at ``position`` (world) with orientation ``R_WO`` from ``start``
    for ``duration`` seconds, and far below the scene otherwise. ``occluded`` is 1 while it covers.
    Connect ``geometry_pose`` to the SceneGraph's source pose port (``source_id()``); register the
    occluder before the camera is made.
    """

    _AWAY = np.array([0.0, 0.0, -100.0])

    def __init__(self, scene_graph, position, R_WO, size, start, duration, name="occluder"):
        super().__init__()
        self._position = np.asarray(position, dtype=float)
        self._R_WO = R_WO
        self.start = require_non_negative("occlusion_window", start)
        self.duration = require_positive("occlusion_window", duration)
        self._source_id = scene_graph.RegisterSource(name)
        self._frame_id = scene_graph.RegisterFrame(self._source_id, GeometryFrame(name))
        plate = GeometryInstance(RigidTransform(), Box(*size), name)
        perception = PerceptionProperties()
        perception.AddProperty("phong", "diffuse", Rgba(0.25, 0.27, 0.3, 1.0))
        perception.AddProperty("label", "id", RenderLabel(2))
        plate.set_perception_properties(perception)
        illustration = IllustrationProperties()
        illustration.AddProperty("phong", "diffuse", Rgba(0.25, 0.27, 0.3, 0.6))
        plate.set_illustration_properties(illustration)
        scene_graph.RegisterGeometry(self._source_id, self._frame_id, plate)
        self._on = self.DeclareDiscreteState(1)
        _switch_events(self, self.start, self.duration, self._on)
        state = {self.xd_ticket()}
        self._pose = self.DeclareAbstractOutputPort(
            "geometry_pose", lambda: AbstractValue.Make(FramePoseVector()), self._calc_pose,
            prerequisites_of_calc=state)
        self._occluded = self.DeclareVectorOutputPort(
            "occluded", 1, lambda context, output: output.SetAtIndex(
                0, context.get_discrete_state(self._on).GetAtIndex(0)),
            prerequisites_of_calc=state)

    def source_id(self):
        return self._source_id

    def get_geometry_pose_output_port(self):
        return self._pose

    def get_occluded_output_port(self):
        return self._occluded

    def _calc_pose(self, context, output):
        on = context.get_discrete_state(self._on).GetAtIndex(0) > 0.5
        poses = output.get_mutable_value()
        poses.clear()
        poses.set_value(self._frame_id, RigidTransform(
            self._R_WO, self._position if on else self._AWAY))
