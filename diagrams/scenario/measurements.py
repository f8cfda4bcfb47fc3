"""Position-measurement variants of a scenario (``sensing.measurement``), by ``type``: how the
observer sees the workpiece centre. ``rendered`` renders camera frames of the scene and tracks the
box's edges in them (Section IV-A); ``synthetic`` samples the true position with Gaussian noise,
without rendering.

Both give the observer the same four ports (``position_measurement``, ``measurement_covariance``,
``measurement_valid`` and ``measurement_time``, the capture time). Each has a latency of its own
(:meth:`PositionMeasurementConfig.own_latency`): what the true latency
(``faults.camera_delay``, or the modelled ``sensing.observer.measurement_delay``) asks beyond it, the
link to the observer adds (:func:`active_damping.diagrams.scenario.timing.frame_timing`). To add one: a config dataclass derived from
:class:`PositionMeasurementConfig`, named by a ``type_name`` and listed in the field's ``typing.Union`` in :mod:`active_damping.diagrams.scenario.schema`.
"""

import typing
from dataclasses import dataclass, field
from functools import partial

import numpy as np

from active_damping.diagrams.scenario.camera import CameraConfig, add_camera, make_tracker
from active_damping.diagrams.scenario.seeds import stream_seed
from active_damping.diagrams.scenario.parts import MeasurementParts
from active_damping.diagrams.scenario.timing import frame_timing, tracking_step
from active_damping.systems.parameters import (ParameterError, require_finite, require_length,
                                               require_positive)
from active_damping.systems.sensing.position_sensor import (NoisePhase, add_position_sensor,
                                                            noise_factor)
from active_damping.systems.sensing.vision.tracker_system import EdgeTrackerSystem

PORT_NAMES = ("position_measurement", "measurement_covariance", "measurement_valid",
              "measurement_time")


@dataclass
class PositionMeasurementConfig:
    """A measurement of the workpiece centre for the observer."""

    # What one of these is called in messages; each variant's ``type_name`` is its ``type``.
    variant_kind = "position measurement"

    # Whether it renders the scene (the diagram then has a SceneGraph with the workpiece in it).
    renders = False

    def validate(self):
        return self

    def own_latency(self, sensing, latency) -> float:
        """The capture-to-observer latency this measurement gives by itself (s), for a true
        ``latency`` (s) and the ``sensing`` block it is part of: the shortest true latency it
        can stand for."""
        raise NotImplementedError


def tracking_prior(scenario, observer):
    """The observer output the edge tracker starts from. The scenario puts the tracker inside the
    first or the last observer step of a camera period (``tracking_offset`` in
    (0, prediction_period) or (measurement_period - prediction_period, measurement_period)). In
    the last step it reads ``capture_position_prediction``, the observer's estimate of the box
    centre at exactly the capture instant; in the first, ``workpiece_position``, the prediction
    for the end of the step that starts at the capture (one step after it)."""
    if tracking_step(scenario.sensing) == "last":
        return observer.GetOutputPort("capture_position_prediction")
    return observer.GetOutputPort("workpiece_position")


