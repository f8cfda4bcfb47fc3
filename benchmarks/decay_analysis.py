"""Each controller's decay rate of the box's oscillation: predicted by the closed loop linearised
about the stationary point, and measured on a run.

    .venv/bin/python benchmarks/decay_analysis.py [--scenario paper_synthetic] [--duration 8]
                                                  [--controllers switched,force_regulation,...]

The model: the box (the scenario's true m, k, d) on the true linear contact, the tool a double
integrator z3'' = u (the ideal tool; the arm is not modelled), and the controller's law
on the true state and the true force (as ``sensing.estimate: truth`` runs it), with the
controller's own model of the environment. The stationary point is where the loop rests (the
contact force at f_s for the switched laws and the force PI, near it for the impedance, whose
target comes from its model). The law is linearised there by central differences; scipy's expm
gives the version sampled as it runs (u held over each 4 ms period). The decay
rate of a mode is minus the real part of its eigenvalue (1/s; for the sampled loop,
-ln|mu| / T), and the box's motion decays at the slowest mode's (its frequency 0 when that mode
does not oscillate).

The measured rate comes from runs of the same scenario with ``sensing.estimate: truth``, on the
ideal tool (the model's) and on the arm: the slope of the logarithm of the largest distance from
the rest in 0.5 s windows, from 1 s after first contact until it falls below 1 um, the rest
being the loop's stationary point (the one the prediction linearises about), not the mean of
the run's end, which sits short of it; where the run does not settle within 10 um of that point
(the impedance's), the mean of its last 0.5 s.
"""

from active_damping.process import configure_process

configure_process()  # one BLAS thread, set before numpy is first imported

import argparse

import numpy as np
from scipy.linalg import expm
from scipy.optimize import fsolve

from active_damping.diagrams.running.simulation import simulate
from active_damping.diagrams.scenario.schema import load_scenario
from active_damping.systems.control.force_pi import ForcePILaw
from active_damping.systems.control.impedance import ImpedanceLaw

CONTROLLERS = ("switched", "force_regulation", "force_pi", "impedance")
# The envelope the measured rate is fitted to: the largest distance from rest in windows of
# WINDOW (s, half the period of the slowest oscillation here, force_pi's 6.5 rad/s), from
# FIT_START after first contact (s), down to FIT_FLOOR (m).
WINDOW, FIT_START, FIT_FLOOR = 0.5, 1.0, 1e-6


def closed_loop(scenario):
    """(a guess of the stationary point, f(x, u) -> dx/dt, u(x)) of the linearisable closed loop:
    x = [z1, z2, z3, z4] (and the force error's integral for force_pi)."""
    e = scenario.environment
    m, k, d = e.masses[0], e.stiffnesses[0], e.dampings[0]
    if scenario.contact.type_name != "linear":
        raise SystemExit("the analysis needs the true contact linear")
    stiffness = scenario.contact.stiffness
    c = scenario.controller
    f_s = c.stationary_force
    z1 = f_s / k
    star = [z1, 0.0, z1 + f_s / stiffness, 0.0]
    if c.type_name in ("switched", "force_regulation"):
        law = c.make_law(scenario)

        def control(x):
            return law.control(x[0], x[1], x[2], x[3], stiffness * max(x[2] - x[0], 0.0))
    elif c.type_name == "impedance":
        law = ImpedanceLaw(c.parameters(), scenario.model.stiffness,
                           scenario.model.contact.build())

        def control(x):
            return law.control(x[2], x[3], stiffness * max(x[2] - x[0], 0.0))
    elif c.type_name == "force_pi":
        law = ForcePILaw(c.parameters())
        star.append(0.0)

        def control(x):
            # The law's integral as a state: x[4], the integral of f_s - f_m.
            return law.control(x[3], stiffness * max(x[2] - x[0], 0.0), x[4])
    else:
        raise SystemExit(f"no linear analysis for controller type {c.type_name!r}")

    def dynamics(x, u):
        force = stiffness * max(x[2] - x[0], 0.0)
        rates = [x[1], (-k * x[0] - d * x[1] + force) / m, x[3], u]
        if len(x) == 5:
            rates.append(f_s - force)
        return np.array(rates)

    return np.array(star), dynamics, control


def jacobians(star, dynamics, control, step=1e-7):
    """(A, B, K): dx/dt = A dx + B du, du = K dx, by central differences at ``star``."""
    n = len(star)
    u0 = control(star)
    A, K = np.zeros((n, n)), np.zeros(n)
    for i in range(n):
        dx = np.zeros(n)
        dx[i] = step
        A[:, i] = (dynamics(star + dx, u0) - dynamics(star - dx, u0)) / (2 * step)
        K[i] = (control(star + dx) - control(star - dx)) / (2 * step)
    B = (dynamics(star, u0 + step) - dynamics(star, u0 - step)) / (2 * step)
    return A, B, K


