"""Faults of a real cell, as systems to put in a diagram: lost, wrong and late camera frames, a push
on the workpiece, an occluder in front of it.

- :class:`MeasurementFaults` sits between a position measurement (camera and tracker, or the
  synthetic sensor) and the observer: it drops frames (at random and in a window), displaces some
  (tracker outliers) and hands some over one camera period late (the observer then fuses the older
  frame as the one it expects). Every draw comes from a generator seeded by (seed, frame index).
- :class:`PushForce` is a force pulse on the environment along the contact normal.
- :class:`Occluder` is a plate registered as perception geometry that covers part of the box,
  as the camera sees it, for a time window.

Each exposes what it does as an output, so a run's log shows where the fault acted.
"""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import (Box, FramePoseVector, GeometryFrame, GeometryInstance,
                              IllustrationProperties, PerceptionProperties, RenderLabel, Rgba)
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, LeafSystem

from systems.parameters import ParameterError, require_non_negative, require_positive

# What MeasurementFaults did to the frame it hands over (its ``fault`` output).
NO_FAULT, DROPPED, OUTLIER, LATE = 0.0, 1.0, 2.0, 3.0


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


class MeasurementFaults(LeafSystem):
    """Passes a position measurement on, with frames lost, displaced or late.

    .. pydrake_system::

        name: MeasurementFaults
        input_ports:
        - position_measurement
        - measurement_covariance
        - measurement_valid
        output_ports:
        - position_measurement
        - measurement_covariance
        - measurement_valid
        - fault

    The frame an observer reads at t_k = k * period is frame k. With probability ``drop_rate``,
    and always inside ``drop_window`` ([start, end] s), it is marked invalid (``fault`` 1); else
    with probability ``outlier_rate`` its position is moved by ``outlier_magnitude`` (m) in a
    random direction (``fault`` 2); else with probability ``late_rate`` the previous frame is handed
    over instead (``fault`` 3). Between instants the outputs show what frame k+1 will be.
    """

    def __init__(self, period, seed=0, drop_rate=0.0, drop_window=(), outlier_rate=0.0,
                 outlier_magnitude=0.05, late_rate=0.0):
        super().__init__()
        self.period = require_positive("period", period)
        self.seed = int(seed)
        self.drop_rate = _rate("frame_drop_rate", drop_rate)
        self.drop_window = _window("frame_drop_window", drop_window)
        self.outlier_rate = _rate("outlier_rate", outlier_rate)
        self.outlier_magnitude = require_non_negative("outlier_magnitude", outlier_magnitude)
        self.late_rate = _rate("late_frame_rate", late_rate)
        self._inputs = [self.DeclareVectorInputPort(name, size) for name, size in (
            ("position_measurement", 3), ("measurement_covariance", 9), ("measurement_valid", 1))]
        # The frame handed over at the last instant: position (3), covariance (9), valid (1).
        self._previous = self.DeclareDiscreteState(np.concatenate([np.zeros(3), np.eye(3).ravel(),
                                                                   [0.0]]))
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._store)
        self._outputs = [
            self.DeclareVectorOutputPort(name, size, lambda context, output, i=i: output.SetFromVector(
                self.frame(context)[i]))
            for i, (name, size) in enumerate((("position_measurement", 3),
                                              ("measurement_covariance", 9),
                                              ("measurement_valid", 1), ("fault", 1)))]

    def get_fault_output_port(self):
        return self._outputs[3]

    def frame_index(self, time):
        """The frame an observer reads at or after ``time``."""
        return int(np.ceil(time / self.period - 1e-9))

    def fault_of(self, index):
        """(fault, displacement) of frame ``index``: the same draws however often it is asked."""
        rng = np.random.default_rng([self.seed, index])
        draws = rng.random(3)
        direction = rng.normal(size=3)
        time = index * self.period
        in_window = bool(self.drop_window) and self.drop_window[0] <= time < self.drop_window[1]
        if in_window or draws[0] < self.drop_rate:
            return DROPPED, None
        if draws[1] < self.outlier_rate:
            return OUTLIER, self.outlier_magnitude * direction / np.linalg.norm(direction)
        if draws[2] < self.late_rate:
            return LATE, None
        return NO_FAULT, None

    def frame(self, context):
        position, covariance, valid = (port.Eval(context) for port in self._inputs)
        index = self.frame_index(context.get_time())
        fault, displacement = self.fault_of(index)
        if fault == LATE:
            previous = context.get_discrete_state(self._previous).get_value()
            position, covariance, valid = previous[:3], previous[3:12], previous[12:]
        elif fault == DROPPED:
            valid = np.zeros(1)
        elif fault == OUTLIER:
            position = position + displacement
        return np.array(position), np.array(covariance), np.array(valid), np.array([fault])

    def _store(self, context, discrete_state):
        position, covariance, valid, _ = self.frame(context)
        discrete_state.get_mutable_vector(self._previous).SetFromVector(
            np.concatenate([position, covariance, valid]))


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
