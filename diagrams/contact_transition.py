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
from pydrake.systems.analysis import ResetIntegratorFromFlags, Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from diagrams.results import SimulationResult
from diagrams.scenario import ContactConfig, Scenario, contact_stiffness_scale
from systems.contact import ContactForce, HertzContact, LinearContact, SmoothLinearContact
from systems.controller import FullStateBacksteppingController, HoverLaw
from systems.damping import DampingFunction
from systems.environment import LumpedMassEnvironment
from systems.tool import DoubleIntegratorTool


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
                           saturation_blend=d.saturation_blend, two_sided=d.two_sided)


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

    def set_initial_conditions(self, context):
        """Puts the scenario's initial environment and tool states into a diagram context."""
        s = self.scenario
        self.environment.set_initial_state(
            self.environment.GetMyMutableContextFromRoot(context), s.environment.initial_state)
        self.tool.set_initial_state(self.tool.GetMyMutableContextFromRoot(context),
                                    [s.tool.initial_z3, s.tool.initial_z4])


def build_diagram(scenario: Scenario) -> ContactTransitionDiagram:
    """Wires the scenario's systems into a Diagram."""
    s = scenario
    builder = DiagramBuilder()
    e = s.environment
    environment = builder.AddNamedSystem(
        "environment", LumpedMassEnvironment(e.masses, e.stiffnesses, e.dampings))
    contact = builder.AddNamedSystem("contact", ContactForce(make_contact_model(s.contact)))
    tool = builder.AddNamedSystem("tool", DoubleIntegratorTool())
    environment_state = environment.get_contact_point_state_output_port()
    tool_state = tool.get_state_output_port()
    builder.Connect(environment_state, contact.get_environment_state_input_port())
    builder.Connect(tool_state, contact.get_tool_state_input_port())
    builder.Connect(contact.get_contact_force_output_port(),
                    environment.get_contact_force_input_port())

    c = s.controller
    m = s.model
    start_time = c.start_time
    if c.kind == "full_state":
        controller = builder.AddNamedSystem("controller", FullStateBacksteppingController(
            m.mass, m.stiffness, m.damping, make_contact_model(m.contact),
            make_damping_function(s), k3=c.k3, k4=c.k4, p3=c.p3, p4=c.p4,
            start_time=start_time, hover=make_hover_law(s)))
    elif c.kind == "none":
        controller = builder.AddNamedSystem("controller", FullStateBacksteppingController(
            m.mass, m.stiffness, m.damping, make_contact_model(m.contact),
            make_damping_function(s), k3=c.k3, k4=c.k4, p3=c.p3, p4=c.p4,
            start_time=np.inf, hover=make_hover_law(s)))
    else:
        raise NotImplementedError(f"controller.kind {c.kind!r} is not available in this diagram")
    builder.Connect(environment_state, controller.get_environment_state_input_port())
    builder.Connect(tool_state, controller.get_tool_state_input_port())
    builder.Connect(controller.get_tool_acceleration_output_port(),
                    tool.get_acceleration_input_port())

    period = s.simulation.log_period
    loggers = {
        "environment": LogVectorOutput(environment_state, builder, period),
        "tool": LogVectorOutput(tool_state, builder, period),
        "contact_force": LogVectorOutput(contact.get_contact_force_output_port(), builder,
                                         period),
    }
    for name, logger in loggers.items():
        logger.set_name(f"log_{name}")
    diagram = builder.Build()
    diagram.set_name(f"contact_transition_{s.name}")
    return ContactTransitionDiagram(s, diagram, environment, tool, controller, loggers)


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


def _logged(logger, context):
    log = logger.FindLog(context)
    return log.sample_times(), log.data()


def simulate(scenario: Scenario, meshcat=None, progress=False,
             built: ContactTransitionDiagram | None = None) -> SimulationResult:
    """Simulates the scenario from its initial conditions to ``simulation.duration``."""
    built = built or build_diagram(scenario)
    s = built.scenario
    simulator = Simulator(built.diagram)
    context = simulator.get_mutable_context()
    built.set_initial_conditions(context)
    ResetIntegratorFromFlags(simulator, s.simulation.integrator, s.simulation.max_step)
    integrator = simulator.get_mutable_integrator()
    integrator.set_target_accuracy(s.simulation.accuracy)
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

    time, environment = _logged(built.loggers["environment"], context)
    _, tool = _logged(built.loggers["tool"], context)
    _, force = _logged(built.loggers["contact_force"], context)
    extra = {}
    if isinstance(built.controller, FullStateBacksteppingController):
        z = np.vstack([environment[:2], tool[:2]])
        extra["lyapunov"] = np.array([built.controller.lyapunov(z[:, i]) for i in range(z.shape[1])])
    start = s.controller.start_time if s.controller.kind != "none" else float("inf")
    return SimulationResult(
        time=time, z1=environment[0], z2=environment[1], z3=tool[0], z4=tool[1],
        contact_force=force[0], measured_force=force[0].copy(),
        z1_estimate=environment[0].copy(), z2_estimate=environment[1].copy(),
        damping_start_time=start, stationary_force=0.0, scenario_name=s.name, extra=extra,
        info={"wall_clock_time": elapsed, "real_time_factor": s.simulation.duration / elapsed,
              "integrator_steps": int(integrator.get_num_steps_taken())})
