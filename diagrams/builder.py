"""The builder: one for every contact-transition scenario.

``build_diagram(scenario)`` wires the systems into a Diagram and returns it with handles to the
parts that simulation needs (:func:`active_damping.diagrams.running.simulation.simulate` runs
it). The parts that come in kinds (contact model, tool, controller, position
measurement) add their own systems (see their config classes); this module wires what every
scenario has: the environment, the contact, the force sensor, the observer, the scene.

The Diagram exports named outputs (``environment_state``, ``tool_state``, ``contact_force``,
``measured_force``, ``estimated_environment_state``, and ``desired_force`` / ``controller_phase``
where the controller has them); logging and the run monitor read those.
"""

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams, SceneGraph
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import Adder, ConstantVectorSource, LogVectorOutput, Multiplexer

from active_damping.diagrams.recorders import add_bag_recorders
from active_damping.diagrams.scenario.controllers import controller_errors
from active_damping.diagrams.scenario.measurements import tracking_prior
from active_damping.diagrams.scenario.faults import FaultsConfig
from active_damping.diagrams.scenario.environments import PlantParts
from active_damping.diagrams.scenario.schema import Scenario, SensingConfig
from active_damping.diagrams.scenario.timing import frame_timing
from active_damping.diagrams.scenario.seeds import stream_seed
from active_damping.diagrams.scenario.parts import ControllerParts, MeasurementParts, Signals, ToolParts
from active_damping.systems.sensing.faults import MeasurementFaults, Occluder, PushForce
from active_damping.systems.parts import Ports
from active_damping.systems.sensing.force_sensor import ForceTare, add_force_sensor
from active_damping.systems.estimation.observer import MultiRateKalmanObserver
from active_damping.systems.parameters import errors_within
from active_damping.systems.control.supervisor import SupervisorParameters, add_safety_supervisor
from active_damping.systems.sensing.vision.tracker_system import draw_tracking
from active_damping.systems.visualization import ContactForceArrow, ToolMarker
from active_damping.systems.plant.workpiece import WorkpieceGeometry

__all__ = ["ContactTransitionDiagram", "build_diagram", "tracking_prior", "vision_frame"]

# Meshcat frames every 16 ms: a multiple of the 2 and 4 ms sample periods, so visualising a run adds
# no integration step boundaries and does not change its numbers.
VISUALIZATION_PERIOD = 0.016


@dataclass
class ContactTransitionDiagram:
    """A built scenario: the Diagram and the parts that simulation needs to reach."""

    scenario: Scenario
    diagram: Diagram
    # What the environment config added: the environment, the contact law, the multibody plant
    # where there is one.
    plant: PlantParts
    tool: ToolParts
    controller: ControllerParts
    # One log of every signal (one publish event per sample instead of one per signal): the
    # VectorLogSink and each signal's rows in it.
    logger: object = None
    log_rows: dict = field(default_factory=dict)
    observer: object = None
    visualizer: object = None
    measurement: MeasurementParts = field(default_factory=MeasurementParts)
    supervisor: object = None
    # The recorders of a run's bag (build_diagram's ``bag``): attach_recording gives them a sink.
    recorders: list = field(default_factory=list)

    def tool_joint_names(self):
        """The names of the arm's joint positions, in the order of its ``joint_state`` output
        ([] for a tool without joints, or where they cannot be told)."""
        handles, port = self.tool.handles, self.tool.joint_state
        plant = getattr(handles, "plant", None)
        instance = getattr(handles, "model_instance", getattr(handles, "instance", None))
        if port is None or plant is None:
            return []
        for names in ((plant.GetPositionNames(instance, add_model_instance_prefix=False,
                                              always_add_suffix=False)
                       if instance is not None else []),
                      plant.GetPositionNames(add_model_instance_prefix=False,
                                             always_add_suffix=False)):
            if 2 * len(names) == port.size():
                return list(names)
        return []

    def attach_recording(self, sink):
        """Sends what the diagram's recorders sample to ``sink`` (a
        :class:`active_damping.diagrams.running.bag_deferred.DeferredBag`; None: nowhere)."""
        for recorder in self.recorders:
            recorder.attach(sink)

    @property
    def environment(self) -> Ports:
        """The environment's ports (environment.outputs["state"], ...) and model."""
        return self.plant.environment

    @property
    def contact(self):
        """The contact law's ports (inputs environment_state and tool_state, output
        contact_force); None for Drake's contact (the multibody plant's own)."""
        return self.plant.contact

    @property
    def camera(self):
        return self.measurement.camera

    @property
    def tracker(self):
        return self.measurement.tracker

    def close(self):
        """Releases what the diagram holds outside its Context (the camera's renderer); a later
        run takes it again."""
        if self.camera is not None:
            self.camera.close()

    def set_initial_conditions(self, context):
        """Puts the scenario's initial environment and tool states into a diagram context."""
        s = self.scenario
        self.plant.set_environment_state(context, s.environment.initial_state)
        self.tool.set_initial_state(context, s.tool.initial_z3, s.tool.initial_z4)


