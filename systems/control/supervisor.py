"""The safety supervisor: it sits between the controller and the tool, watches the measured contact
force and the observer's health, and on a fault switches the command to a safe mode that needs
neither the camera nor the environment's model.

- :class:`SupervisorParameters` (:mod:`.supervisor_parameters`): the limits, the health test,
  the safe modes and the resume (a scenario's ``supervisor`` block).
- :class:`ForceHoldLaw`, :class:`RetreatLaw`: the safe modes' laws, plain Python.
- :class:`SupervisorLogic`: the LeafSystem that decides, sampled on the force sensor's clock.
- :class:`SafetySupervisor`: the Diagram to put between a controller and a tool (and
  :func:`add_safety_supervisor`, the same systems added to a diagram being built): the logic, and
  a switch evaluated in C++ that passes the controller's command on until a trip and the safe
  mode's after, so that a run that never trips gets the controller's command exactly, and a
  continuous-time law is not slowed by a Python call at every integrator stage.

By default a trip latches, as a protective stop does: the safe mode holds until the end of the
run. With ``resume_after`` it hands the tool back to the controller once it has been calm that
long (a protective stop whose cause has cleared, restarted automatically), a limited number of
times. Each trip is recorded with its time, its cause and when it resumed
(:meth:`SupervisorLogic.trips`).
"""

import math
from dataclasses import dataclass

import numpy as np
from pydrake.symbolic import MakeVectorVariable, if_then_else
from pydrake.systems.framework import (Diagram, DiagramBuilder, EventStatus,
                                       LeafSystem)
from pydrake.systems.primitives import Multiplexer

from active_damping.systems.control.supervisor_parameters import (
    FORCE_HOLD, MAX_RESUMES, NORMAL, RETREAT, SAFE_MODES, SupervisorParameters)
from active_damping.systems.estimation.filter_state import NIS_HISTORY
from active_damping.systems.parts import named
from active_damping.systems.parameters import require_non_negative, require_positive
from active_damping.systems.symbolic import symbolic_function

# The causes of a trip, by code.
CAUSES = {1: "max_force", 2: "innovation", 3: "no_frames", 4: "max_force_in_safe_mode",
          5: "max_speed"}
_CODES = {name: code for code, name in CAUSES.items()}
# The logic's memory: the retreat's target z3, the time above max_force in force hold, whether
# the force has fallen below it in force hold, the instant since which the safe mode has been
# calm (for a resume), the resumes so far, then the trips (time, cause, value, resumed at).
_TARGET, _ABOVE, _FELL, _CALM, _RESUMES = range(5)
_FIRST_TRIP = 5
_TRIP_WIDTH = 4
# The trips the logic remembers: the first one and an escalation, for each resume too.
_TRIPS = 2 * (MAX_RESUMES + 1)
# What an update that changes nothing returns (one object for all of them).
_NOTHING = EventStatus.DidNothing()


class ForceHoldLaw:
    """Holds the contact force at ``force`` (N) on the force sensor alone: the tool's speed along
    the normal follows ``gain * (force - f_m)`` (m/s per N), closing in at ``speed`` (m/s) and
    yielding at ``yield_speed`` at most, through a velocity loop u = ``velocity_gain`` (v_d - z4);
    above ``limit`` (N) it yields at ``yield_speed`` outright, faster than the workpiece can
    follow. Out of contact (no force) it closes in at ``speed``; a push on the workpiece makes it
    yield."""

    def __init__(self, force, gain, speed, velocity_gain, yield_speed=None, limit=np.inf):
        self.force = require_non_negative("hold_force", force)
        self.gain = require_positive("hold_gain", gain)
        self.speed = require_positive("hold_speed", speed)
        self.yield_speed = require_positive("yield_speed",
                                            speed if yield_speed is None else yield_speed)
        self.velocity_gain = require_positive("velocity_gain", velocity_gain)
        self.limit = float(limit)

    def velocity(self, measured_force):
        force = float(measured_force)
        if force <= 0.0:
            return self.speed if self.force > 0.0 else 0.0
        if not force <= self.limit:          # above it, or not a number
            return -self.yield_speed
        return float(np.clip(self.gain * (self.force - force), -self.yield_speed, self.speed))

    def control(self, z4, measured_force):
        return self.velocity_gain * (self.velocity(measured_force) - z4)