@dataclass
class RenderedMeasurementConfig(PositionMeasurementConfig):
    """The camera (``camera``) renders the scene every period; the edge tracker
    (:class:`active_damping.systems.sensing.vision.tracker_system.BoxEdgeTracker`) runs ``tracking_offset`` seconds after each capture,
    from the observer's prediction of the box at the capture."""

    type_name = "rendered"

    renders = True
    camera: CameraConfig = field(default_factory=CameraConfig)
    # The tracker runs this long after each capture (s), inside the first or the last observer
    # step of the camera period (see tracking_prior). Late, the background camera renders while
    # the simulation runs on.
    tracking_offset: float = 0.038

    def own_latency(self, sensing, latency):
        # The observer reads the tracker's result at its first update after the tracking: the
        # next capture instant for a tracker in the last step, one step after it in the first.
        if tracking_step(sensing) == "last":
            return sensing.measurement_period
        return sensing.observer.prediction_period

    def validate(self):
        try:
            self.camera.validate()
        except ParameterError as error:
            raise error.within("camera") from None
        if self.camera.offset != 0.0:
            raise ParameterError("camera.offset", (
                f"must be 0 (the tracker and the observer assume captures at multiples of the "
                f"period), got {self.camera.offset}"))
        require_positive("tracking_offset", self.tracking_offset)
        return self

    def add_to(self, builder, scenario, signals, observer, scene_graph):
        period = scenario.sensing.measurement_period
        faults = scenario.faults
        camera_config = self.camera
        camera = add_camera(builder, scene_graph, camera_config,
                            seed=stream_seed(scenario.seed, "image_noise"))
        tracker_pose = faults.tracker_camera_pose(camera_config.X_WC())
        # Behind the background camera the tracking is deferred to the next capture's publish
        # phase, where it runs while the worker renders that capture (the same measurements).
        tracker = builder.AddNamedSystem("edge_tracker", EdgeTrackerSystem(
            make_tracker(camera_config, box_size=scenario.environment.box_size, X_WC=tracker_pose),
            period=period, offset=self.tracking_offset,
            deferred=camera_config.rendering == "background", capture_offset=0.0))
        builder.Connect(camera.get_color_image_output_port(),
                        tracker.GetInputPort("color_image"))
        builder.Connect(tracking_prior(scenario, observer),
                        tracker.GetInputPort("predicted_position"))
        return MeasurementParts(dict(zip(PORT_NAMES, map(tracker.GetOutputPort, PORT_NAMES))),
                                camera, tracker)


def _validate_noise(config):
    """The checks of a noise's ``noise_std``, ``noise_correlation`` and ``axis_correlation``
    (a synthetic measurement's, or its phase in contact)."""
    for index, value in enumerate(require_length("noise_std", config.noise_std, 3)):
        require_positive(f"noise_std[{index}]", value)
    require_finite("noise_correlation", config.noise_correlation)
    if not 0.0 <= config.noise_correlation < 1.0:
        raise ParameterError("noise_correlation",
                             f"must be in [0, 1), got {config.noise_correlation:g}")
    for index, value in enumerate(require_length("axis_correlation", config.axis_correlation, 3)):
        require_finite(f"axis_correlation[{index}]", value)
    noise_factor(config.noise_std, config.axis_correlation)


@dataclass
class NoisePhaseConfig:
    """The noise of the frames captured in contact (``sensing.measurement.in_contact``): per-axis
    standard deviations ``noise_std`` (world frame, m), the frame-to-frame
    ``noise_correlation`` (0 to below 1), the ``axis_correlation`` [r_xy, r_xz, r_yz] and a
    ``mean`` (world frame, m): a tracker's error with the tool in view, larger, slower and with
    a bias, where before contact it is white."""

    noise_std: list[float] = field(default_factory=partial(list, (0.0001, 0.0001, 0.0001)))
    noise_correlation: float = 0.0
    axis_correlation: list[float] = field(default_factory=partial(list, (0.0, 0.0, 0.0)))
    mean: list[float] = field(default_factory=partial(list, (0.0, 0.0, 0.0)))

    def validate(self):
        _validate_noise(self)
        for index, value in enumerate(require_length("mean", self.mean, 3)):
            require_finite(f"mean[{index}]", value)
        return self

    def phase(self) -> NoisePhase:
        return NoisePhase(self.noise_std, self.noise_correlation, self.axis_correlation,
                          self.mean)