def add_observer(builder, s: Scenario, measured_force, tool_state):
    """The observer of ``s.sensing.observer`` on the model's environment, reading the force
    sample (and, with the force as a measurement, the tool's state with it)."""
    o = s.sensing.observer
    m = s.model
    # The history the observer keeps (and copies at every step): what its reads need, the oldest
    # frame the pipeline can deliver (frame_timing) and the capture a tracker's prior reads, plus
    # a step (and the clock offset the observer may estimate: a frame is fused at its stamp less
    # it); the frames' acceptance is the same with the configured history, since none older
    # arrives.
    step = o.prediction_period
    oldest = max(frame_timing(s).oldest, o.measurement_delay)
    if o.estimate_clock_offset:
        oldest += o.clock_offset_limit
    needed = step * (math.ceil(oldest / step - 1e-9) + 1)
    if needed < o.history_length() - 1e-12:
        o = dataclasses.replace(o, history=needed)
    prior = np.asarray(s.environment.nominal_position) + np.asarray(o.initial_position_error)
    observer = builder.AddNamedSystem("observer", MultiRateKalmanObserver(
        m.mass, m.stiffness, m.damping_of_observer(), prior, contact_normal=s.contact_normal,
        measurement_period=s.sensing.measurement_period, parameters=o,
        contact_model=m.contact.build() if o.force_measurement else None,
        force_sensor_noise=s.sensing.force_noise,
        # A tared sensor reads the contact force once its tare is done, at the law's start.
        force_measurement_start=s.controller.start_time if s.sensing.force_tare.enabled
        else 0.0))
    builder.Connect(measured_force, observer.GetInputPort("measured_force"))
    if o.force_measurement:
        builder.Connect(tool_state, observer.GetInputPort("tool_state"))
    return observer


def _add_occluder(builder, s: Scenario, scene_graph):
    """A plate halfway between the camera and the box, covering about
    ``faults.occlusion_fraction`` of the box's width as the camera sees it, from its left."""
    faults = s.faults
    camera = s.sensing.measurement.camera
    X_WC = camera.X_WC()
    box = np.asarray(s.environment.nominal_position, dtype=float)
    right = X_WC.rotation().col(0)
    extent = 1.5 * s.environment.box_size          # the box's width in the image, at the box
    # Halfway to the camera a plate looks twice as large as it would at the box.
    width = 0.5 * faults.occlusion_fraction * extent
    centre = 0.5 * (box + X_WC.translation()) + right * (0.5 * width - 0.25 * extent)
    start, end = faults.occlusion_window
    occluder = builder.AddNamedSystem("occluder", Occluder(
        scene_graph, centre, X_WC.rotation(), (width, 0.5 * extent, 0.005), start, end - start))
    builder.Connect(occluder.GetOutputPort("geometry_pose"),
                    scene_graph.get_source_pose_port(occluder.source_id()))
    return occluder


