"""Figures of the multi-rate Kalman observer (systems/estimation/observer.py) with the paper's timing:
prediction every 4 ms, camera frames every 40 ms, each 40 ms old when read.

    .venv/bin/python benchmarks/observer_benchmark.py [--runs 200] [--seed 1]

Prints: NEES against its chi-square bounds (Monte Carlo on data from the filter's own model), the
whiteness of the innovations, the z1 RMS of exact delayed fusion against treating frames as current,
the z1 RMS with the environment's damping modelled 100% too high, and the same inside a Drake diagram.
"""

from __future__ import annotations

from active_damping.process import configure_process

configure_process()  # one BLAS thread, set before numpy is first imported

import argparse
import time

import numpy as np


from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from active_damping.systems.plant.environment import MassSpringDamperEnvironment
from active_damping.systems.estimation.observer import (
    DelayedKalmanFilter, ExtendedEnvironmentModel, Measurement, MultiRateKalmanObserver,
    chi_square_quantile, discretize)

PREDICTION_PERIOD = 0.004
MEASUREMENT_STEPS = 10
DELAY_STEPS = 10
MASS, STIFFNESS, DAMPING = 10.0, 2000.0, 3.0
NOMINAL_POSITION = np.array([1.0, 0.0, 0.2])
CAMERA_COVARIANCE = np.diag([1e-3, 2e-4, 2e-4]) ** 2
PRIOR_COVARIANCE = np.diag([1e-2, 1e-2, 1e-2, 3e-2, 3e-1]) ** 2
GATE = chi_square_quantile(0.999, 3)


def make_filter(damping=DAMPING, delay_steps=DELAY_STEPS, gate=GATE):
    model = ExtendedEnvironmentModel(MASS, STIFFNESS, damping)
    return DelayedKalmanFilter(model, PREDICTION_PERIOD, delay_steps, gate)


def prior(kalman):
    return kalman.initial_state(np.concatenate([NOMINAL_POSITION, [0.0, 0.0]]), PRIOR_COVARIANCE)


def simulate(x0, forces, Phi, Gamma, noise_root=None, rng=None):
    states = [np.asarray(x0, dtype=float)]
    for force in forces:
        x = Phi @ states[-1] + Gamma[:, 0] * force
        if noise_root is not None:
            x = x + noise_root @ rng.standard_normal(x.size)
        states.append(x)
    return np.array(states)


def frames(truth, H, rng, delay_steps=DELAY_STEPS):
    root = np.linalg.cholesky(CAMERA_COVARIANCE)
    out = []
    for k in range(len(truth) - 1):
        if k % MEASUREMENT_STEPS:
            out.append(None)
        elif k < delay_steps:
            out.append(Measurement(np.zeros(3), CAMERA_COVARIANCE, False))
        else:
            out.append(Measurement(H @ truth[k - delay_steps] + root @ rng.standard_normal(3),
                                   CAMERA_COVARIANCE))
    return out


def rms(values):
    return float(np.sqrt(np.mean(np.square(values))))


