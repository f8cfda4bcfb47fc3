"""Vision: the LeafSystem that runs the box edge tracker on camera frames, and the vision names.

``EdgeTrackerSystem`` is defined here. The other vision names are defined in
their own modules and importable from this one as well:

- ``active_damping.systems.sensing.vision.edge_tracker``: ``BoxEdgeTracker``, the Drummond-Cipolla edge
  tracker of the workpiece box (Section IV-A, Eq. (54)), and ``TrackResult``;
  its geometry is in ``active_damping.systems.sensing.vision.box_model``, its numerics in
  ``active_damping.systems.sensing.vision.edge_search``;
- ``active_damping.systems.sensing.image_noise``: ``GaussianImageNoise`` and the LeafSystem ``ImageNoise``;
- ``active_damping.systems.sensing.vision.drawing``: ``draw_tracking``.
"""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageRgba8U

from active_damping.systems.sensing.vision.edge_tracker import BoxEdgeTracker, TrackResult
from active_damping.systems.sensing.image_noise import GaussianImageNoise, ImageNoise
from active_damping.systems.sensing.vision.drawing import draw_tracking

__all__ = ["BoxEdgeTracker", "EdgeTrackerSystem", "GaussianImageNoise", "ImageNoise",
           "TrackResult", "draw_tracking"]


# What the outputs show before the first tracking: an invalid measurement.
_NO_RESULT = np.concatenate([np.zeros(3), np.eye(3).reshape(-1), [0.0, 0.0]])


