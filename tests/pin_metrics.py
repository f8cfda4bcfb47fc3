"""Writes tests/pinned_metrics.json: the figures of the deterministic scenarios (those without a
rendered camera), which test_pinned_metrics.py holds the code to (within the convergence study's
tolerances), and each figure's spread under perturbations far below anything physical (the
environment's initial displacement moved by 1 pm to 1 nm either way), shown when the test fails.
The rendered scenarios are not pinned: they amplify such perturbations (the tracker's pixel
decisions turn 1 pm into tenths of a millimetre of residual), and another build of the
rasteriser moves their pixels, so test_pinned_metrics.py judges them by bands over seeds instead
(``spread`` below measures that amplification for them). Rewrite the file, with the reason in
the commit, only when a change is meant to move a figure or moves the steps:

    .venv/bin/python tests/pin_metrics.py
"""

from active_damping.process import configure_process

configure_process()  # one BLAS thread, set before numpy is first imported

import json
from pathlib import Path

from active_damping.diagrams.running.simulation import simulate
from active_damping.diagrams.scenario.schema import load_scenario

HERE = Path(__file__).resolve().parent

KEYS = ("peak_force", "first_contact_time", "contact_losses", "residual_amplitude",
        "mean_final_force", "estimation_rms")


# The shipped scenarios whose runs are the same on every machine (no rendered camera).
DETERMINISTIC = ("arm_ideal", "ideal", "paper_synthetic", "paper_improved_synthetic",
                 "paper_undamped")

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
    pinned = {name: pin(name) for name in DETERMINISTIC}
    (HERE / "pinned_metrics.json").write_text(json.dumps(pinned, indent=1) + "\n")
    print(json.dumps(pinned, indent=1))