def consistency(runs, seed, steps=500):
    kalman = make_filter(gate=None)
    eigenvalues, eigenvectors = np.linalg.eigh(kalman.Qd)
    noise_root = eigenvectors * np.sqrt(np.clip(eigenvalues, 0.0, None))
    prior_root = np.linalg.cholesky(PRIOR_COVARIANCE)
    rng = np.random.default_rng(seed)
    nees, innovations, nis = [], [], []
    forces = 10.0 * np.sin(2.0 * np.pi * 1.3 * PREDICTION_PERIOD * np.arange(steps))
    for _ in range(runs):
        x0 = prior(kalman).mean + prior_root @ rng.standard_normal(5)
        truth = simulate(x0, forces, kalman.Phi, kalman.Gamma, noise_root, rng)
        samples = frames(truth, kalman.model.H, rng)
        means, covariances, infos, _ = kalman.run(prior(kalman), forces, samples)
        errors = means - truth[1:]
        nees.append(np.einsum("ki,kij,kj->k", errors, np.linalg.inv(covariances), errors))
        accepted = [info.update for info in infos if info.status == "accepted"]
        nis += [update.nis for update in accepted]
        innovations.append(np.array([np.linalg.solve(np.linalg.cholesky(u.innovation_covariance),
                                                     u.innovation) for u in accepted]))
    nees = np.array(nees)
    average = nees.mean(axis=0)
    print(f"Consistency ({runs} Monte Carlo runs x {steps * PREDICTION_PERIOD:.0f} s, data from the "
          f"filter's own model and noises, state dim 5, 40 ms delay):")
    print(f"  NEES mean {nees.mean():.3f} (expected 5); mean NIS {np.mean(nis):.3f} (expected 3)")
    for probability in (0.95, 0.99):
        tail = (1.0 - probability) / 2.0
        low = chi_square_quantile(tail, 5 * runs) / runs
        high = chi_square_quantile(1.0 - tail, 5 * runs) / runs
        inside = np.mean((average >= low) & (average <= high))
        print(f"  run-averaged NEES inside its {100 * probability:.0f}% bounds [{low:.3f}, "
              f"{high:.3f}] at {100 * inside:.1f}% of the {steps} steps")
    print("  innovation whiteness (pooled normalised autocorrelation of whitened innovations):")
    for lag in range(1, 11):
        cross = sum(float(np.sum(s[:-lag] * s[lag:])) for s in innovations)
        head = sum(float(np.sum(s[:-lag] ** 2)) for s in innovations)
        tail = sum(float(np.sum(s[lag:] ** 2)) for s in innovations)
        count = sum(s[:-lag].size for s in innovations)
        print(f"    lag {lag:2d} ({lag * 40} ms): rho = {cross / np.sqrt(head * tail):+.4f}   "
              f"95% bound +-{1.96 / np.sqrt(count):.4f}")


def delay_and_model_error(seeds, duration=6.0):
    steps = int(round(duration / PREDICTION_PERIOD))
    times = PREDICTION_PERIOD * np.arange(1, steps + 1)
    truth_model = ExtendedEnvironmentModel(MASS, STIFFNESS, DAMPING)
    Phi, Gamma, _ = discretize(truth_model.F, truth_model.G, truth_model.Qc, PREDICTION_PERIOD)
    x0 = np.concatenate([NOMINAL_POSITION, [0.02, 0.0]])
    cases = {
        "free oscillation, z1(0) = 20 mm": np.zeros(steps),
        "plus a force 15 N sin(2 pi 3 t) from 2 s": np.where(
            times - PREDICTION_PERIOD >= 2.0, 15.0 * np.sin(2 * np.pi * 3.0 * (times - 0.004)), 0.0),
    }
    filters = {
        "exact delayed fusion": make_filter(),
        "frames treated as current": make_filter(delay_steps=0),
        "exact, d 100% too high (6 N s/m)": make_filter(damping=2.0 * DAMPING),
        "as current, d 100% too high": make_filter(damping=2.0 * DAMPING, delay_steps=0),
    }
    print(f"\nz1 estimate RMS from 0.5 s to {duration:.0f} s (mean over {len(seeds)} seeds; truth "
          f"m = 10 kg, k = 2000 N/m, d = 3 N s/m; camera sigma 0.2 mm vertical, 1 mm depth):")
    for case, forces in cases.items():
        truth = simulate(x0, forces, Phi, Gamma)
        print(f"  {case}:")
        for name, kalman in filters.items():
            values, rejected = [], 0
            for seed in seeds:
                samples = frames(truth, truth_model.H, np.random.default_rng(seed))
                means, _, _, final = kalman.run(prior(kalman), forces, samples)
                values.append(rms((means[:, 3] - truth[1:, 3])[times >= 0.5]))
                rejected += final.rejected
            print(f"    {name:36s} {1e3 * np.mean(values):7.3f} mm  (worst {1e3 * max(values):.3f}, "
                  f"rejected frames {rejected})")


