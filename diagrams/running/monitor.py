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


class EnergyLedger:
    """The environment's energy at every integrator step: E (kinetic and elastic, J), the work
    the contact force has done on it and the energy its dampers have taken out (J, from the start;
    the trapezoidal rule over the steps), and the work of any other force on it (a push: the
    diagram's ``push_force`` output, piecewise constant between events; the Simulator applies an
    event's update at the start of the next step and calls the monitor at a step's end, so the
    value seen at a step's end is the one that acted during it, and its work over the step is
    that value times the step's displacement: exact)."""

    def __init__(self, diagram, environment):
        self.model = environment.model
        self._environment = environment
        self._state = environment.get_state_output_port()
        self._push = diagram.GetOutputPort("push_force") if diagram.HasOutputPort(
            "push_force") else None
        # One mass (the usual case): the contact point's state is the whole state, in floats.
        self._single = None
        if self.model.num_masses == 1:
            self._single = (float(self.model.masses[0]), float(self.model.stiffnesses[0]),
                            float(self.model.dampings[0]))
        self.time, self.energy, self.contact_work, self.damper_loss, self.other_work = \
            [], [], [], [], []
        self._last = None

    def __call__(self, root_context, t, z1, z2, contact_force):
        if self._single is not None:
            m, k, d = self._single
            energy, damper, v1 = 0.5 * m * z2 * z2 + 0.5 * k * z1 * z1, d * z2 * z2, z2
        else:
            state = self._state.Eval(self._environment.GetMyContextFromRoot(root_context))
            energy, damper, v1 = (self.model.energy(state), self.model.damper_power(state),
                                  float(state[1]))
        other = 0.0 if self._push is None else float(self._push.Eval(root_context)[0])
        powers = (contact_force * v1, damper, other, z1)
        if self._last is None:
            sums = (0.0, 0.0, 0.0)
        else:
            last_t, last_powers, last_sums = self._last
            if t <= last_t:
                return
            step = 0.5 * (t - last_t)
            sums = (last_sums[0] + step * (powers[0] + last_powers[0]),
                    last_sums[1] + step * (powers[1] + last_powers[1]),
                    last_sums[2] + powers[2] * (z1 - last_powers[3]))
        self._last = (t, powers, sums)
        self.time.append(t)
        self.energy.append(energy)
        self.contact_work.append(sums[0])
        self.damper_loss.append(sums[1])
        self.other_work.append(sums[2])


class RunMonitor:
    """Called by the Simulator after every step; see the module docstring."""

    def __init__(self, diagram, duration, progress=False, max_displacement=MAX_DISPLACEMENT,
                 max_force=MAX_FORCE, force_limit=math.inf, environment=None):
        self._diagram = diagram
        self._force = diagram.GetOutputPort("contact_force")
        self._environment = diagram.GetOutputPort("environment_state")
        self.duration = float(duration)
        self.max_displacement = float(max_displacement)
        self.max_force = float(max_force)
        self.force_limit = float(force_limit)
        self.record = ContactRecord()
        self.energy = None if environment is None else EnergyLedger(diagram, environment)
        self._bar = None
        if progress:
            from tqdm import tqdm
            self._bar = tqdm(total=round(self.duration, 6), unit="s sim", leave=True,
                             bar_format="{l_bar}{bar}| {n:.2f}/{total:.2f} s sim "
                                        "[{elapsed}<{remaining}]")
        self._shown = 0.0

    def __call__(self, context):
        record = self.record
        t = context.get_time()
        force = float(self._force.Eval(context)[0])
        z1, z2 = self._environment.Eval(context).tolist()
        record.steps += 1
        if force > self.force_limit and record.last_time is not None:
            record.time_above_limit += t - record.last_time
        record.last_time = t
        if force > record.peak_force:
            record.peak_force, record.peak_time = force, t
        touching = force > 0.0
        if touching and not record.in_contact:
            if record.first_contact_time is None:
                record.first_contact_time = t
            record.contact_intervals.append([t, None])
        elif record.in_contact and not touching:
            record.contact_losses += 1
            record.contact_intervals[-1][1] = t
        record.in_contact = touching
        if self.energy is not None:
            self.energy(context, t, z1, z2, force)
        if self._bar is not None and (t - self._shown >= 0.01 * self.duration
                                      or t >= self.duration):
            # The bar is set to the simulated time, not stepped by increments that round: it ends
            # at its total, never past it.
            self._bar.n = min(round(t, 6), self._bar.total)
            self._bar.refresh()
            self._shown = t
        signal = self._left_envelope(force, z1, z2)
        if signal is not None:
            record.diverged, record.diverged_signal, record.diverged_time = True, signal, t
            return EventStatus.ReachedTermination(
                self._diagram, f"{signal} left the sane envelope at t = {t:.4f} s")
        return EventStatus.Succeeded()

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
