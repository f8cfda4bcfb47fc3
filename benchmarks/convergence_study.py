"""How the integrator's accuracy, its largest step and the log period move a scenario's figures:
the study behind the values in the shipped scenarios. One line per setting, the reference first.

    .venv/bin/python benchmarks/convergence_study.py [ideal|paper_synthetic|...]
"""

import sys


from active_damping.diagrams.running.simulation import simulate
from active_damping.diagrams.scenario.schema import load_scenario

KEYS = ("peak_force", "first_contact_time", "contact_losses", "settling_after_contact",
        "residual_amplitude", "mean_final_force", "estimation_rms")
# (accuracy, log period, largest step): the first is the reference.
SETTINGS = {
    "ideal": [(1e-9, 0.001, 0.001), (1e-7, 0.001, 0.002), (1e-6, 0.004, 0.004),
              (1e-5, 0.004, 0.004), (1e-6, 0.004, 0.01)],
    # A largest step equal to the 4 ms event spacing leaves the integrator an ulp short of some
    # events, each then reached by an extra step of about 1e-15 s (drake#15021); 5 ms does not.
    "default": [(1e-7, 0.004, 0.005), (1e-5, 0.004, 0.004), (1e-5, 0.004, 0.005),
                (1e-4, 0.004, 0.005), (1e-3, 0.004, 0.005)],
}


def main():
    name = sys.argv[1] if len(sys.argv) > 1 else "ideal"
    settings = SETTINGS.get(name, SETTINGS["default"])
    print(f"{name}: accuracy, log period, max step -> figures (difference to the first line)")
    reference = None
    for accuracy, log_period, max_step in settings:
        result = simulate(load_scenario(name, {"simulation.accuracy": accuracy,
                                               "simulation.log_period": log_period,
                                               "simulation.max_step": max_step}))
        m = result.metrics()
        reference = reference or m
        cells = []
        for key in KEYS:
            value, base = m.get(key), reference.get(key)
            if value is None or base is None or isinstance(value, int):
                cells.append(f"{key} {value}")
            else:
                cells.append(f"{key} {value:.6g} ({value - base:+.2g})")
        print(f"{accuracy:g} {log_period:g} {max_step:g}: {m['integrator_steps']} steps, "
              f"{m['real_time_factor']:.1f}x; " + "; ".join(cells))


if __name__ == "__main__":
    main()