@dataclass
class _Estimation:
    """What the estimation part added: the observer, the measurement and the frames the observer
    reads (by port name; with ``fault`` where the link adds faults)."""

    observer: object = None
    measurement: MeasurementParts = field(default_factory=MeasurementParts)
    measured: dict = field(default_factory=dict)


def build_diagram(scenario: Scenario, meshcat=None, bag=None) -> ContactTransitionDiagram:
    """Wires the scenario's systems into a Diagram; with ``meshcat``, also the visualisation;
    with ``bag`` ("full", or "no-images" without the camera frames), the recorders of a run's bag
    (:meth:`ContactTransitionDiagram.attach_recording`). Each part is one function below, given
    its own config blocks and the ports it connects to."""
    s = scenario
    builder = DiagramBuilder()
    with errors_within("environment"):
        plant = s.environment.add_to(builder, s.contact, s.contact_normal,
                                     pushed=bool(s.faults.push_force), tool=s.tool,
                                     torque_limits=s.faults.torque_limits)
    with errors_within("tool"):
        tool = plant.tool or s.tool.add_to(builder, s, plant.scene_graph)
    _connect_plant(builder, plant, tool, s.faults)
    # The force sensor (what the 4 ms observer and controller read at their instants,
    # force_sample, is the sample taken then) and its tare where enabled.
    raw_force, raw_sample = add_force_sensor(
        builder, plant.sensed_force, s.sensing.force_period, s.sensing.force_noise,
        seed=stream_seed(s.seed, "force_sensor"), bias=s.faults.force_bias,
        drift=s.faults.force_drift, scale_error=s.faults.force_scale_error)
    measured_force, force_sample, tare = add_force_tare(builder, s.sensing, s.controller,
                                                        raw_force, raw_sample)
    force_parts = {"raw": raw_force, "raw_sample": raw_sample, "tare": tare}
    scene_graph, visualizer, occluder = _add_scene_parts(builder, s, tool, plant, meshcat)
    signals = Signals(plant.environment_state, tool.tool_state, plant.contact_force,
                      measured_force, force_sample,
                      estimated_environment_state=plant.environment_state,
                      box_position=plant.box_position)
    estimation = _Estimation()
    if s.sensing.estimate == "observer":
        estimation = _add_estimation(builder, s, signals, scene_graph)
    with controller_errors():
        controller = s.controller.add_to(builder, s, signals)
    supervisor = add_supervision(builder, s.supervisor, s.sensing, controller, signals,
                                 estimation.observer)
    builder.Connect(supervisor.tool_acceleration, tool.tool_acceleration)
    _connect_tool_inputs(builder, tool, signals, s.environment.nominal_position)
    outputs = _outputs(s, plant, tool, signals, force_parts, estimation, controller, supervisor,
                       occluder)
    logger, rows = add_log(builder, outputs, s.simulation.log_period)
    recorders = [] if bag is None else add_bag_recorders(
        builder, s.sensing.force_period, VISUALIZATION_PERIOD, outputs, force_parts["raw_sample"],
        signals, controller, supervisor,
        estimation.measurement.camera if bag == "full" else None)
    diagram = builder.Build()
    diagram.set_name(f"contact_transition_{s.name}")
    return ContactTransitionDiagram(s, diagram, plant, tool, controller, logger, rows,
                                    observer=estimation.observer, visualizer=visualizer,
                                    measurement=estimation.measurement, supervisor=supervisor,
                                    recorders=recorders)


