"""The property that proves the full-state controller right: V3 never increases along closed-loop
trajectories of the ideal diagram (double-integrator tool, continuous-time law, smooth contact)."""

import dataclasses

import numpy as np
import pytest

from active_damping.diagrams.builder import build_diagram

from active_damping.diagrams.running.simulation import simulate
from active_damping.diagrams.scenario.schema import load_scenario
from active_damping.systems.control.controllers import BacksteppingLaw

TOLERANCE = 1e-6   # relative to V3(0)
GAIN_SETS = [
    {},
    {"controller.k3": 10.0, "controller.k4": 30.0, "controller.p3": 20000.0,
     "controller.p4": 50.0},
    {"controller.k3": 40.0, "controller.k4": 8.0, "controller.p3": 80000.0},
]


def random_initial_conditions(seed, count):
    """Off contact and in contact, the environment and the tool moving either way."""
    rng = np.random.default_rng(seed)
    for index in range(count):
        z1 = rng.uniform(-0.02, 0.02)
        z2 = rng.uniform(-0.25, 0.25)
        gap = rng.uniform(0.0005, 0.003) if index % 2 else rng.uniform(-0.04, -0.001)
        yield z1, z2, z1 + gap, rng.uniform(-0.3, 0.3)


def largest_increase(values):
    """max over t_i <= t_j of V(t_j) - V(t_i)."""
    return float(np.max(values - np.minimum.accumulate(values)))


def run(built, z, duration):
    scenario = dataclasses.replace(
        built.scenario,
        environment=dataclasses.replace(built.scenario.environment, initial_state=[z[0], z[1]]),
        tool=dataclasses.replace(built.scenario.tool, initial_z3=z[2], initial_z4=z[3]))
    return simulate(scenario, built=dataclasses.replace(built, scenario=scenario))


@pytest.mark.parametrize("gains", GAIN_SETS, ids=["paper", "k3=10,k4=30", "k3=40,k4=8"])
def test_v3_never_increases(gains):
    overrides = {"simulation.duration": 0.8, **gains}
    built = build_diagram(load_scenario("ideal", overrides))
    contacts = 0
    for z in random_initial_conditions(seed=len(gains), count=8):
        result = run(built, z, 0.8)
        values = result.extra["lyapunov"]
        assert values[0] > 0
        assert largest_increase(values) <= TOLERANCE * values[0], z
        assert values[-1] < values[0]
        contacts += int(np.any(result.contact_force > 0))
    assert contacts >= 4   # the trajectories do exercise the contact


class PrintedEquation27(BacksteppingLaw):
    """The paper's Eq. (27) as printed: Psi'(delta) multiplied by f3 instead of d delta / dt."""

    def delta_rate(self, z, t):
        return t.eps3_dot


def test_a_wrong_derivative_is_caught(monkeypatch):
    """The law with the printed Eq. (27), built into the diagram (whose controller evaluates
    the law's formulas, in C++ where they have a symbolic form), raises V3."""
    monkeypatch.setattr(BacksteppingLaw, "delta_rate", PrintedEquation27.delta_rate)
    built = build_diagram(load_scenario("ideal", {"simulation.duration": 0.8}))
    worst = 0.0
    for z in random_initial_conditions(seed=11, count=6):
        values = run(built, z, 0.8).extra["lyapunov"]
        worst = max(worst, largest_increase(values) / values[0])
    assert worst > 100 * TOLERANCE
