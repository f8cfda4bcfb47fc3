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
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np
from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams, SceneGraph
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import Adder, ConstantVectorSource, LogVectorOutput, Multiplexer

from active_damping.diagrams.scenario.controllers import controller_errors
from active_damping.diagrams.scenario.measurements import link_latency, tracking_prior
from active_damping.diagrams.scenario.schema import Scenario, oldest_frame
from active_damping.diagrams.scenario.seeds import stream_seed
from active_damping.diagrams.scenario.parts import ControllerParts, MeasurementParts, Signals, ToolParts
from active_damping.systems.plant.contact import add_contact_force
from active_damping.systems.sensing.faults import MeasurementFaults, Occluder, PushForce
from active_damping.systems.parts import Ports
from active_damping.systems.plant.environment import LumpedMassEnvironment, full_state
from active_damping.systems.sensing.force_sensor import ForceTare, add_force_sensor
from active_damping.systems.estimation.observer import MultiRateKalmanObserver
from active_damping.systems.parameters import ParameterError
from active_damping.systems.control.supervisor import add_safety_supervisor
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
    # The environment's ports (environment.outputs["state"], ...), chain and model.
    environment: Ports
    # The contact's ports (inputs environment_state and tool_state, output contact_force).
    contact: Ports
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
        chain = self.environment.systems["chain"]
        chain.GetMyMutableContextFromRoot(context).SetContinuousState(
            full_state(self.environment.model, s.environment.initial_state))
        self.tool.set_initial_state(context, s.tool.initial_z3, s.tool.initial_z4)


def _add_observer(builder, s: Scenario, measured_force):
    o = s.sensing.observer
    m = s.model
    # The history the observer keeps (and copies at every step): what its reads need, the oldest
    # frame the pipeline can deliver (oldest_frame) and the capture a tracker's prior reads, plus
    # a step; the frames' acceptance is the same with the configured history, since none older
    # arrives.
    step = o.prediction_period
    needed = step * (math.ceil(max(oldest_frame(s)[0], o.measurement_delay) / step - 1e-9) + 1)
    if needed < o.history_length() - 1e-12:
        o = dataclasses.replace(o, history=needed)
    prior = np.asarray(s.environment.nominal_position) + np.asarray(o.initial_position_error)
    observer = builder.AddNamedSystem("observer", MultiRateKalmanObserver(
        m.mass, m.stiffness, m.damping_of_observer(), prior, contact_normal=s.contact_normal,
        measurement_period=s.sensing.measurement_period, parameters=o))
    builder.Connect(measured_force, observer.GetInputPort("measured_force"))
    return observer


def _add_scene(builder, s: Scenario, scene_graph, tool: ToolParts, environment_state,
               contact_force, meshcat):
    """The workpiece geometry (and, for a tool without geometry, a marker) in the SceneGraph, and
    the meshcat visualisation with the contact-force arrow when ``meshcat`` is given."""
    e = s.environment
    normal = np.asarray(s.contact_normal, dtype=float)
    workpiece = builder.AddNamedSystem("workpiece", WorkpieceGeometry(
        scene_graph, e.nominal_position, normal, e.box_size))
    builder.Connect(environment_state, workpiece.GetInputPort("environment_state"))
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
    if meshcat is None:
        return None
    visualizer = MeshcatVisualizer.AddToBuilder(
        builder, scene_graph, meshcat, MeshcatVisualizerParams(publish_period=VISUALIZATION_PERIOD))
    arrow = builder.AddNamedSystem("contact_force_arrow", ContactForceArrow(
        meshcat, normal, publish_period=VISUALIZATION_PERIOD))
    builder.Connect(contact_force, arrow.get_contact_force_input_port())
    builder.Connect(tool_position, arrow.get_tool_position_input_port())
    return visualizer


@contextmanager
def _named(field_name):
    """A part's ParameterError, named from the scenario's top (``tool.arm.model``)."""
    try:
        yield
    except ParameterError as error:
        raise error.within(field_name) from None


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


