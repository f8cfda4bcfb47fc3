"""Replay: the tracker, the observer and the law of a scenario on recorded data.

``build_replay(scenario, recording)`` wires the same systems a run has downstream of its sensors
(the force tare, the edge tracker or the recorded measurements, the observer, the law and the
safety supervisor) to a :class:`active_damping.systems.recording.StampedPlayer` that plays a
bag's messages at their stamps in simulated time. The law runs open loop: the tool state is the
recorded one, and what the law commands (its acceleration, its desired force) is computed and
logged, not applied. On a bag that ``run`` wrote, the estimate and the law's outputs are the
run's own (tests/test_bag.py checks it).

What is not replayed: the link between the measurement and the observer (a simulated extra
latency and the frame faults); the frames are tracked as they were captured, at the scenario's
camera period, each stamped with its own capture time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from active_damping.diagrams.builder import (
    add_force_tare, add_log, add_observer, add_supervision)
from active_damping.diagrams.running.bag_reader import Recording
from active_damping.diagrams.scenario.camera import make_tracker
from active_damping.diagrams.scenario.controllers import controller_errors
from active_damping.diagrams.scenario.measurements import tracking_prior
from active_damping.diagrams.scenario.parts import Signals
from active_damping.diagrams.scenario.schema import Scenario, ScenarioError
from active_damping.systems.recording import StampedPlayer
from active_damping.systems.sensing.position_sensor import noise_factor
from active_damping.systems.sensing.vision.tracker_system import EdgeTrackerSystem

__all__ = ["ReplayDiagram", "build_replay", "replay"]

@dataclass
class ReplayDiagram:
    scenario: Scenario
    recording: Recording
    diagram: object
    logger: object
    log_rows: dict
    observer: object
    controller: object
    supervisor: object


def _measurement_streams(scenario, recording):
    """The recorded measurements as the synthetic sensor's four outputs, each from its arrival."""
    arrival, capture, positions = recording.tracked
    measurement = scenario.sensing.measurement
    factor = noise_factor(measurement.noise_std, measurement.axis_correlation)
    covariance = (np.diag(np.asarray(measurement.noise_std, dtype=float) ** 2) if factor is None
                  else factor @ factor.T).ravel()
    count = len(arrival)
    streams = {"position_measurement": (arrival, positions),
               "measurement_covariance": (arrival, np.tile(covariance, (count, 1))),
               "measurement_valid": (arrival, np.ones((count, 1))),
               "measurement_time": (arrival, (capture * 1e-9)[:, None])}
    before = {"position_measurement": np.zeros(3), "measurement_covariance": covariance,
              "measurement_valid": [0.0], "measurement_time": [np.nan]}
    return streams, before