class RetreatLaw:
    """Backs the tool away from the surface to ``target`` (a z3, m) at ``speed`` (m/s) at most and
    holds it there: v_d = clip(velocity_gain / 4 (target - z3), -speed, speed) and u =
    ``velocity_gain`` (v_d - z4) (critically damped about the target). Touched on the way or
    there (a measured force above zero), it yields at ``yield_speed``: a box still swinging
    cannot press on it."""

    def __init__(self, speed, velocity_gain, yield_speed=None):
        self.speed = require_positive("retreat_speed", speed)
        self.velocity_gain = require_positive("velocity_gain", velocity_gain)
        self.yield_speed = require_positive("yield_speed",
                                            speed if yield_speed is None else yield_speed)

    def velocity(self, z3, target, measured_force=0.0):
        if not measured_force <= 0.0:        # touched, or a reading that is not a number
            return -self.yield_speed
        return float(np.clip(0.25 * self.velocity_gain * (target - z3), -self.speed, self.speed))

    def control(self, z3, z4, target, measured_force=0.0):
        return self.velocity_gain * (self.velocity(z3, target, measured_force) - z4)


class SupervisorLogic(LeafSystem):
    """Decides when the command must leave the controller, and what it becomes.

    .. pydrake_system::

        name: SupervisorLogic
        input_ports:
        - watched
        - recent_nis
        - last_fusion_time
        output_ports:
        - safe_command
        - mode
        - settled

    A periodic update every ``period`` (the force sensor's) reads ``watched``: [measured force
    (the sample of that instant), z3, z4, mode, settled], the last two being its own ``mode``
    and ``settled`` outputs fed back (:func:`add_safety_supervisor` wires them; ``settled``,
    followed with ``resume_after`` only: NaN while the force is outside a tenth of the hold
    force either side, the instant it came inside, inf once it has stayed inside for
    ``resume_after``), so an update that finds nothing wrong reads one
    port and leaves the state as it is; one every ``health_period`` (the
    camera's), from ``start_time`` on, reads the observer's ``recent_nis`` (newest first,
    NaN-padded) and ``last_fusion_time`` (the capture time of its newest fused frame, NaN before
    the first). The health ports exist only with ``health=True``. A trip (the force above
    ``max_force``; the tool's speed above ``max_speed``; ``nis_fraction`` of the last ``nis_window`` NIS above ``nis_threshold``; no
    frame fused for ``max_frame_age``) switches ``mode`` from 0 (normal) to the safe mode's, 1
    (force hold) or 2 (retreat), and sets ``safe_command`` to the safe mode's law, computed from
    then on at every update. In force hold, a force above ``max_force`` for ``escalate_after``
    escalates to the retreat. ``safe_command`` and ``mode`` are the state itself (evaluated in
    C++).
    """

    def __init__(self, parameters: SupervisorParameters, period, start_time=0.0, hold_force=0.0,
                 health=False, health_period=0.04):
        super().__init__()
        self.parameters = p = parameters.validate()
        self.period = require_positive("period", period)
        self.start_time = float(start_time)
        self.hold = ForceHoldLaw(p.hold_force if p.hold_force is not None else hold_force,
                                 p.hold_gain, p.hold_speed, p.velocity_gain, p.yield_speed,
                                 limit=p.max_force)
        self.retreat = RetreatLaw(p.retreat_speed, p.velocity_gain, p.yield_speed)
        # One input read once per update: [measured force, z3, z4, mode, settled], the mode and
        # whether the task has settled its own outputs fed back (see add_safety_supervisor), so
        # that an update that finds nothing wrong costs one read. ``settled``: NaN while the
        # force is outside a tenth of the hold force either side, the instant it came inside,
        # and inf once it has stayed there for resume_after (since the start or the last
        # resume).
        self._watched = self.DeclareVectorInputPort("watched", 5)
        self._safe = self.DeclareDiscreteState([0.0])
        self._mode = self.DeclareDiscreteState([NORMAL])
        self._settled = self.DeclareDiscreteState([np.nan])
        self._band = 0.1 * self.hold.force
        # See _TARGET ... _FIRST_TRIP.
        self._memory = self.DeclareDiscreteState(np.concatenate(
            [[np.nan, 0.0, 0.0, np.nan, 0.0], np.full(_TRIP_WIDTH * _TRIPS, np.nan)]))
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._watch_force)
        self._health = bool(health) and (p.nis_window is not None or p.max_frame_age is not None)
        if health:
            self._recent_nis = self.DeclareVectorInputPort("recent_nis", NIS_HISTORY)
            self._last_fusion_time = self.DeclareVectorInputPort("last_fusion_time", 1)
        if self._health:
            self.DeclarePeriodicDiscreteUpdateEvent(
                require_positive("health_period", health_period), 0.0, self._watch_health)
        self._outputs = list(map(self.DeclareStateOutputPort, ("safe_command", "mode", "settled"),
                                 (self._safe, self._mode, self._settled)))

    def get_watched_input_port(self):
        return self._watched

    def get_recent_nis_input_port(self):
        return self._recent_nis

    def get_last_fusion_time_input_port(self):
        return self._last_fusion_time

    def get_safe_command_output_port(self):
        return self._outputs[0]

    def get_mode_output_port(self):
        return self._outputs[1]

    def mode(self, context):
        return context.get_discrete_state(self._mode).GetAtIndex(0)

    def trips(self, context):
        """The trips so far: [{"time", "cause", "value"}] (value: the force in N, the fraction of
        recent frames far from the estimate, or the age of the newest fused frame in s), and
        ``"resumed"``, the time the command went back to the controller, for a trip whose safe
        mode resumed."""
        memory = context.get_discrete_state(self._memory).get_value()
        out = []
        for index in range(_TRIPS):
            start = _FIRST_TRIP + _TRIP_WIDTH * index
            time, code, value, resumed = memory[start:start + _TRIP_WIDTH]
            if np.isfinite(time):
                trip = {"time": float(time), "cause": CAUSES[int(code)], "value": float(value)}
                if np.isfinite(resumed):
                    trip["resumed"] = float(resumed)
                out.append(trip)
        return out

    def health_failure(self, time, recent_nis, last_fusion_time):
        """(cause, value) of the health test failing at ``time``, or None."""
        p = self.parameters
        if p.nis_window is not None:
            window = recent_nis[:p.nis_window].tolist()
            # NaN: fewer frames than the window so far; no verdict until it is full.
            if all(value == value for value in window):
                fraction = sum(1 for value in window if value > p.nis_threshold) / len(window)
                if fraction >= p.nis_fraction - 1e-12:
                    return "innovation", fraction
        if p.max_frame_age is not None:
            newest = float(last_fusion_time)
            age = time - (newest if newest == newest else 0.0)
            if age > p.max_frame_age:
                return "no_frames", age
        return None

    def _safe_command(self, context, mode, memory, force):
        z3, z4 = self._watched.Eval(context).tolist()[1:3]
        if mode == RETREAT:
            # The target: retreat_distance back from where the tool was when it tripped, or from
            # where a swinging box pushed it since.
            target = z3 - self.parameters.retreat_distance
            if not np.isfinite(memory[_TARGET]) or (force > 0.0 and target < memory[_TARGET]):
                memory[_TARGET] = target
            return self.retreat.control(z3, z4, memory[_TARGET], force)
        return self.hold.control(z4, force)

    def _trip(self, context, state, memory, mode, cause, value):
        index = next((i for i in range(_TRIPS)
                      if not np.isfinite(memory[_FIRST_TRIP + _TRIP_WIDTH * i])), None)
        if index is not None:
            start = _FIRST_TRIP + _TRIP_WIDTH * index
            memory[start:start + 3] = (context.get_time(), _CODES[cause], value)
        memory[_CALM] = context.get_time()
        state.get_mutable_vector(self._mode).SetAtIndex(0, mode)
        force = float(self._watched.Eval(context)[0])
        state.get_mutable_vector(self._safe).SetAtIndex(
            0, self._safe_command(context, mode, memory, force))
        state.get_mutable_vector(self._memory).SetFromVector(memory)

    # At an instant where both run, the force watch (declared first) runs first, on the mode
    # before the update; the health watch reads the mode and the memory from the update in
    # progress, so it sees what the force watch decided.
    def _watch_force(self, context, state):
        force, _, z4, mode, settled = self._watched.Eval(context).tolist()
        p = self.parameters
        if mode == NORMAL:
            changed = (p.resume_after is not None and settled != math.inf and self._band > 0.0
                       and self._settle(context, state, force, settled))
            # A reading that is not a number is no reading: the force is unknown, so stop.
            if not force <= p.max_force:
                memory = state.get_vector(self._memory).get_value().copy()
                self._trip(context, state, memory, SAFE_MODES[p.safe_mode], "max_force", force)
                return EventStatus.Succeeded()
            if p.max_speed is not None and not abs(z4) <= p.max_speed:
                memory = state.get_vector(self._memory).get_value().copy()
                self._trip(context, state, memory, SAFE_MODES[p.safe_mode], "max_speed",
                           abs(z4))
                return EventStatus.Succeeded()
            # Nothing else changed: the state stays as it is.
            return EventStatus.Succeeded() if changed else _NOTHING
        memory = state.get_vector(self._memory).get_value().copy()
        above = not force <= p.max_force
        if mode == FORCE_HOLD:
            memory[_ABOVE] = memory[_ABOVE] + self.period if above else 0.0
            # The force hold cannot hold the force: above the limit for escalate_after, or above
            # it again once it had fallen below (a box swinging back at the tool).
            if memory[_ABOVE] > p.escalate_after + 1e-9 or (above and memory[_FELL]):
                self._trip(context, state, memory, RETREAT, "max_force_in_safe_mode", force)
                return EventStatus.Succeeded()
            memory[_FELL] = memory[_FELL] or float(not above)
        if (p.resume_after is not None and memory[_RESUMES] < p.max_resumes
                and settled == math.inf):
            time = context.get_time()
            if above:
                memory[_CALM] = time
            elif time - memory[_CALM] >= p.resume_after - 1e-9:
                self._resume(state, memory, time)
                return EventStatus.Succeeded()
        state.get_mutable_vector(self._safe).SetAtIndex(
            0, self._safe_command(context, mode, memory, force))
        state.get_mutable_vector(self._memory).SetFromVector(memory)
        return EventStatus.Succeeded()

    def _settle(self, context, state, force, settled):
        """Follows whether the task has settled (see ``settled``); whether it wrote the state."""
        inside = abs(force - self.hold.force) <= self._band
        if settled != settled:
            if not inside:
                return False
            value = context.get_time()
        elif not inside:
            value = math.nan
        elif context.get_time() - settled >= self.parameters.resume_after - 1e-9:
            value = math.inf
        else:
            return False
        state.get_mutable_vector(self._settled).SetAtIndex(0, value)
        return True

    def _resume(self, state, memory, time):
        """The command back to the controller: the mode normal, the safe mode's memory cleared,
        the resume counted and recorded on the last trip."""
        last = max(i for i in range(_TRIPS)
                   if np.isfinite(memory[_FIRST_TRIP + _TRIP_WIDTH * i]))
        memory[_FIRST_TRIP + _TRIP_WIDTH * last + 3] = time
        memory[_TARGET], memory[_ABOVE], memory[_FELL] = np.nan, 0.0, 0.0
        memory[_RESUMES] += 1
        state.get_mutable_vector(self._mode).SetAtIndex(0, NORMAL)
        state.get_mutable_vector(self._safe).SetAtIndex(0, 0.0)
        # The controller must settle the task again before another trip may resume.
        state.get_mutable_vector(self._settled).SetAtIndex(0, np.nan)
        state.get_mutable_vector(self._memory).SetFromVector(memory)

    def _watch_health(self, context, state):
        time = context.get_time()
        if time < self.start_time - 1e-9:
            return _NOTHING
        normal = state.get_vector(self._mode).GetAtIndex(0) == NORMAL
        if not normal and self.parameters.resume_after is None:
            return _NOTHING
        failure = self.health_failure(time, self._recent_nis.Eval(context),
                                      self._last_fusion_time.Eval(context)[0])
        if failure is None:
            return _NOTHING
        memory = state.get_vector(self._memory).get_value().copy()
        if not normal:
            # In the safe mode a failing test is not calm: a resume waits for it to pass.
            memory[_CALM] = time
            state.get_mutable_vector(self._memory).SetFromVector(memory)
            return EventStatus.Succeeded()
        self._trip(context, state, memory, SAFE_MODES[self.parameters.safe_mode], *failure)
        return EventStatus.Succeeded()


