"""Writes tests/pinned_metrics.json: the figures of every shipped scenario, which
test_pinned_metrics.py holds the code to (within the convergence study's tolerances). Rewrite it,
with the reason in the commit, only when a change is meant to move a figure:

    .venv/bin/python tests/pin_metrics.py
"""

import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from diagrams.contact_transition import simulate  # noqa: E402
from diagrams.scenario import SCENARIO_DIRECTORY, load_scenario  # noqa: E402

KEYS = ("peak_force", "first_contact_time", "contact_losses", "residual_amplitude",
        "mean_final_force", "estimation_rms")


def figures(name):
    metrics = simulate(load_scenario(name)).metrics()
    return {key: metrics[key] for key in KEYS}


if __name__ == "__main__":
    names = sorted(path.stem for path in SCENARIO_DIRECTORY.glob("*.yaml"))
    pinned = {name: figures(name) for name in names}
    (ROOT / "tests" / "pinned_metrics.json").write_text(json.dumps(pinned, indent=1) + "\n")
    print(json.dumps(pinned, indent=1))