def build_replay(scenario: Scenario, recording: Recording) -> ReplayDiagram:
    """The replay Diagram of ``recording`` under ``scenario`` (see the module docstring)."""
    s = scenario
    if s.sensing.estimate != "observer":
        raise ScenarioError(f"scenario {s.name}: sensing.estimate is {s.sensing.estimate!r}; "
                            f"replay runs the observer, and a bag holds no true state")
    builder = DiagramBuilder()
    streams = {"force_sample": (recording.force[0], recording.force[1][:, None]),
               "tool_state": recording.tool_state}
    before = {"force_sample": [0.0], "tool_state": [s.tool.initial_z3, s.tool.initial_z4]}
    renders = s.sensing.measurement.renders
    if not renders:
        measured, first = _measurement_streams(s, recording)
        streams.update(measured)
        before.update(first)
    if recording.truth is not None:
        streams["box_position"] = recording.truth
    player = builder.AddNamedSystem("bag_player", StampedPlayer(
        streams, held=("force_sample",), period=s.sensing.force_period,
        frames=recording.frames if renders else None, before=before))
    measured_force, force_sample, tare = add_force_tare(
        builder, s.sensing, s.controller, player.GetOutputPort("force_sample_held"),
        player.GetOutputPort("force_sample"))
    observer = add_observer(builder, s, force_sample, player.GetOutputPort("tool_state"))
    if renders:
        measurement = s.sensing.measurement
        camera = measurement.camera
        tracker = builder.AddNamedSystem("edge_tracker", EdgeTrackerSystem(
            make_tracker(camera, box_size=s.environment.box_size,
                         X_WC=s.faults.tracker_camera_pose(camera.X_WC())),
            period=s.sensing.measurement_period, offset=measurement.tracking_offset,
            stamped=True))
        builder.Connect(player.GetOutputPort("color_image"), tracker.GetInputPort("color_image"))
        builder.Connect(player.GetOutputPort("image_time"), tracker.GetInputPort("image_time"))
        builder.Connect(tracking_prior(s, observer), tracker.GetInputPort("predicted_position"))
        source = tracker
    else:
        source = player
    names = ("position_measurement", "measurement_covariance", "measurement_valid",
             "measurement_time")
    for name in names:
        builder.Connect(source.GetOutputPort(name), observer.GetInputPort(name))
    # A bag holds neither the true state nor the contact force: a law that reads the state is
    # refused below; NaN would show any other reader.
    unknown = builder.AddNamedSystem("no_true_state", ConstantVectorSource(np.full(2, np.nan)))
    no_force = builder.AddNamedSystem("no_contact_force", ConstantVectorSource([np.nan]))
    signals = Signals(unknown.get_output_port(), player.GetOutputPort("tool_state"),
                      no_force.get_output_port(), measured_force, force_sample,
                      estimated_environment_state=observer.GetOutputPort("environment_state"),
                      workpiece_position=observer.GetOutputPort("workpiece_position"),
                      environment_parameters=observer.GetOutputPort("environment_parameters"))
    with controller_errors():
        controller = s.controller.add_to(builder, s, signals)
    if controller.input_ports("environment_state"):
        raise ScenarioError(f"scenario {s.name}: controller.type {s.controller.type_name} reads "
                            f"the true environment state, which a bag does not hold")
    supervisor = add_supervision(builder, s.supervisor, s.sensing, controller, signals, observer)
    outputs = {"estimated_environment_state": signals.estimated_environment_state,
               "workpiece_position": signals.workpiece_position,
               "tool_state": signals.tool_state, "measured_force": player.GetOutputPort(
                   "force_sample_held"),
               "law_acceleration": controller.tool_acceleration,
               "commanded_acceleration": supervisor.tool_acceleration,
               "supervisor_mode": supervisor.mode,
               "innovation_nis": observer.GetOutputPort("innovation_nis")}
    for name in names:
        if name != "measurement_covariance":
            outputs[name] = source.GetOutputPort(name)
    for name, port in (("desired_force", controller.desired_force),
                       ("controller_phase", controller.phase)):
        if port is not None:
            outputs[name] = port
    if tare is not None:
        outputs["force_offset"] = tare.GetOutputPort("force_offset")
    if recording.truth is not None:
        outputs["box_position"] = player.GetOutputPort("box_position")
    logger, rows = add_log(builder, outputs, s.simulation.log_period)
    diagram = builder.Build()
    diagram.set_name(f"replay_{s.name}")
    return ReplayDiagram(s, recording, diagram, logger, rows, observer, controller, supervisor)


def replay(scenario: Scenario, recording: Recording) -> dict:
    """Runs the replay to the recording's last force sample: {signal name: array} on the log's
    samples (``time`` among them), z1 (m, along the normal from the rest position) of the
    estimate, of the measurements (NaN where none is valid) and of the truth where the bag has
    it, and the observer's frame counts."""
    built = build_replay(scenario, recording)
    simulator = Simulator(built.diagram)
    context = simulator.get_mutable_context()
    end = recording.end_ns * 1e-9
    simulator.Initialize()
    simulator.AdvanceTo(end)
    log = built.logger.FindLog(context)
    data = {name: log.data()[rows] for name, rows in built.log_rows.items()}
    s = scenario
    normal = np.asarray(s.contact_normal, dtype=float)
    nominal = np.asarray(s.environment.nominal_position, dtype=float)
    out = {"time": log.sample_times(),
           "z1_estimate": data["estimated_environment_state"][0],
           "z2_estimate": data["estimated_environment_state"][1],
           "z3": data["tool_state"][0], "z4": data["tool_state"][1],
           "measured_force": data["measured_force"][0],
           "law_acceleration": data["law_acceleration"][0],
           "commanded_acceleration": data["commanded_acceleration"][0],
           "supervisor_mode": data["supervisor_mode"][0],
           "innovation_nis": data["innovation_nis"][0],
           "measurement_time": data["measurement_time"][0]}
    offset = normal @ (data["position_measurement"] - nominal[:, None])
    out["z1_measured"] = np.where(data["measurement_valid"][0] >= 0.5, offset, np.nan)
    for name in ("desired_force", "controller_phase", "force_offset"):
        if name in data:
            out[name] = data[name][0]
    if "box_position" in data:
        out["z1_true"] = normal @ (data["box_position"] - nominal[:, None])
    state = built.observer.filter_state(built.observer.GetMyContextFromRoot(context))
    counts = {"frames_accepted": int(state.accepted), "frames_rejected": int(state.rejected),
              "frames_missing": int(state.missing), "frames_outside": int(state.outside)}
    return out, counts
