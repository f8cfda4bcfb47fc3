"""One builder for every contact-transition scenario, and the simulation that runs it.

``build_diagram(scenario)`` wires the systems into a Diagram and returns it with handles to the
parts that simulation and logging need; ``simulate(scenario)`` runs it with Drake's Simulator and
returns a :class:`SimulationResult`. Logging reads named output ports only.
"""

from __future__ import annotations

import sys
import time as wall_clock
from dataclasses import dataclass, field

import numpy as np
from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams, SceneGraph
from pydrake.systems.analysis import ResetIntegratorFromFlags, Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from diagrams.arm import ArmHandles, add_arm, set_arm_initial_state
from diagrams.camera import add_camera, make_tracker

from diagrams.results import SimulationResult
from diagrams.scenario import ContactConfig, Scenario, contact_stiffness_scale, tracking_step
from systems.contact import ContactForce, HertzContact, LinearContact, SmoothLinearContact
from systems.controller import (FullStateBacksteppingController, HoverLaw,
                                SwitchedDampingController)
from systems.damping import DampingFunction
from systems.environment import LumpedMassEnvironment
from systems.force_sensor import ForceSensor
from systems.observer import MultiRateKalmanObserver
from systems.position_sensor import SampledPositionSensor
from systems.tool import DoubleIntegratorTool
from systems.vision import EdgeTrackerSystem, draw_tracking
from systems.visualization import ContactForceArrow, ToolMarker
from systems.workpiece import WorkpieceGeometry


# Meshcat frames every 16 ms: a multiple of the 2 and 4 ms sample periods, so visualising a run adds
# no integration step boundaries and does not change its numbers.
VISUALIZATION_PERIOD = 0.016


def make_contact_model(config: ContactConfig):
    if config.model == "linear":
        return LinearContact(config.stiffness)
    if config.model == "smooth_linear":
        return SmoothLinearContact(config.stiffness, config.transition)
    return HertzContact(config.coefficient, config.exponent)


def make_damping_function(scenario: Scenario) -> DampingFunction:
    d = scenario.damping
    return DampingFunction(contact_stiffness_scale(scenario.model.contact),
                           active_damping=d.active_damping, max_force=d.max_force,
                           smoothing_velocity=d.smoothing_velocity,
                           saturation_blend=d.saturation_blend, two_sided=d.two_sided,
                           release_force=d.release_force)


def make_hover_law(scenario: Scenario) -> HoverLaw:
    c = scenario.controller
    return HoverLaw(c.hover_z3, c.hover_stiffness, c.hover_damping)


@dataclass
class ContactTransitionDiagram:
    """A built scenario: the Diagram and the systems that simulation needs to reach."""

    scenario: Scenario
    diagram: Diagram
    environment: LumpedMassEnvironment
    tool: object
    controller: object
    loggers: dict = field(default_factory=dict)
    observer: object = None
    visualizer: object = None
    camera: object = None
    tracker: object = None

    def close(self):
        """Releases what the diagram holds outside its Context: the background camera's worker
        thread and renderer (a later run starts them again)."""
        if self.camera is not None and hasattr(self.camera.sensor, "close"):
            self.camera.sensor.close()

    def set_initial_conditions(self, context):
        """Puts the scenario's initial environment and tool states into a diagram context."""
        s = self.scenario
        self.environment.set_initial_state(
            self.environment.GetMyMutableContextFromRoot(context), s.environment.initial_state)
        if isinstance(self.tool, ArmHandles):
            set_arm_initial_state(self.tool, context, s.tool.initial_z3, s.tool.initial_z4)
        else:
            self.tool.set_initial_state(self.tool.GetMyMutableContextFromRoot(context),
                                        [s.tool.initial_z3, s.tool.initial_z4])


def _add_controller(builder, s: Scenario):
    c = s.controller
    m = s.model
    model_contact = make_contact_model(m.contact)
    damping_function = make_damping_function(s)
    if c.kind == "switched":
        return builder.AddNamedSystem("controller", SwitchedDampingController(
            m.mass, m.stiffness, m.damping, model_contact, damping_function, k3=c.k3, k4=c.k4,
            p3=c.p3, stationary_force=c.stationary_force, control_period=c.control_period,
            start_time=c.start_time, hover=make_hover_law(s), approach_speed=c.approach_speed))
    # ``none`` keeps the tool hovering: the full-state law that never starts.
    start_time = c.start_time if c.kind == "full_state" else np.inf
    return builder.AddNamedSystem("controller", FullStateBacksteppingController(
        m.mass, m.stiffness, m.damping, model_contact, damping_function, k3=c.k3, k4=c.k4,
        p3=c.p3, p4=c.p4, start_time=start_time, hover=make_hover_law(s)))


