"""What a run watches at every integrator step: the contact, the sane envelope and the progress.

:class:`RunMonitor` is given to ``Simulator.set_monitor``, which calls it after initialisation and
after every integration step. It reads the diagram's exported ``contact_force`` and
``environment_state`` outputs, so its figures do not depend on how often the log samples:

- the peak contact force and when it happened, over every step;
- the contacts and losses of contact (a loss: the force returns to zero after being positive),
  counted on every step, so a loss shorter than the log period counts;
- the time the force spends above ``force_limit`` (the supervisor's ``max_force``), summed over
  the steps that end above it;
- divergence: a workpiece more than ``max_displacement`` from rest, a force above ``max_force``
  or a number that is not finite (in the force or the box's state: the force depends on the
  tool's) stops the run early (``EventStatus.ReachedTermination``) and
  says which signal left the envelope;
- the energy account of the environment (:class:`EnergyLedger`), when given its chain: its
  mechanical energy, the work the contact force does on it and the energy its dampers take out,
  integrated over every step (the trapezoidal rule on the step's ends; a continuous state would
  join the integrator's error control and move every step of the run);
- a progress bar (tqdm) while the run advances, when asked for.
"""

import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import EventStatus

# The sane envelope of a contact transition: beyond it the run has diverged.
MAX_DISPLACEMENT = 0.2    # m, the workpiece from rest
MAX_FORCE = 1.0e4         # N


@dataclass
class ContactRecord:
    """The contact as seen at every integrator step."""

    peak_force: float = 0.0
    peak_time: float = None
    first_contact_time: float = None
    contact_losses: int = 0
    steps: int = 0
    in_contact: bool = False
    diverged: bool = False
    diverged_signal: str = None
    diverged_time: float = None
    contact_intervals: list = field(default_factory=list)
    time_above_limit: float = 0.0
    last_time: float = None


# The energy account's columns, one entry per step (EnergyLedger's attributes of these names).
_ACCOUNT = ("time", "energy", "contact_work", "damper_loss", "other_work", "friction_work")


class EnergyLedger:
    """The environment's energy at every integrator step: E (kinetic and elastic, J), the work
    the contact force has done on it and the energy its dampers have taken out (J, from the start;
    the trapezoidal rule over the steps), and the work of any other force on it (a push: the
    diagram's ``push_force`` output, piecewise constant between events; the Simulator applies an
    event's update at the start of the next step and calls the monitor at a step's end, so the
    value seen at a step's end is the one that acted during it, and its work over the step is
    that value times the step's displacement: exact).

    The monitor hands it each step's values (:meth:`add`); the account is summed once, when it
    is first read (``time``, ``energy``, ``contact_work``, ``damper_loss``, ``other_work``: one
    entry per step, a step at the time of the one before left out), in the same order of
    operations as a sum kept step by step.

    On a multibody plant (``plant_energy``: the port of
    :class:`active_damping.systems.plant.multibody_signals.WorkpieceEnergy`) the energy and the
    damping's power are the plant's (its bodies, gravity, springs and the tilting mount's bushing);
    with Drake's contact in the plant (``contact_in_plant``) so are the contact's normal power and
    its friction's (``friction_work``, 0 elsewhere), else the contact's work is the law's force
    times the pressed point's velocity along the normal."""

    def __init__(self, model, state=None, plant_energy=None, contact_in_plant=False):
        self.model = model
        # The chain's state output port, read for a chain of more than one mass.
        self._state = state
        self._plant_energy = plant_energy
        self.contact_in_plant = bool(contact_in_plant)
        # One lumped mass (the usual case): the contact point's state is the whole state.
        self._single = None
        if self.model.num_masses == 1 and plant_energy is None:
            self._single = (float(self.model.masses[0]), float(self.model.stiffnesses[0]),
                            float(self.model.dampings[0]))
        self._steps = []        # (t, z1, z2, contact force, other force) per step
        self._states = []       # the chain's state (or the plant's energy and powers) per step
        self._summed = None

    def add(self, root_context, t, z1, z2, contact_force, other_force):
        self._steps.append((t, z1, z2, contact_force, other_force))
        if self._plant_energy is not None:
            self._states.append(np.array(self._plant_energy.Eval(
                self._plant_energy.get_system().GetMyContextFromRoot(root_context))))
        elif self._single is None:
            self._states.append(np.array(self._state.Eval(
                self._state.get_system().GetMyContextFromRoot(root_context))))
        self._summed = None

    def _account(self):
        if self._summed is not None and self._summed[0] == len(self._steps):
            return self._summed[1]
        if not self._steps:
            account = {name: [] for name in _ACCOUNT}
            self._summed = (0, account)
            return account
        t, z1, z2, force, other = (np.array(column) for column in zip(*self._steps))
        friction = np.zeros_like(t)
        if self._single is not None:
            m, k, d = self._single
            energy = 0.5 * m * z2 * z2 + 0.5 * k * z1 * z1
            damper, contact = d * z2 * z2, force * z2
        elif self._plant_energy is not None:
            energy, damper, normal, tangential = np.array(self._states).T
            contact = normal if self.contact_in_plant else force * z2
            if self.contact_in_plant:
                friction = tangential
        else:
            energy = np.array([self.model.energy(state) for state in self._states])
            damper = np.array([self.model.damper_power(state) for state in self._states])
            contact = force * np.array([float(state[1]) for state in self._states])
        # A step at the time of the one before adds nothing: left out.
        keep = np.concatenate([[True], t[1:] > t[:-1]])
        t, z1, energy, damper, contact, friction, other = (
            values[keep] for values in (t, z1, energy, damper, contact, friction, other))
        step = 0.5 * (t[1:] - t[:-1])
        # Sequential sums from 0 (np.cumsum adds in order), as the step-by-step account did.
        def running(increments):
            return np.concatenate([[0.0], np.cumsum(increments)]).tolist()
        account = {"time": t.tolist(), "energy": energy.tolist(),
                   "contact_work": running(step * (contact[1:] + contact[:-1])),
                   "damper_loss": running(step * (damper[1:] + damper[:-1])),
                   "other_work": running(other[1:] * (z1[1:] - z1[:-1])),
                   "friction_work": running(step * (friction[1:] + friction[:-1]))}
        self._summed = (len(self._steps), account)
        return account

    time, energy, contact_work, damper_loss, other_work, friction_work = (
        property(lambda self, name=name: self._account()[name]) for name in _ACCOUNT)


