"""How the integrator's accuracy, its largest step and the log period move a scenario's figures:
the study behind the values in the shipped scenarios. One line per setting, the reference first.

    .venv/bin/python benchmarks/convergence_study.py [ideal|paper_synthetic|...] [--markdown]
"""

from active_damping.process import configure_process

configure_process()  # one BLAS thread, set before numpy is first imported

import argparse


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


# The columns of the Markdown table: (metric, title, scale, unit of the differences).
COLUMNS = (("peak_force", "peak force", 1.0, "N"), ("first_contact_time", "first contact", 1e3, "ms"),
           ("residual_amplitude", "residual", 1e6, "um"), ("mean_final_force", "mean force", 1e3,
                                                           "mN"))
ABSOLUTE = {"peak_force": ("N", 1.0), "first_contact_time": ("s", 1.0),
            "residual_amplitude": ("mm", 1e3), "mean_final_force": ("N", 1.0)}


def _difference(value, base, scale, unit):
    if value is None or base is None:
        return "-"
    change = scale * (value - base)
    return "0" if change == 0 else f"{change:+.2g} {unit}"


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", nargs="?", default="ideal")
    parser.add_argument("--markdown", action="store_true", help="one Markdown table")
    args = parser.parse_args()
    name, markdown = args.scenario, args.markdown
    settings = SETTINGS.get(name, SETTINGS["default"])
    shipped = load_scenario(name).simulation
    if markdown:
        print(f"| `{name}`: accuracy, log period, largest step | steps | "
              + " | ".join(title for _, title, _, _ in COLUMNS) + " |")
        print("|---" * (len(COLUMNS) + 2) + "|")
    else:
        print(f"{name}: accuracy, log period, max step -> figures (difference to the first line)")
    reference = None
    for accuracy, log_period, max_step in settings:
        result = simulate(load_scenario(name, {"simulation.accuracy": accuracy,
                                               "simulation.log_period": log_period,
                                               "simulation.max_step": max_step}))
        m = result.metrics()
        first = reference is None
        reference = reference or m
        if markdown:
            label = f"{accuracy:g}, {log_period * 1e3:g} ms, {max_step * 1e3:g} ms"
            if first:
                label += " (reference)"
            if (accuracy, log_period, max_step) == (shipped.accuracy, shipped.log_period,
                                                    shipped.max_step):
                label = f"**{label} (the scenario's)**"
            cells = []
            for key, _, scale, unit in COLUMNS:
                if first:
                    absolute_unit, absolute_scale = ABSOLUTE[key]
                    value = m.get(key)
                    cells.append("-" if value is None
                                 else f"{absolute_scale * value:.6g} {absolute_unit}")
                else:
                    cells.append(_difference(m.get(key), reference.get(key), scale, unit))
            print(f"| {label} | {m['integrator_steps']} | " + " | ".join(cells) + " |")
            continue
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
