"""Simulating a built contact-transition diagram: Drake's Simulator under the scenario's
``simulation`` block, the run monitor, and the logged outcome as a :class:`SimulationResult`."""

import time as wall_clock

import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig

from active_damping.diagrams.builder import (
    ContactTransitionDiagram, build_diagram)
from active_damping.diagrams.running.monitor import RunMonitor
from active_damping.diagrams.running.results import SimulationResult
from active_damping.diagrams.scenario.schema import Scenario

__all__ = ["simulate", "simulator_config"]


def simulator_config(scenario: Scenario) -> SimulatorConfig:
    """Drake's SimulatorConfig for the scenario's ``simulation`` block (error-controlled)."""
    sim = scenario.simulation
    return SimulatorConfig(integration_scheme=sim.integrator, max_step_size=sim.max_step,
                           accuracy=sim.accuracy, use_error_control=True)


def simulate(scenario: Scenario, meshcat=None, progress=False,
             built: ContactTransitionDiagram | None = None, at_end=None) -> SimulationResult:
    """Simulates the scenario from its initial conditions to ``simulation.duration`` (or until
    the run leaves the sane envelope, see :mod:`active_damping.diagrams.running.monitor`).

    ``at_end``, if given, is called with the built diagram and the final root context (e.g. to
    take a camera frame) before the result is assembled. ``built``, if given, is the scenario's
    diagram already built (by :func:`build_diagram`); it must be of this scenario.
    """
    if built is not None and built.scenario != scenario:
        raise ValueError(f"simulate: built is the diagram of scenario {built.scenario.name!r}, "
                         f"not of the scenario given ({scenario.name!r}); build it from this one")
    built = built or build_diagram(scenario, meshcat=meshcat)
    s = built.scenario
    simulator = Simulator(built.diagram)
    ApplySimulatorConfig(simulator_config(s), simulator)
    context = simulator.get_mutable_context()
    built.set_initial_conditions(context)
    monitor = RunMonitor(built.diagram, s.simulation.duration, progress=progress,
                         force_limit=s.supervisor.max_force, environment=built.environment)
    simulator.set_monitor(monitor)
    if built.visualizer is not None:
        built.visualizer.StartRecording(True)
    try:
        started = wall_clock.perf_counter()
        simulator.Initialize()
        simulator.AdvanceTo(s.simulation.duration)
        elapsed = wall_clock.perf_counter() - started
        if built.visualizer is not None:
            built.visualizer.StopRecording()
            built.visualizer.PublishRecording()
        if at_end is not None:
            at_end(built, context)
    finally:
        monitor.close()
        # Releases what the diagram holds outside its Context, also when the run fails.
        built.close()
    log = built.logger.FindLog(context)
    time = log.sample_times()
    logged = log.data()
    data = {name: logged[rows] for name, rows in built.log_rows.items()}
    extra = {}
    if "joint_state" in data:
        # [q, v] of an arm whose joints each have one position and one velocity.
        for joint in range(data["joint_state"].shape[0] // 2):
            extra[f"q{joint + 1}"] = data["joint_state"][joint]
    if "environment_parameters" in data:
        for index, name in enumerate(("mass_estimate", "stiffness_estimate", "damping_estimate")):
            extra[name] = data["environment_parameters"][index]
    for name in ("desired_force", "controller_phase", "measurement_fault", "push_force",
                 "occluded", "innovation_nis", "measurement_time", "supervisor_mode",
                 "force_offset", "clock_offset", "contact_scale"):
        if name in data:
            extra[name] = data[name][0]
    if "law_terms" in data:
        # The terms of the law's u (m/s^2), each as law_term_<name>.
        for index, name in enumerate(built.controller.law_term_names):
            extra[f"law_term_{name}"] = data["law_terms"][index]
    if "joint_torque" in data:
        for joint in range(data["joint_torque"].shape[0]):
            extra[f"tau{joint + 1}"] = data["joint_torque"][joint]
    if "tool_task_error" in data:
        # A spatial arm's probe: its distance across n from the target (m), its orientation's
        # error (rad); the joints held at their torque limit; the manipulability.
        extra["tool_tangential_error"] = data["tool_task_error"][0]
        extra["tool_orientation_error"] = data["tool_task_error"][1]
        extra["arm_saturation"] = data["arm_saturation"][0]
        extra["manipulability"] = data["manipulability"][0]
    if "position_measurement" in data:
        # The measurement the observer reads, along the normal from the rest position (m);
        # NaN where it is marked invalid.
        normal = np.asarray(s.contact_normal, dtype=float)
        offset = normal @ (data["position_measurement"]
                           - np.asarray(s.environment.nominal_position)[:, None])
        extra["z1_measured"] = np.where(data["measurement_valid"][0] >= 0.5, offset, np.nan)
    ledger = monitor.energy
    if ledger is not None and ledger.time:
        # The energy account on the log's samples (J, from the start of the run).
        for name, values in (("box_energy", ledger.energy),
                             ("energy_removed_by_tool", -np.asarray(ledger.contact_work)),
                             ("energy_removed_by_damper", ledger.damper_loss)):
            extra[name] = np.interp(time, ledger.time, values)
    environment, tool = data["environment_state"], data["tool_state"]
    if built.controller.lyapunov is not None:
        z = np.vstack([environment[:2], tool[:2]])
        extra["lyapunov"] = np.array([built.controller.lyapunov(z[:, i])
                                      for i in range(z.shape[1])])
    estimate = data["estimated_environment_state"]
    duration = float(context.get_time())
    return SimulationResult(
        time=time, z1=environment[0], z2=environment[1], z3=tool[0], z4=tool[1],
        contact_force=data["contact_force"][0], measured_force=data["measured_force"][0],
        z1_estimate=estimate[0], z2_estimate=estimate[1],
        damping_start_time=built.controller.start_time,
        stationary_force=built.controller.stationary_force,
        scenario_name=s.name, has_observer=built.observer is not None, extra=extra,
        contact=monitor.record, criteria=s.criteria,
        supervisor_trips=built.supervisor.trips(context), energy=monitor.energy,
        environment_mass=s.environment.masses[0], environment_stiffness=s.environment.stiffnesses[0],
        info={"wall_clock_time": elapsed, "real_time_factor": duration / elapsed,
              "integrator_steps": int(simulator.get_integrator().get_num_steps_taken())})
