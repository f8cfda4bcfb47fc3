"""Every shipped scenario's figures stay where tests/pinned_metrics.json (tests/pin_metrics.py)
put them, within the tolerances of the convergence study (benchmarks/convergence_study.py): a
change meant only to make runs faster cannot move them. Changes of rounding inside the code
leave even the rendered runs' figures in place (to about 1e-12); a change that moves the steps
(a largest step, an event time) moves the figures of the rendered runs within their spread under
picometre perturbations (recorded with the pins and shown on failure), and is re-pinned on
purpose, with the reason in the commit."""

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
            spread = PINNED[name]["spread"][key]
            assert value == pytest.approx(pinned, abs=TOLERANCE[key]), (
                name, key, value, pinned, f"spread under picometre perturbations: {spread:.3g}")
