"""Writes tests/pinned_metrics.json: the figures of every shipped scenario, which
test_pinned_metrics.py holds the code to (within the convergence study's tolerances), and each
figure's spread under perturbations far below anything physical (the environment's initial
displacement moved by 1 pm to 1 nm either way), shown when the test fails. The rendered scenarios
amplify such perturbations (the tracker's pixel decisions): their residual and mean force spread
over tenths of a millimetre and of a newton, so a change that moves the integration steps moves
them that much. Rewrite the file, with the reason in the commit, only when a change is meant to
move a figure or moves the steps:

    .venv/bin/python tests/pin_metrics.py
"""

import json
from pathlib import Path

from active_damping.diagrams.running.simulation import simulate
from active_damping.diagrams.scenario.schema import SCENARIO_DIRECTORY, load_scenario

HERE = Path(__file__).resolve().parent

KEYS = ("peak_force", "first_contact_time", "contact_losses", "residual_amplitude",
        "mean_final_force", "estimation_rms")


# Initial displacements added to the scenario's (m): far below anything physical.
PERTURBATIONS = (1e-12, -1e-12, 1e-11, -1e-11, 1e-10, -1e-10, 1e-9, -1e-9)


def figures(name, displacement=0.0):
    overrides = None
    if displacement:
        z1, z2 = load_scenario(name).environment.initial_state[:2]
        overrides = {"environment.initial_state": [z1 + displacement, z2]}
    metrics = simulate(load_scenario(name, overrides)).metrics()
    return {key: metrics[key] for key in KEYS}


def spread(runs):
    """max - min of each figure over ``runs`` (None where a run has no value)."""
    out = {}
    for key in KEYS:
        values = [run[key] for run in runs]
        out[key] = None if None in values else max(values) - min(values)
    return out


def pin(name):
    nominal = figures(name)
    return {"figures": nominal,
            "spread": spread([nominal] + [figures(name, d) for d in PERTURBATIONS])}


if __name__ == "__main__":
    names = sorted(path.stem for path in SCENARIO_DIRECTORY.glob("*.yaml"))
    pinned = {name: pin(name) for name in names}
    (HERE / "pinned_metrics.json").write_text(json.dumps(pinned, indent=1) + "\n")
    print(json.dumps(pinned, indent=1))