def _connect_plant(builder, plant: PlantParts, tool: ToolParts, faults: FaultsConfig):
    """The contact law reads both states; the contact force (with a push, if the faults have
    one) drives the environment, and the contact force alone the tool. (Drake's contact is the
    plant's own: only a push to connect.)"""
    force = None
    if plant.contact is not None:
        plant.contact.connect(builder, plant.environment_state, "environment_state")
        plant.contact.connect(builder, tool.tool_state, "tool_state")
        force = plant.contact_force
    if faults.push_force:
        # The workpiece feels the push besides the contact force; the tool only the contact.
        plant.push = builder.AddNamedSystem("push", PushForce(
            faults.push_force, faults.push_time, faults.push_duration))
        push = plant.push.get_force_output_port()
        if force is None:
            force = push
        else:
            total = builder.AddNamedSystem("environment_force", Adder(2, 1))
            builder.Connect(force, total.get_input_port(0))
            builder.Connect(push, total.get_input_port(1))
            force = total.get_output_port()
    if force is not None:
        plant.environment.connect(builder, force, plant.force_input)
    if tool.contact_force is not None:
        builder.Connect(plant.contact_force, tool.contact_force)


def add_force_tare(builder, sensing: SensingConfig, controller, measured_force, force_sample):
    """The tare of ``sensing.force_tare``, where it is enabled, on the sensor's readings:
    (measured_force, force_sample, the ForceTare or None)."""
    if not sensing.force_tare.enabled:
        return measured_force, force_sample, None
    # The offset (and drift) estimated while the tool hovers in free space, subtracted from
    # every reading the controller, the observer and the arm see.
    tare = builder.AddNamedSystem("force_tare", ForceTare(
        sensing.force_period, sensing.force_tare.start, controller.start_time,
        drift=sensing.force_tare.drift))
    builder.Connect(force_sample, tare.GetInputPort("force_sample"))
    builder.Connect(measured_force, tare.GetInputPort("measured_force"))
    return tare.GetOutputPort("measured_force"), tare.GetOutputPort("force_sample"), tare


def _add_scene_parts(builder, s: Scenario, tool: ToolParts, plant: PlantParts, meshcat):
    """(scene_graph, visualizer, occluder): the SceneGraph a camera or meshcat needs (the tool's,
    or a new one), and the scene in it (a camera sees the geometry registered before it): the
    workpiece geometry (unless the multibody plant has the box), a marker for a tool without
    geometry, the occluder of ``faults.occlusion_window``, and with ``meshcat`` the
    visualisation with the contact-force arrow (and Drake's contact visualiser for a multibody
    plant)."""
    renders = s.sensing.estimate == "observer" and s.sensing.measurement.renders
    scene_graph = tool.scene_graph or plant.scene_graph
    if (meshcat is not None or renders) and scene_graph is None:
        scene_graph = builder.AddNamedSystem("scene_graph", SceneGraph())
    if scene_graph is None:
        return None, None, None
    e = s.environment
    normal = np.asarray(s.contact_normal, dtype=float)
    if plant.workpiece is None:
        workpiece = builder.AddNamedSystem("workpiece", WorkpieceGeometry(
            scene_graph, e.nominal_position, normal, e.box_size))
        builder.Connect(plant.environment_state, workpiece.GetInputPort("environment_state"))
        builder.Connect(workpiece.GetOutputPort("geometry_pose"),
                        scene_graph.get_source_pose_port(workpiece.source_id()))
    tool_position = tool.tool_position
    if tool_position is None:
        marker = builder.AddNamedSystem("tool_marker", ToolMarker(
            scene_graph, normal, np.asarray(e.nominal_position) - normal * e.box_size / 2))
        builder.Connect(tool.tool_state, marker.GetInputPort("tool_state"))
        builder.Connect(marker.GetOutputPort("geometry_pose"),
                        scene_graph.get_source_pose_port(marker.source_id()))
        tool_position = marker.GetOutputPort("tool_position")
    visualizer = None
    if meshcat is not None:
        visualizer = MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat,
                                                    MeshcatVisualizerParams(
                                                        publish_period=VISUALIZATION_PERIOD))
        arrow = builder.AddNamedSystem("contact_force_arrow", ContactForceArrow(
            meshcat, normal, publish_period=VISUALIZATION_PERIOD))
        builder.Connect(plant.contact_force, arrow.get_contact_force_input_port())
        builder.Connect(tool_position, arrow.get_tool_position_input_port())
        if plant.workpiece is not None:
            from pydrake.multibody.meshcat import ContactVisualizer, ContactVisualizerParams
            ContactVisualizer.AddToBuilder(
                builder, plant.workpiece.plant, meshcat,
                ContactVisualizerParams(publish_period=VISUALIZATION_PERIOD))
    occluder = (_add_occluder(builder, s, scene_graph)
                if s.faults.occlusion_window and renders else None)
    return scene_graph, visualizer, occluder