def build_diagram(scenario: Scenario, meshcat=None) -> ContactTransitionDiagram:
    """Wires the scenario's systems into a Diagram; with ``meshcat``, also the visualisation."""
    s = scenario
    builder = DiagramBuilder()
    e = s.environment
    environment = LumpedMassEnvironment.add_to(builder, e.masses, e.stiffnesses, e.dampings,
                                               prefix="environment")
    contact = add_contact_force(builder, s.contact.build())
    environment_state = environment.outputs["contact_point_state"]
    contact_force = contact.outputs["contact_force"]
    with _named("tool"):
        tool = s.tool.add_to(builder, s, None)
    contact.connect(builder, environment_state, "environment_state")
    contact.connect(builder, tool.tool_state, "tool_state")
    faults = s.faults
    push = None
    if faults.push_force:
        # The workpiece feels the push besides the contact force; the tool only the contact.
        push = builder.AddNamedSystem("push", PushForce(
            faults.push_force, faults.push_time, faults.push_duration))
        total = builder.AddNamedSystem("environment_force", Adder(2, 1))
        builder.Connect(contact_force, total.get_input_port(0))
        builder.Connect(push.get_force_output_port(), total.get_input_port(1))
        environment.connect(builder, total.get_output_port(), "contact_force")
    else:
        environment.connect(builder, contact_force, "contact_force")
    if tool.contact_force is not None:
        builder.Connect(contact_force, tool.contact_force)

    # What the 4 ms observer and controller read at their instants (force_sample): the sample
    # taken then.
    measured_force, force_sample = add_force_sensor(
        builder, contact_force, s.sensing.force_period, s.sensing.force_noise,
        seed=stream_seed(s.seed, "force_sensor"), bias=faults.force_bias,
        drift=faults.force_drift, scale_error=faults.force_scale_error)
    raw_force = measured_force
    tare = None
    if s.sensing.force_tare.enabled:
        # The offset (and drift) estimated while the tool hovers in free space, subtracted
        # from every reading the controller, the observer and the arm see.
        tare = builder.AddNamedSystem("force_tare", ForceTare(
            s.sensing.force_period, s.sensing.force_tare.start, s.controller.start_time,
            drift=s.sensing.force_tare.drift))
        builder.Connect(force_sample, tare.GetInputPort("force_sample"))
        builder.Connect(measured_force, tare.GetInputPort("measured_force"))
        measured_force = tare.GetOutputPort("measured_force")
        force_sample = tare.GetOutputPort("force_sample")

    with_observer = s.sensing.estimate == "observer"
    renders = with_observer and s.sensing.measurement.renders
    scene_graph = tool.scene_graph
    if (meshcat is not None or renders) and scene_graph is None:
        scene_graph = builder.AddNamedSystem("scene_graph", SceneGraph())

    # The scene first: a camera sees the perception geometry registered before it.
    visualizer = occluder = None
    if scene_graph is not None:
        visualizer = _add_scene(builder, s, scene_graph, tool, environment_state, contact_force,
                                meshcat)
        if faults.occlusion_window and renders:
            occluder = _add_occluder(builder, s, scene_graph)

    signals = Signals(environment_state, tool.tool_state, contact_force, measured_force,
                      force_sample, estimated_environment_state=environment_state)
    # What the controller knows of the environment.
    observer = None
    measurement = MeasurementParts()
    if with_observer:
        observer = _add_observer(builder, s, force_sample)
        with _named("sensing.measurement"):
            measurement = s.sensing.measurement.add_to(builder, s, signals, observer, scene_graph)
        measured = measurement.ports
        latency = link_latency(s)
        if faults.measurement_faults or latency > 0.0:
            # The link to the observer: the true latency beyond the measurement's own, and the
            # frame faults.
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

    with controller_errors():
        controller = s.controller.add_to(builder, s, signals)
    # Between the controller and the tool, in every scenario: the safety supervisor.
    supervisor = add_safety_supervisor(
        builder, s.supervisor, s.sensing.force_period, start_time=controller.start_time,
        hold_force=controller.stationary_force, health=with_observer,
        health_period=s.sensing.measurement_period)
    builder.Connect(controller.tool_acceleration, supervisor.command)
    builder.Connect(signals.force_sample, supervisor.measured_force)
    builder.Connect(tool.tool_state, supervisor.tool_state)
    if with_observer:
        builder.Connect(observer.GetOutputPort("recent_nis"), supervisor.recent_nis)
        builder.Connect(observer.GetOutputPort("last_fusion_time"), supervisor.last_fusion_time)
    builder.Connect(supervisor.tool_acceleration, tool.tool_acceleration)
    if tool.measured_force is not None:
        # Force feed-forward from the sensor.
        builder.Connect(measured_force, tool.measured_force)
    if tool.surface_target is not None:
        # The target in the tangential directions: the estimated workpiece position.
        if signals.workpiece_position is not None:
            builder.Connect(signals.workpiece_position, tool.surface_target)
        else:
            nominal = builder.AddNamedSystem(
                "nominal_workpiece_position", ConstantVectorSource(e.nominal_position))
            builder.Connect(nominal.get_output_port(), tool.surface_target)

    outputs = {"environment_state": environment_state, "tool_state": tool.tool_state,
               "contact_force": contact_force, "measured_force": raw_force,
               "estimated_environment_state": signals.estimated_environment_state}
    if tare is not None:
        outputs["force_offset"] = tare.GetOutputPort("force_offset")
    if controller.desired_force is not None:
        outputs["desired_force"] = controller.desired_force
    if controller.phase is not None:
        outputs["controller_phase"] = controller.phase
    if controller.law_terms is not None:
        outputs["law_terms"] = controller.law_terms
    outputs["supervisor_mode"] = supervisor.mode
    if tool.joint_state is not None:
        outputs["joint_state"] = tool.joint_state
    if with_observer:
        outputs["innovation_nis"] = observer.GetOutputPort("innovation_nis")
        if s.sensing.observer.estimate_parameters:
            outputs["environment_parameters"] = signals.environment_parameters
        outputs["position_measurement"] = measured["position_measurement"]
        outputs["measurement_valid"] = measured["measurement_valid"]
        outputs["measurement_time"] = measured["measurement_time"]
        if "fault" in measured:
            outputs["measurement_fault"] = measured["fault"]
    if push is not None:
        outputs["push_force"] = push.get_force_output_port()
    if occluder is not None:
        outputs["occluded"] = occluder.get_occluded_output_port()
    if faults.torque_limits and tool.joint_torque is not None:
        outputs["joint_torque"] = tool.joint_torque
    for name, port in outputs.items():
        builder.ExportOutput(port, name)
    sizes = [port.size() for port in outputs.values()]
    signals = builder.AddNamedSystem("logged_signals", Multiplexer(sizes))
    rows, start = {}, 0
    for index, (name, port) in enumerate(outputs.items()):
        builder.Connect(port, signals.get_input_port(index))
        rows[name] = slice(start, start + sizes[index])
        start += sizes[index]
    logger = LogVectorOutput(signals.get_output_port(), builder, s.simulation.log_period)
    logger.set_name("log")
    diagram = builder.Build()
    diagram.set_name(f"contact_transition_{s.name}")
    return ContactTransitionDiagram(s, diagram, environment, contact, tool, controller, logger,
                                    rows,
                                    observer=observer, visualizer=visualizer,
                                    measurement=measurement, supervisor=supervisor)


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
