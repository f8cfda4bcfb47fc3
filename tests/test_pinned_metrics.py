"""Every shipped scenario's figures stay where tests/pinned_metrics.json (tests/pin_metrics.py)
put them, within the tolerances of the convergence study (benchmarks/convergence_study.py), or
within the figure's own spread under picometre perturbations of the initial state where that is
wider (the rendered scenarios): a change meant only to make runs faster cannot move them."""

import json
from pathlib import Path

import pytest

from pin_metrics import KEYS, figures

PINNED = json.loads((Path(__file__).parent / "pinned_metrics.json").read_text())
# What the integrator settings may move (the convergence study): 0.1 N, 2 ms, 20 um, 0.05 N, 5 um.
TOLERANCE = {"peak_force": 0.1, "first_contact_time": 2e-3, "residual_amplitude": 2e-5,
             "mean_final_force": 0.05, "estimation_rms": 5e-6}


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(PINNED))
def test_the_figures_have_not_moved(name):
    now = figures(name)
    for key in KEYS:
        pinned, value = PINNED[name]["figures"][key], now[key]
        if key == "contact_losses" and name in ("ideal", "arm_ideal"):
            # The full-state law ends at rest with zero force: the tool touches and leaves the
            # surface at the level of rounding, so that count means nothing there.
            continue
        if pinned is None or key == "contact_losses":
            assert value == pinned, (name, key, value, pinned)
        else:
            tolerance = max(TOLERANCE[key], PINNED[name]["spread"][key])
            assert value == pytest.approx(pinned, abs=tolerance), (name, key, value, pinned)