def _add_observer(builder, s: Scenario, measured_force):
    o = s.sensing.observer
    m = s.model
    prior = np.asarray(s.environment.nominal_position) + np.asarray(o.initial_position_error)
    observer = builder.AddNamedSystem("observer", MultiRateKalmanObserver(
        m.mass, m.stiffness, m.damping, prior, contact_normal=s.contact_normal,
        prediction_period=o.prediction_period, measurement_period=s.sensing.measurement_period,
        measurement_delay=o.measurement_delay, force_noise_density=o.force_noise_density,
        velocity_noise_density=o.velocity_noise_density,
        position_random_walk_density=o.position_random_walk_density,
        initial_position_std=o.initial_position_std,
        initial_displacement_std=o.initial_displacement_std,
        initial_velocity_std=o.initial_velocity_std, gate_probability=o.gate_probability))
    builder.Connect(measured_force, observer.get_measured_force_input_port())
    return observer


def tracking_prior(s: Scenario, observer):
    """The observer output the edge tracker starts from. The scenario puts the tracker inside the
    first or the last observer step of a camera period (``sensing.tracking_offset`` in
    (0, prediction_period) or (measurement_period - prediction_period, measurement_period)). In
    the last step it reads ``capture_position_prediction``, the observer's estimate of the box
    centre at exactly the capture instant; in the first, ``workpiece_position``, the prediction
    for the end of the step that starts at the capture (one step after it)."""
    if tracking_step(s.sensing) == "last":
        return observer.get_capture_position_prediction_output_port()
    return observer.get_workpiece_position_output_port()


def _add_position_measurement(builder, s: Scenario, environment_state, observer, scene_graph):
    """The workpiece position measurement ports (name -> output port) and the camera, if any."""
    names = ("position_measurement", "measurement_covariance", "measurement_valid")
    if s.sensing.measurement == "rendered":
        camera = add_camera(builder, scene_graph, s.sensing.camera)
        tracker = builder.AddNamedSystem("edge_tracker", EdgeTrackerSystem(
            make_tracker(s.sensing.camera, box_size=s.environment.box_size),
            period=s.sensing.measurement_period, offset=s.sensing.tracking_offset))
        builder.Connect(camera.get_color_image_output_port(),
                        tracker.get_color_image_input_port())
        builder.Connect(tracking_prior(s, observer), tracker.get_predicted_position_input_port())
        return {name: tracker.GetOutputPort(name) for name in names}, camera, tracker
    sensor = builder.AddNamedSystem("position_sensor", SampledPositionSensor(
        s.environment.nominal_position, s.contact_normal, period=s.sensing.measurement_period,
        noise_std=s.sensing.synthetic_noise_std, seed=s.seed))
    builder.Connect(environment_state, sensor.get_environment_state_input_port())
    return {name: sensor.GetOutputPort(name) for name in names}, None, None


def _add_scene(builder, s: Scenario, scene_graph, tool, tool_state, environment_state,
               contact_force, meshcat):
    """The workpiece geometry (and, for the ideal tool, a marker) in the SceneGraph, and the meshcat
    visualisation with the contact-force arrow when ``meshcat`` is given."""
    e = s.environment
    normal = np.asarray(s.contact_normal, dtype=float)
    workpiece = builder.AddNamedSystem("workpiece", WorkpieceGeometry(
        scene_graph, e.nominal_position, normal, e.box_size))
    builder.Connect(environment_state, workpiece.get_environment_state_input_port())
    builder.Connect(workpiece.get_geometry_pose_output_port(),
                    scene_graph.get_source_pose_port(workpiece.source_id()))
    if isinstance(tool, ArmHandles):
        tool_position = tool.tool_position
    else:
        marker = builder.AddNamedSystem("tool_marker", ToolMarker(
            scene_graph, normal, np.asarray(e.nominal_position) - normal * e.box_size / 2))
        builder.Connect(tool_state, marker.get_tool_state_input_port())
        builder.Connect(marker.get_geometry_pose_output_port(),
                        scene_graph.get_source_pose_port(marker.source_id()))
        tool_position = marker.get_tool_position_output_port()
    if meshcat is None:
        return None
    visualizer = MeshcatVisualizer.AddToBuilder(
        builder, scene_graph, meshcat, MeshcatVisualizerParams(publish_period=VISUALIZATION_PERIOD))
    arrow = builder.AddNamedSystem("contact_force_arrow", ContactForceArrow(
        meshcat, normal, publish_period=VISUALIZATION_PERIOD))
    builder.Connect(contact_force, arrow.get_contact_force_input_port())
    builder.Connect(tool_position, arrow.get_tool_position_input_port())
    return visualizer