class EdgeTrackerSystem(LeafSystem):
    """Runs a BoxEdgeTracker on the camera frame once per capture and holds the result.

    Timing contract: a periodic discrete update at ``offset + k * period``
    reads the ``color_image`` input and the ``predicted_position`` input,
    tracks, and stores the result; the outputs show the stored result until
    the next update. With a camera that captures at ``k * period`` and holds
    the frame until the next capture, and ``0 < offset < period``, the frame
    tracked at t_{k-1} + offset is the one captured at t_{k-1}, and a consumer
    that samples the outputs at t_k = k * period (before or at the same
    instant as the next update) reads the tracking of the frame captured at
    t_{k-1}: a measurement of the box position at t_k - period. Before the
    first update the outputs say "invalid".
    Connect ``predicted_position`` to the best available estimate of the box
    centre at the capture time. With the paper's observer that is its
    ``capture_position_prediction`` for a tracker in the last observer step
    of the period (``offset`` 0.038 s with 4 ms steps: the paper scenario,
    which leaves the background camera the time to render), or its
    ``workpiece_position`` for one in the first step (e.g. 0.002 s: the
    prediction for the end of the step that starts at the capture); see
    ``active_damping.diagrams.builder.tracking_prior``.

    The covariance is Eq. (54) (m^2, row-major 3x3). On an invalid frame the
    stored position is the tracker's last iterate (or the prediction) and the
    covariance is the identity; consumers must check ``measurement_valid``.
    ``measurement_time`` is the capture time of the frame tracked (the
    camera's stamp: the update time less ``offset - capture_offset``), NaN
    before the first update.

    ``stamped=True`` adds the input ``image_time``, the capture time of the frame shown (a
    recorded frame's own stamp, :class:`active_damping.systems.recording.StampedPlayer`):
    ``measurement_time`` is then that stamp, not the update time less ``offset``.

    ``deferred=True`` keeps the contract's values but moves the work: the
    update at ``offset + k * period`` stores only the prediction, and the frame
    then shown is tracked when an output is first evaluated, at the latest by a
    publish event at the next capture, ``capture_offset + (k + 1) * period``
    (publish events run before that instant's discrete updates, so the camera
    still shows the frame). With a camera that renders in the background and
    starts each frame's render in that same publish phase, the tracking of one
    frame then runs while the next one renders.

    .. pydrake_system::

        name: EdgeTrackerSystem
        input_ports:
        - color_image
        - predicted_position
        - image_time (with stamped=True)
        output_ports:
        - position_measurement
        - measurement_covariance
        - measurement_valid
        - measurement_time
        - num_edges
    """

    def __init__(self, tracker, period=0.04, offset=0.002, deferred=False, capture_offset=0.0,
                 stamped=False):
        super().__init__()
        if not isinstance(tracker, BoxEdgeTracker):
            raise ValueError("tracker must be a BoxEdgeTracker")
        if not (np.isfinite(period) and period > 0.0):
            raise ValueError("period must be positive")
        if not (np.isfinite(offset) and offset >= 0.0):
            raise ValueError("offset must be >= 0")
        if not (np.isfinite(capture_offset) and 0.0 <= capture_offset <= offset):
            raise ValueError("capture_offset must be in [0, offset]")
        self._tracker = tracker
        self._deferred = bool(deferred)
        self._capture_lag = float(offset) - float(capture_offset)
        # The capture time of the frame tracked (a state group of its own: read every step).
        self._time_index = self.DeclareDiscreteState(np.array([np.nan]))
        self._image_port = self.DeclareAbstractInputPort(
            "color_image", AbstractValue.Make(ImageRgba8U()))
        self._prediction_port = self.DeclareVectorInputPort("predicted_position", 3)
        # Recorded frames carry their own stamps (a cell's camera is not on our clock).
        self._image_time_port = (self.DeclareVectorInputPort("image_time", 1) if stamped
                                 else None)
        if self._deferred:
            # State: the prediction (3), the update time, 1 once an update has run.
            self._state_index = self.DeclareDiscreteState(np.zeros(5))
            self.DeclarePeriodicDiscreteUpdateEvent(period, offset, self._store_prediction)
            self.DeclarePeriodicPublishEvent(period, capture_offset, self._track_by_deadline)
            self._deferred_result = (None, None)
            result = self._deferred_track
        else:
            # State: position (3), covariance (9), valid (1), num_edges (1).
            self._state_index = self.DeclareDiscreteState(_NO_RESULT)
            self.DeclarePeriodicDiscreteUpdateEvent(period, offset, self._update)
            result = self._state
        state = {self.xd_ticket()}
        self._position_port = self.DeclareVectorOutputPort(
            "position_measurement", 3,
            lambda context, out: out.SetFromVector(result(context)[0:3]),
            prerequisites_of_calc=state)
        self._covariance_port = self.DeclareVectorOutputPort(
            "measurement_covariance", 9,
            lambda context, out: out.SetFromVector(result(context)[3:12]),
            prerequisites_of_calc=state)
        self._valid_port = self.DeclareVectorOutputPort(
            "measurement_valid", 1,
            lambda context, out: out.SetFromVector(result(context)[12:13]),
            prerequisites_of_calc=state)
        self._num_edges_port = self.DeclareVectorOutputPort(
            "num_edges", 1,
            lambda context, out: out.SetFromVector(result(context)[13:14]),
            prerequisites_of_calc=state)
        self._time_port = self.DeclareStateOutputPort("measurement_time", self._time_index)

    def tracker(self):
        return self._tracker

    def _state(self, context):
        return context.get_discrete_state(self._state_index).get_value()

    def _track(self, image, prediction):
        """[position (3), covariance (9), valid, num_edges] of ``image`` tracked from
        ``prediction``."""
        if image.width() != self._tracker.width or image.height() != self._tracker.height:
            result = TrackResult(position=np.array(prediction), covariance=np.eye(3),
                                 valid=False, num_edges=0, reason="no frame")
        else:
            result = self._tracker.track(image.data, prediction)
        return np.concatenate([
            result.position, np.asarray(result.covariance).reshape(-1),
            [1.0 if result.valid else 0.0, float(result.num_edges)]])

    def _stamp(self, context, discrete_state):
        stamp = (context.get_time() - self._capture_lag if self._image_time_port is None
                 else self._image_time_port.Eval(context)[0])
        discrete_state.get_mutable_vector(self._time_index).SetAtIndex(0, stamp)

    def _update(self, context, discrete_state):
        discrete_state.get_mutable_vector(self._state_index).SetFromVector(self._track(
            self._image_port.Eval(context), self._prediction_port.Eval(context)))
        self._stamp(context, discrete_state)

    def _store_prediction(self, context, discrete_state):
        discrete_state.get_mutable_vector(self._state_index).SetFromVector(np.concatenate([
            self._prediction_port.Eval(context), [context.get_time(), 1.0]]))
        self._stamp(context, discrete_state)

    def _deferred_track(self, context):
        # The stored update (prediction and time) is the key: the frame is tracked once, while
        # the camera still shows the frame of that update (see the class docstring).
        state = self._state(context)
        key = state.tobytes()
        cached_key, cached = self._deferred_result
        if key != cached_key:
            cached = (self._track(self._image_port.Eval(context), state[:3]) if state[4] > 0.5
                      else _NO_RESULT)
            self._deferred_result = (key, cached)
        return cached

    def _track_by_deadline(self, context):
        self._deferred_track(context)

    def get_color_image_input_port(self):
        return self._image_port

    def get_predicted_position_input_port(self):
        return self._prediction_port

    def get_position_measurement_output_port(self):
        return self._position_port

    def get_measurement_covariance_output_port(self):
        return self._covariance_port

    def get_measurement_valid_output_port(self):
        return self._valid_port

    def get_measurement_time_output_port(self):
        return self._time_port

    def get_num_edges_output_port(self):
        return self._num_edges_port