def _add_estimation(builder, s: Scenario, signals: Signals, scene_graph) -> _Estimation:
    """The observer, the position measurement and the link between them (the true latency
    beyond the measurement's own, and the frame faults); the signals then carry the estimate."""
    observer = add_observer(builder, s, signals.force_sample, signals.tool_state)
    with errors_within("sensing.measurement"):
        measurement = s.sensing.measurement.add_to(builder, s, signals, observer, scene_graph)
    measured = measurement.ports
    faults, latency = s.faults, frame_timing(s).link_latency
    if faults.measurement_faults or latency > 0.0:
        lossy = builder.AddNamedSystem("measurement_faults", MeasurementFaults(
            s.sensing.measurement_period, step=s.sensing.observer.prediction_period,
            seed=stream_seed(s.seed, "faults"), drop_rate=faults.frame_drop_rate,
            drop_window=faults.frame_drop_window, outlier_rate=faults.outlier_rate,
            outlier_magnitude=faults.outlier_magnitude, late_rate=faults.late_frame_rate,
            late_delay=faults.late_frame_delay, out_of_order_rate=faults.out_of_order_rate,
            jitter=faults.latency_jitter, latency=latency,
            timestamp_offset=faults.timestamp_offset))
        for name, port in measured.items():
            builder.Connect(port, lossy.GetInputPort(name))
        measured = {name: lossy.GetOutputPort(name) for name in measured}
        measured["fault"] = lossy.get_fault_output_port()
    for name in ("position_measurement", "measurement_covariance", "measurement_valid",
                 "measurement_time"):
        builder.Connect(measured[name], observer.GetInputPort(name))
    signals.estimated_environment_state = observer.GetOutputPort("environment_state")
    signals.workpiece_position = observer.GetOutputPort("workpiece_position")
    signals.environment_parameters = observer.GetOutputPort("environment_parameters")
    return _Estimation(observer, measurement, measured)


def add_supervision(builder, parameters: SupervisorParameters, sensing: SensingConfig,
                    controller: ControllerParts, signals: Signals, observer):
    """Between the controller and the tool, in every scenario: the safety supervisor on the
    controller's command, on the force sensor's clock, reading the force sample, the tool state
    and the observer's health where there is one; its ``tool_acceleration`` is left for the
    tool."""
    supervisor = add_safety_supervisor(
        builder, parameters, sensing.force_period, start_time=controller.start_time,
        hold_force=controller.stationary_force, health=observer is not None,
        health_period=sensing.measurement_period)
    builder.Connect(controller.tool_acceleration, supervisor.command)
    builder.Connect(signals.force_sample, supervisor.measured_force)
    builder.Connect(signals.tool_state, supervisor.tool_state)
    if observer is not None:
        builder.Connect(observer.GetOutputPort("recent_nis"), supervisor.recent_nis)
        builder.Connect(observer.GetOutputPort("last_fusion_time"), supervisor.last_fusion_time)
    return supervisor


def _connect_tool_inputs(builder, tool: ToolParts, signals: Signals, nominal_position):
    """The arm's other inputs: the force feed-forward from the sensor, and the target in the
    tangential directions (the estimated workpiece position, or the nominal one)."""
    if tool.measured_force is not None:
        builder.Connect(signals.measured_force, tool.measured_force)
    if tool.surface_target is not None:
        if signals.workpiece_position is not None:
            builder.Connect(signals.workpiece_position, tool.surface_target)
        else:
            nominal = builder.AddNamedSystem(
                "nominal_workpiece_position", ConstantVectorSource(nominal_position))
            builder.Connect(nominal.get_output_port(), tool.surface_target)