@dataclass
class SupervisorPorts:
    """What :func:`add_safety_supervisor` added: the logic, and the ports to connect (the inputs
    ``command``, ``measured_force``, ``tool_state`` and, with health, ``recent_nis`` and
    ``last_fusion_time``; the outputs ``tool_acceleration`` and ``mode``)."""

    logic: SupervisorLogic
    command: object
    measured_force: object
    tool_state: object
    tool_acceleration: object
    mode: object
    recent_nis: object = None
    last_fusion_time: object = None

    def trips(self, root_context):
        """:meth:`SupervisorLogic.trips` in the root context of the diagram holding it."""
        return self.logic.trips(self.logic.GetMyContextFromRoot(root_context))


def add_safety_supervisor(builder, parameters: SupervisorParameters, period, start_time=0.0,
                          hold_force=0.0, health=False, health_period=0.04,
                          prefix="supervisor") -> SupervisorPorts:
    """Adds the supervisor's systems to ``builder`` itself (no Diagram of their own: each level of
    Diagram costs every integrator stage a little): :class:`SupervisorLogic`, the Multiplexer of
    what it watches (its own mode fed back among them), and the switch of the command, the
    C++ function u = command while the mode is normal, the safe command after (the other is not
    evaluated into the result: a command that is not a number after a trip is not passed on)."""
    logic = builder.AddNamedSystem(named(prefix, "logic"), SupervisorLogic(
        parameters, period, start_time, hold_force, health, health_period))
    watched = builder.AddNamedSystem(named(prefix, "watched"), Multiplexer([1, 2, 1, 1]))
    builder.Connect(logic.GetOutputPort("mode"), watched.get_input_port(2))
    builder.Connect(logic.GetOutputPort("settled"), watched.get_input_port(3))
    builder.Connect(watched.get_output_port(), logic.GetInputPort("watched"))
    command, safe, mode = MakeVectorVariable(3, "u")
    switched = builder.AddNamedSystem(named(prefix, "switched"), Multiplexer(3))
    switch = builder.AddNamedSystem(named(prefix, "switch"), symbolic_function(
        [command, safe, mode], [if_then_else(mode == NORMAL, command, safe)]))
    builder.Connect(logic.GetOutputPort("safe_command"), switched.get_input_port(1))
    builder.Connect(logic.GetOutputPort("mode"), switched.get_input_port(2))
    builder.Connect(switched.get_output_port(), switch.get_input_port())
    command = switched.get_input_port(0)
    return SupervisorPorts(
        logic, command, watched.get_input_port(0), watched.get_input_port(1),
        switch.get_output_port(), logic.GetOutputPort("mode"),
        logic.GetInputPort("recent_nis") if health else None,
        logic.GetInputPort("last_fusion_time") if health else None)