def stationary_point(guess, dynamics, control):
    """Where the closed loop rests: dx/dt = 0 from ``guess`` (the controller's own model may put
    it off f_s, as the impedance's does)."""
    def rates(x):
        return dynamics(x, control(x))

    point = fsolve(rates, guess, xtol=1e-12)
    if np.max(np.abs(rates(point))) > 1e-9:
        raise SystemExit(f"no stationary point found near {list(guess)}")
    return point


def predicted_rates(scenario):
    """(continuous-time rate, sampled rate, the slowest mode's frequency rad/s, the stationary
    point's z1 m): the decay rates of the slowest mode (oscillating or not; frequency 0 when it
    does not oscillate). The sampled loop holds u over each period."""
    guess, dynamics, control = closed_loop(scenario)
    star = stationary_point(guess, dynamics, control)
    A, B, K = jacobians(star, dynamics, control)
    n = len(star)
    continuous = np.linalg.eigvals(A + np.outer(B, K))
    period = scenario.controller.control_period
    # Zero-order hold: [x; u] over one period, then u = K x at the samples.
    block = np.zeros((n + 1, n + 1))
    block[:n, :n], block[:n, n] = A, B
    phi = expm(block * period)
    sampled = np.linalg.eigvals(phi[:n, :n] + np.outer(phi[:n, n], K))

    def slowest(rates, frequencies):
        return min(zip(rates, frequencies))

    rate_c, frequency = slowest(-continuous.real, np.abs(continuous.imag))
    rate_s, _ = slowest(-np.log(np.abs(sampled)) / period, np.abs(np.angle(sampled)) / period)
    return rate_c, rate_s, frequency, float(star[0])


def measured_rate(result, rest):
    """The fitted decay rate (1/s) of the oscillation about ``rest`` (the loop's stationary z1,
    m), and the number of windows fitted: the largest |z1 - rest| in each ``WINDOW`` from
    ``FIT_START`` after first contact on, while it is above ``FIT_FLOOR``, against the window's
    middle. (The mean of the run's last 0.5 s sits short of the rest, about 0.7 um on the
    switched law, which bends the envelope's tail near the 1 um floor and steepens the slope.)"""
    t, z1 = result.time, result.z1
    distance = np.abs(z1 - rest)
    start = result.metrics()["first_contact_time"] + FIT_START
    middles, largest = [], []
    for left in np.arange(start, t[-1] - 0.5 - WINDOW, WINDOW):
        inside = (t >= left) & (t < left + WINDOW)
        value = float(np.max(distance[inside]))
        if value < FIT_FLOOR:
            break
        middles.append(left + WINDOW / 2)
        largest.append(value)
    if len(largest) < 3:
        return None, len(largest)
    return -float(np.polyfit(middles, np.log(largest), 1)[0]), len(largest)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="paper_synthetic")
    parser.add_argument("--duration", type=float, default=8.0)
    parser.add_argument("--controllers", default=",".join(CONTROLLERS))
    args = parser.parse_args()
    print(f"| controller (`{args.scenario}`, true state) | predicted, continuous (1/s) | "
          f"predicted, sampled as it runs (1/s) | measured, ideal tool (1/s), windows fitted | "
          f"prediction against it | slowest mode's frequency (rad/s) | measured on the arm "
          f"(1/s) |")
    print("|---|---|---|---|---|---|---|")
    for name in args.controllers.split(","):
        measured = {}
        for tool in ("ideal", "arm"):
            scenario = load_scenario(args.scenario, {
                "controller.type": name, "sensing.estimate": "truth", "tool.type": tool,
                "simulation.duration": args.duration})
            if tool == "ideal":
                # Both tools rest where the true-state loop does: its stationary point.
                rate_c, rate_s, frequency, rest = predicted_rates(scenario)
            result = simulate(scenario)
            # Where the run does not settle at the analysis's stationary point (the impedance:
            # its run rests at 7.50 mm, the analysis at 7.28 mm), the mean of its last 0.5 s.
            settled = float(np.mean(result.z1[result.time >= result.time[-1] - 0.5]))
            measured[tool] = measured_rate(
                result, rest if abs(settled - rest) < 10 * FIT_FLOOR else settled)
        ideal, count = measured["ideal"]
        error = "-" if ideal is None else f"{100 * (rate_s - ideal) / ideal:+.1f} %"
        print(f"| {name} | {rate_c:.2f} | {rate_s:.2f} | {_rate(ideal)} ({count}) | {error} | "
              f"{frequency:.1f} | {_rate(measured['arm'][0])} |")


def _rate(value):
    return "-" if value is None else f"{value:.2f}"


if __name__ == "__main__":
    main()