class _Camera(LeafSystem):
    """Noisy workpiece centre sampled and held every 40 ms (seen 40 ms late by the observer)."""

    def __init__(self, seed, num_frames=400):
        super().__init__()
        root = np.linalg.cholesky(CAMERA_COVARIANCE)
        self._noise = (root @ np.random.default_rng(seed).standard_normal((3, num_frames))).T
        self._input = self.DeclareVectorInputPort("environment_state", 2)
        self.DeclareDiscreteState(4)
        self.DeclarePeriodicDiscreteUpdateEvent(0.04, 0.0, self._capture)
        state_only = {self.xd_ticket()}
        self.DeclareVectorOutputPort(
            "position_measurement", 3,
            lambda c, o: o.SetFromVector(c.get_discrete_state_vector().value()[:3]),
            prerequisites_of_calc=state_only)
        self.DeclareVectorOutputPort(
            "measurement_covariance", 9, lambda c, o: o.SetFromVector(CAMERA_COVARIANCE.ravel()),
            prerequisites_of_calc={self.nothing_ticket()})
        self.DeclareVectorOutputPort(
            "measurement_valid", 1,
            lambda c, o: o.SetFromVector(c.get_discrete_state_vector().value()[3:]),
            prerequisites_of_calc=state_only)

    def _capture(self, context, discrete_state):
        frame = int(round(context.get_time() / 0.04))
        position = NOMINAL_POSITION + np.array([0.0, 0.0, -1.0]) * self._input.Eval(context)[0]
        discrete_state.get_mutable_vector().SetFromVector(np.append(position + self._noise[frame], 1))


def diagram(model_damping, seed, duration=6.0):
    builder = DiagramBuilder()
    environment = builder.AddSystem(MassSpringDamperEnvironment(MASS, STIFFNESS, DAMPING))
    force = builder.AddSystem(ConstantVectorSource([0.0]))
    camera = builder.AddSystem(_Camera(seed))
    observer = builder.AddSystem(
        MultiRateKalmanObserver(MASS, STIFFNESS, model_damping, NOMINAL_POSITION))
    builder.Connect(force.get_output_port(), environment.get_contact_force_input_port())
    builder.Connect(force.get_output_port(), observer.get_measured_force_input_port())
    builder.Connect(environment.get_contact_point_state_output_port(), camera.get_input_port())
    for name in ("position_measurement", "measurement_covariance", "measurement_valid"):
        builder.Connect(camera.GetOutputPort(name), observer.GetInputPort(name))
    truth_log = LogVectorOutput(environment.get_contact_point_state_output_port(), builder, 0.004)
    estimate_log = LogVectorOutput(observer.get_environment_state_output_port(), builder, 0.004)
    context_diagram = builder.Build()
    context = context_diagram.CreateDefaultContext()
    environment.set_initial_state(environment.GetMyMutableContextFromRoot(context), [0.02, 0.0])
    simulator = Simulator(context_diagram, context)
    simulator.get_mutable_integrator().set_target_accuracy(1e-8)
    start = time.perf_counter()
    simulator.AdvanceTo(duration)
    elapsed = time.perf_counter() - start
    times = truth_log.FindLog(context).sample_times()
    error = estimate_log.FindLog(context).data()[0] - truth_log.FindLog(context).data()[0]
    observer_context = observer.GetMyContextFromRoot(context)
    return (rms(error[times >= 0.5]), elapsed, observer.accepted_measurements(observer_context),
            observer.rejected_measurements(observer_context))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=200, help="Monte Carlo runs for consistency")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--seeds", type=int, default=10, help="camera noise seeds for the RMS")
    args = parser.parse_args()
    consistency(args.runs, args.seed)
    delay_and_model_error(range(args.seed, args.seed + args.seeds))
    print("\nDrake diagram (MassSpringDamperEnvironment, synthetic camera held 40 ms, observer "
          "LeafSystem), free oscillation, 6 s:")
    for label, damping in (("d known (3 N s/m)", DAMPING), ("d 100% too high (6 N s/m)", 6.0)):
        error, elapsed, accepted, rejected = diagram(damping, args.seed)
        print(f"  {label:28s} z1 RMS from 0.5 s {1e3 * error:.3f} mm; accepted {accepted}, "
              f"rejected {rejected}; {elapsed:.2f} s wall for 6 s simulated")


if __name__ == "__main__":
    main()