def _outputs(s: Scenario, plant: PlantParts, tool: ToolParts, signals: Signals, force_parts,
             estimation: _Estimation, controller: ControllerParts, supervisor, occluder) -> dict:
    """The signals the diagram exports and logs, by name (see the module docstring)."""
    outputs = {"environment_state": plant.environment_state, "tool_state": tool.tool_state,
               "contact_force": plant.contact_force, "measured_force": force_parts["raw"],
               "estimated_environment_state": signals.estimated_environment_state}
    if force_parts["tare"] is not None:
        outputs["force_offset"] = force_parts["tare"].GetOutputPort("force_offset")
    for name, port in (("desired_force", controller.desired_force),
                       ("controller_phase", controller.phase),
                       ("law_terms", controller.law_terms)):
        if port is not None:
            outputs[name] = port
    outputs["supervisor_mode"] = supervisor.mode
    if plant.sensor_wrench is not None:
        outputs["sensor_wrench"] = plant.sensor_wrench
    if tool.joint_state is not None:
        outputs["joint_state"] = tool.joint_state
    if estimation.observer is not None:
        measured = estimation.measured
        outputs["innovation_nis"] = estimation.observer.GetOutputPort("innovation_nis")
        if s.sensing.observer.estimate_parameters:
            outputs["environment_parameters"] = signals.environment_parameters
        if s.sensing.observer.force_measurement:
            outputs["contact_scale"] = estimation.observer.GetOutputPort("contact_scale")
        if s.sensing.observer.estimate_clock_offset:
            outputs["clock_offset"] = estimation.observer.GetOutputPort("clock_offset")
        for name in ("position_measurement", "measurement_valid", "measurement_time"):
            outputs[name] = measured[name]
        if "fault" in measured:
            outputs["measurement_fault"] = measured["fault"]
    if plant.push is not None:
        outputs["push_force"] = plant.push.get_force_output_port()
    if occluder is not None:
        outputs["occluded"] = occluder.get_occluded_output_port()
    if s.faults.torque_limits and tool.joint_torque is not None:
        outputs["joint_torque"] = tool.joint_torque
    outputs.update(tool.signals)
    return outputs


def add_log(builder, outputs: dict, log_period):
    """Exports ``outputs`` and logs them all in one VectorLogSink (one publish event per sample
    instead of one per signal): (the sink, each signal's rows in its log)."""
    sizes = []
    for name, port in outputs.items():
        builder.ExportOutput(port, name)
        sizes.append(port.size())
    signals = builder.AddNamedSystem("logged_signals", Multiplexer(sizes))
    rows, start = {}, 0
    for index, (name, port) in enumerate(outputs.items()):
        builder.Connect(port, signals.get_input_port(index))
        rows[name] = slice(start, start + sizes[index])
        start += sizes[index]
    logger = LogVectorOutput(signals.get_output_port(), builder, log_period)
    logger.set_name("log")
    return logger, rows


def vision_frame(built: ContactTransitionDiagram, context):
    """The last captured (noisy) camera frame, tracked from the tracker's prior (see
    :func:`tracking_prior`) as the observer holds it now, with the tracked edges drawn on it: an
    HxWx3 uint8 array, or None without a camera."""
    if built.camera is None:
        return None
    camera_port = built.camera.get_color_image_output_port()
    image = camera_port.Eval(camera_port.get_system().GetMyContextFromRoot(context)).data
    observer_port = tracking_prior(built.scenario, built.observer)
    predicted = observer_port.Eval(built.observer.GetMyContextFromRoot(context))
    tracker = built.tracker.tracker()
    return draw_tracking(image, tracker, tracker.track(image, predicted))