@dataclass
class SyntheticMeasurementConfig(PositionMeasurementConfig):
    """The true workpiece centre sampled every period with Gaussian noise of per-axis standard
    deviations ``noise_std`` (world frame, m): no rendering. ``noise_correlation`` (0 to below 1)
    is the correlation of one frame's noise with the next's (a first-order autoregression of the
    same standard deviation; 0: white), as a tracker's error has. ``axis_correlation``
    [r_xy, r_xz, r_yz] correlates the three axes' noise (the sensor then reports the full
    covariance), as a tracker's pose error along its line of sight does. ``replay`` names a .npz
    file (``frames``: frame indices k, the captures at k periods; ``errors``: their world-frame
    errors, m, one row each) whose errors the sensor adds instead of drawing noise: a tracker's
    recorded errors, replayed (the reported covariance still from ``noise_std`` and
    ``axis_correlation``). ``in_contact`` (a :class:`NoisePhaseConfig`) gives the frames
    captured while the box is in contact a noise of their own; None: the same noise throughout."""

    type_name = "synthetic"

    noise_std: list[float] = field(default_factory=partial(list, (0.0005, 0.0005, 0.0002)))
    noise_correlation: float = 0.0
    axis_correlation: list[float] = field(default_factory=partial(list, (0.0, 0.0, 0.0)))
    replay: typing.Optional[str] = None
    in_contact: typing.Optional[NoisePhaseConfig] = None

    def validate(self):
        _validate_noise(self)
        if self.in_contact is not None:
            try:
                self.in_contact.validate()
            except ParameterError as error:
                raise error.within("in_contact") from None
            if self.replay is not None:
                raise ParameterError("in_contact", "a replayed error is the recorded one: give "
                                     "in_contact or replay, not both")
        if self.replay is not None:
            self.frame_errors()
        return self

    def frame_errors(self):
        """{frame index: world-frame error (m)} of the ``replay`` file; None without one."""
        if self.replay is None:
            return None
        try:
            data = np.load(self.replay, allow_pickle=False)
        except (OSError, ValueError, EOFError) as error:
            # A garbage file reads as a pickle numpy will not load: say what it is not.
            reason = ("not a numpy .npz archive" if "pickle" in str(error) else
                      str(error).splitlines()[0])
            raise ParameterError("replay", f"cannot read {self.replay!r} as a .npz with "
                                 f"'frames' and 'errors': {reason}") from None
        if not isinstance(data, np.lib.npyio.NpzFile):
            raise ParameterError("replay", (
                f"{self.replay!r} is a single array (.npy); give a .npz with 'frames' and "
                f"'errors'"))
        try:
            with data:
                frames, errors = np.asarray(data["frames"]), np.asarray(data["errors"], float)
        except (OSError, ValueError, KeyError) as error:
            raise ParameterError("replay", (
                f"cannot read {self.replay!r} as a .npz with 'frames' and 'errors': "
                f"{error}".splitlines()[0])) from None
        if frames.ndim != 1 or errors.shape != (frames.size, 3) or not np.all(np.isfinite(errors)):
            raise ParameterError("replay", (
                f"{self.replay!r}: 'errors' must be finite, one row of 3 per frame of 'frames', "
                f"got {errors.shape} for {frames.shape}"))
        return dict(zip(frames.astype(int).tolist(), errors))

    def own_latency(self, sensing, latency):
        # The sensor shows each sample after any latency up to a period; the link adds the rest.
        return min(latency, sensing.measurement_period)

    def add_to(self, builder, scenario, signals, observer, scene_graph):
        sensor = add_position_sensor(
            builder, scenario.environment.nominal_position, scenario.contact_normal,
            period=scenario.sensing.measurement_period, noise_std=self.noise_std,
            noise_correlation=self.noise_correlation, axis_correlation=self.axis_correlation,
            frame_errors=self.frame_errors(),
            in_contact=None if self.in_contact is None else self.in_contact.phase(),
            seed=stream_seed(scenario.seed, "position_sensor"),
            latency=frame_timing(scenario).own_latency, step=scenario.sensing.observer.prediction_period)
        sensor.connect(builder, signals.environment_state, "environment_state")
        if self.in_contact is not None:
            sensor.connect(builder, signals.contact_force, "contact_force")
        if signals.box_position is not None:
            sensor.connect(builder, signals.box_position, "box_position")
        return MeasurementParts(sensor.outputs)