def build_diagram(scenario: Scenario, meshcat=None) -> ContactTransitionDiagram:
    """Wires the scenario's systems into a Diagram; with ``meshcat``, also the visualisation."""
    s = scenario
    builder = DiagramBuilder()
    e = s.environment
    environment = builder.AddNamedSystem(
        "environment", LumpedMassEnvironment(e.masses, e.stiffnesses, e.dampings))
    contact = builder.AddNamedSystem("contact", ContactForce(make_contact_model(s.contact)))
    environment_state = environment.get_contact_point_state_output_port()
    contact_force = contact.get_contact_force_output_port()
    normal = np.asarray(s.contact_normal, dtype=float)
    surface_origin = np.asarray(e.nominal_position) - normal * e.box_size / 2
    scene_graph = None
    if s.tool.robot == "arm":
        tool = add_arm(builder, s.tool.arm, normal, surface_origin, s.tool.initial_z3)
        scene_graph = tool.scene_graph
        tool_state = tool.tool_state
        tool_acceleration = tool.tool_acceleration
        builder.Connect(contact_force, tool.contact_force)
    else:
        tool = builder.AddNamedSystem("tool", DoubleIntegratorTool())
        tool_state = tool.get_state_output_port()
        tool_acceleration = tool.get_acceleration_input_port()
    builder.Connect(environment_state, contact.get_environment_state_input_port())
    builder.Connect(tool_state, contact.get_tool_state_input_port())
    builder.Connect(contact_force, environment.get_contact_force_input_port())

    force_sensor = builder.AddNamedSystem("force_sensor", ForceSensor(
        s.sensing.force_period, s.sensing.force_noise, seed=s.seed))
    builder.Connect(contact_force, force_sensor.get_contact_force_input_port())
    measured_force = force_sensor.get_measured_force_output_port()
    # What the 4 ms observer and controller read at their instants: the sample taken then.
    force_sample = force_sensor.get_force_sample_output_port()

    rendered = s.sensing.estimate == "observer" and s.sensing.measurement == "rendered"
    if (meshcat is not None or rendered) and scene_graph is None:
        scene_graph = builder.AddNamedSystem("scene_graph", SceneGraph())

    # The scene first: a camera sees the perception geometry registered before it.
    visualizer = None
    if scene_graph is not None:
        visualizer = _add_scene(builder, s, scene_graph, tool, tool_state, environment_state,
                                contact_force, meshcat)

    # What the controller knows of the environment.
    observer = camera = tracker = None
    if s.sensing.estimate == "observer":
        observer = _add_observer(builder, s, force_sample)
        measurement, camera, tracker = _add_position_measurement(
            builder, s, environment_state, observer, scene_graph)
        for name in ("position_measurement", "measurement_covariance", "measurement_valid"):
            builder.Connect(measurement[name], observer.GetInputPort(name))
        estimated_state = observer.get_environment_state_output_port()
    else:
        estimated_state = environment_state

    controller = _add_controller(builder, s)
    if isinstance(controller, SwitchedDampingController):
        builder.Connect(estimated_state, controller.get_estimated_environment_state_input_port())
        builder.Connect(force_sample, controller.get_measured_force_input_port())
    else:
        # Section III-A assumes the full state is measured.
        builder.Connect(environment_state, controller.get_environment_state_input_port())
    builder.Connect(tool_state, controller.get_tool_state_input_port())
    builder.Connect(controller.get_tool_acceleration_output_port(), tool_acceleration)
    if isinstance(tool, ArmHandles):
        # Force feed-forward from the sensor; the surface target (the tangential directions) from
        # the estimated workpiece position.
        builder.Connect(measured_force, tool.measured_force)
        if observer is not None:
            builder.Connect(observer.get_workpiece_position_output_port(), tool.surface_target)
        else:
            nominal = builder.AddNamedSystem(
                "nominal_workpiece_position", ConstantVectorSource(e.nominal_position))
            builder.Connect(nominal.get_output_port(), tool.surface_target)

    period = s.simulation.log_period
    loggers = {
        "environment": LogVectorOutput(environment_state, builder, period),
        "tool": LogVectorOutput(tool_state, builder, period),
        "contact_force": LogVectorOutput(contact_force, builder, period),
        "measured_force": LogVectorOutput(measured_force, builder, period),
        "estimate": LogVectorOutput(estimated_state, builder, period),
    }
    if isinstance(tool, ArmHandles):
        loggers["arm_state"] = LogVectorOutput(tool.arm_state, builder, period)
    for name, logger in loggers.items():
        logger.set_name(f"log_{name}")
    diagram = builder.Build()
    diagram.set_name(f"contact_transition_{s.name}")
    return ContactTransitionDiagram(s, diagram, environment, tool, controller, loggers,
                                    observer=observer, visualizer=visualizer, camera=camera,
                                    tracker=tracker)