class RunMonitor:
    """Called by the Simulator after every step; see the module docstring. Each step it reads
    the signals once and checks the envelope; the contact record (``record``) and the energy
    account (``energy``) are made from the steps' values when first read."""

    def __init__(self, diagram, duration, progress=False, max_displacement=MAX_DISPLACEMENT,
                 max_force=MAX_FORCE, force_limit=math.inf, environment=None):
        self._diagram = diagram
        self._force = diagram.GetOutputPort("contact_force")
        self._environment = diagram.GetOutputPort("environment_state")
        self._push = diagram.GetOutputPort("push_force") if diagram.HasOutputPort(
            "push_force") else None
        self.duration = float(duration)
        self.max_displacement = float(max_displacement)
        self.max_force = float(max_force)
        self.force_limit = float(force_limit)
        self._record = ContactRecord()
        self._steps = []          # (t, force) per step
        self._counted = 0
        # ``environment``: the environment's Ports (its model and its state output).
        self._energy = None if environment is None else EnergyLedger(
            environment.model, environment.outputs["state"],
            plant_energy=environment.outputs.get("energy"),
            contact_in_plant="sensor_force" in environment.outputs)
        self._bar = None
        if progress:
            from tqdm import tqdm
            # disable=None: no bar outside a terminal (a log file gets no frames).
            self._bar = tqdm(total=round(self.duration, 6), unit="s sim", leave=True,
                             disable=None,
                             bar_format="{l_bar}{bar}| {n:.2f}/{total:.2f} s sim "
                                        "[{elapsed}<{remaining}]")
        self._shown = 0.0

    def __call__(self, context):
        t = context.get_time()
        (force,) = self._force.Eval(context).tolist()
        z1, z2 = self._environment.Eval(context).tolist()
        other = 0.0 if self._push is None else self._push.Eval(context).tolist()[0]
        self._steps.append((t, force))
        if self._energy is not None:
            self._energy.add(context, t, z1, z2, force, other)
        if self._bar is not None and (t - self._shown >= 0.01 * self.duration
                                      or t >= self.duration):
            # The bar is set to the simulated time, not stepped by increments that round: it ends
            # at its total, never past it.
            self._bar.n = min(round(t, 6), self._bar.total)
            self._bar.refresh()
            self._shown = t
        # Inside the envelope (every comparison with a number that is not one is false):
        if (force <= self.max_force and force > -math.inf and abs(z1) <= self.max_displacement
                and z2 - z2 == 0.0):
            return EventStatus.Succeeded()
        signal = self._left_envelope(force, z1, z2)
        record = self._record
        record.diverged, record.diverged_signal, record.diverged_time = True, signal, t
        return EventStatus.ReachedTermination(
            self._diagram, f"{signal} left the sane envelope at t = {t:.4f} s")

    @property
    def record(self) -> ContactRecord:
        """The contact as seen at every step so far."""
        if self._counted != len(self._steps):
            self._count()
        return self._record

    @property
    def energy(self):
        """The energy account (:class:`EnergyLedger`), or None without the environment."""
        return self._energy

    def _count(self):
        record = self._record
        if not self._steps:
            return
        t, force = (np.array(column) for column in zip(*self._steps))
        record.steps = t.size
        record.last_time = float(t[-1])
        touching = force > 0.0
        if touching.any():
            peak = force[touching].max()
            index = int(np.flatnonzero(touching & (force == peak))[0])
            record.peak_force, record.peak_time = float(peak), float(t[index])
        else:
            record.peak_force, record.peak_time = 0.0, None
        before = np.concatenate([[False], touching[:-1]])
        starts = np.flatnonzero(touching & ~before)
        ends = np.flatnonzero(~touching & before)
        record.contact_intervals = [[float(t[i]), None] for i in starts]
        for interval, end in zip(record.contact_intervals, ends):
            interval[1] = float(t[end])
        record.first_contact_time = float(t[starts[0]]) if starts.size else None
        record.contact_losses = int(ends.size)
        record.in_contact = bool(touching[-1])
        # Summed step by step, in order, as the steps came.
        above = 0.0
        for index in np.flatnonzero(force[1:] > self.force_limit) + 1:
            above += t[index] - t[index - 1]
        record.time_above_limit = float(above)
        self._counted = t.size

    def _left_envelope(self, force, z1, z2):
        if not math.isfinite(force):
            return "contact_force"
        if not math.isfinite(z1):
            return "z1"
        if not math.isfinite(z2):
            return "z2"
        if abs(z1) > self.max_displacement:
            return "z1"
        if force > self.max_force:
            return "contact_force"
        return None

    def close(self):
        if self._bar is not None:
            if self.record.last_time is not None and self.record.last_time >= self.duration - 1e-9:
                self._bar.n = self._bar.total
                self._bar.refresh()
            self._bar.close()
            self._bar = None