class SafetySupervisor(Diagram):
    """The supervisor between a controller and a tool as one Diagram (what
    :func:`add_safety_supervisor` adds, with its ports exported): :class:`SupervisorLogic` and the
    switch of the command: the controller's command exactly until a trip, the safe mode's
    after.

    .. pydrake_system::

        name: SafetySupervisor
        input_ports:
        - command
        - measured_force
        - tool_state
        - recent_nis
        - last_fusion_time
        output_ports:
        - tool_acceleration
        - mode

    The health ports exist with ``health=True`` (an observer to watch); see
    :class:`SupervisorLogic` for the arguments.
    """

    def __init__(self, parameters: SupervisorParameters, period, start_time=0.0, hold_force=0.0,
                 health=False, health_period=0.04):
        super().__init__()
        builder = DiagramBuilder()
        ports = add_safety_supervisor(builder, parameters, period, start_time, hold_force,
                                      health, health_period, prefix="")
        for name in ("command", "measured_force", "tool_state") + (
                ("recent_nis", "last_fusion_time") if health else ()):
            builder.ExportInput(getattr(ports, name), name)
        builder.ExportOutput(ports.tool_acceleration, "tool_acceleration")
        builder.ExportOutput(ports.mode, "mode")
        builder.BuildInto(self)
        self.logic = ports.logic

    def trips(self, root_context):
        """:meth:`SupervisorLogic.trips` in a root context of a diagram holding this one."""
        return self.logic.trips(self.logic.GetMyContextFromRoot(root_context))

    def get_command_input_port(self):
        return self.GetInputPort("command")

    def get_measured_force_input_port(self):
        return self.GetInputPort("measured_force")

    def get_tool_state_input_port(self):
        return self.GetInputPort("tool_state")

    def get_recent_nis_input_port(self):
        return self.GetInputPort("recent_nis")

    def get_last_fusion_time_input_port(self):
        return self.GetInputPort("last_fusion_time")

    def mode(self, root_context):
        """The mode (0 normal, 1 force hold, 2 retreat) in a root context holding this one."""
        return self.logic.mode(self.logic.GetMyContextFromRoot(root_context))

    def get_tool_acceleration_output_port(self):
        return self.GetOutputPort("tool_acceleration")

    def get_mode_output_port(self):
        return self.GetOutputPort("mode")