class _Progress:
    """A one-line text progress bar on stderr."""

    def __init__(self, duration, width=40, stream=sys.stderr):
        self.duration, self.width, self.stream = duration, width, stream
        self.start = wall_clock.perf_counter()
        self.interactive = stream.isatty()
        self.last_tenth = -1

    def update(self, t):
        fraction = min(1.0, t / self.duration)
        tenth = int(fraction * 10 + 1e-9)
        if not self.interactive and tenth == self.last_tenth:
            return
        self.last_tenth = tenth
        filled = int(round(self.width * fraction))
        elapsed = wall_clock.perf_counter() - self.start
        line = (f"[{'#' * filled}{'.' * (self.width - filled)}] "
                f"{t:5.2f}/{self.duration:.2f} s sim, {elapsed:5.1f} s wall")
        self.stream.write(f"\r{line}" if self.interactive else f"{line}\n")
        self.stream.flush()

    def close(self):
        if self.interactive:
            self.stream.write("\n")
        self.stream.flush()


def vision_frame(built: ContactTransitionDiagram, context):
    """The last captured (noisy) camera frame, tracked from the tracker's prior (see
    :func:`tracking_prior`) as the observer holds it now, with
    the tracked edges drawn on it: an HxWx3 uint8 array, or None without a camera."""
    if built.camera is None:
        return None
    camera_port = built.camera.get_color_image_output_port()
    image = camera_port.Eval(camera_port.get_system().GetMyContextFromRoot(context)).data
    observer_port = tracking_prior(built.scenario, built.observer)
    predicted = observer_port.Eval(built.observer.GetMyContextFromRoot(context))
    tracker = built.tracker.tracker()
    return draw_tracking(image, tracker, tracker.track(image, predicted))


def _logged(logger, context):
    log = logger.FindLog(context)
    return log.sample_times(), log.data()


def simulate(scenario: Scenario, meshcat=None, progress=False,
             built: ContactTransitionDiagram | None = None, at_end=None) -> SimulationResult:
    """Simulates the scenario from its initial conditions to ``simulation.duration``.

    ``at_end``, if given, is called with the built diagram and the final root context (e.g. to
    take a camera frame) before the result is assembled.
    """
    built = built or build_diagram(scenario, meshcat=meshcat)
    s = built.scenario
    simulator = Simulator(built.diagram)
    context = simulator.get_mutable_context()
    built.set_initial_conditions(context)
    ResetIntegratorFromFlags(simulator, s.simulation.integrator, s.simulation.max_step)
    integrator = simulator.get_mutable_integrator()
    integrator.set_target_accuracy(s.simulation.accuracy)
    if built.visualizer is not None:
        built.visualizer.StartRecording(True)
    try:
        started = wall_clock.perf_counter()
        simulator.Initialize()
        bar = _Progress(s.simulation.duration) if progress else None
        chunk = max(s.simulation.duration / 100.0, s.simulation.log_period)
        t = 0.0
        while t < s.simulation.duration:
            t = min(s.simulation.duration, t + chunk)
            simulator.AdvanceTo(t)
            if bar:
                bar.update(t)
        if bar:
            bar.close()
        elapsed = wall_clock.perf_counter() - started
        if built.visualizer is not None:
            built.visualizer.StopRecording()
            built.visualizer.PublishRecording()
        if at_end is not None:
            at_end(built, context)
    finally:
        # Frees the background camera's thread and renderer, also when the run fails; another run
        # starts them again.
        built.close()

    time, environment = _logged(built.loggers["environment"], context)
    _, tool = _logged(built.loggers["tool"], context)
    _, force = _logged(built.loggers["contact_force"], context)
    _, measured = _logged(built.loggers["measured_force"], context)
    _, estimate = _logged(built.loggers["estimate"], context)
    extra = {}
    if "arm_state" in built.loggers:
        _, arm_state = _logged(built.loggers["arm_state"], context)
        for joint in range(3):
            extra[f"q{joint + 1}"] = arm_state[joint]
    if s.controller.kind == "full_state":
        z = np.vstack([environment[:2], tool[:2]])
        extra["lyapunov"] = np.array([built.controller.lyapunov(z[:, i]) for i in range(z.shape[1])])
    start = s.controller.start_time if s.controller.kind != "none" else float("inf")
    return SimulationResult(
        time=time, z1=environment[0], z2=environment[1], z3=tool[0], z4=tool[1],
        contact_force=force[0], measured_force=measured[0],
        z1_estimate=estimate[0], z2_estimate=estimate[1],
        damping_start_time=start,
        stationary_force=s.controller.stationary_force if s.controller.kind == "switched" else 0.0,
        scenario_name=s.name, has_observer=built.observer is not None, extra=extra,
        info={"wall_clock_time": elapsed, "real_time_factor": s.simulation.duration / elapsed,
              "integrator_steps": int(integrator.get_num_steps_taken())})
