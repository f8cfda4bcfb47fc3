"""The shipped scenarios' figures: the deterministic ones stay where tests/pinned_metrics.json
(tests/pin_metrics.py) put them, within the tolerances of the convergence study
(benchmarks/convergence_study.py), so that a change meant only to make runs faster cannot move
them; the rendered ones are judged by their criteria and by bands over seeds, which another build
of the software rasteriser (other pixels, so other tracker decisions) stays inside.

A change that moves the integration steps moves the deterministic figures within the
convergence study's tolerances and is re-pinned on purpose, with the reason in the commit."""

import json
from pathlib import Path

import pytest

from pin_metrics import DETERMINISTIC, KEYS, figures

PINNED = json.loads((Path(__file__).parent / "pinned_metrics.json").read_text())
# What the integrator settings may move (the convergence study): 0.1 N, 2 ms, 20 um, 0.05 N, 5 um.
TOLERANCE = {"peak_force": 0.1, "first_contact_time": 2e-3, "residual_amplitude": 2e-5,
             "mean_final_force": 0.05, "estimation_rms": 5e-6}
# Figures a pin does not hold, and why.
NOT_PINNED = {
    # The full-state law ends at rest with zero force: the tool touches and leaves the surface
    # at the level of rounding, so that count means nothing there.
    ("ideal", "contact_losses"), ("arm_ideal", "contact_losses"),
    # The hovering tool never uses the estimate, so the box and the force are the same on every
    # machine; the estimate itself reads the rendered pixels.
    ("paper_undamped", "estimation_rms"),
}

# The bands of the rendered scenarios (seed 0), each with its source: the figure over seeds 0-4
# (another noise draw: the pixels change as under another rasteriser), widened by its spread under
# picometre changes of z1(0) (tests/pin_metrics.py: the tracker's amplification of any change)
# and by a margin. Measured on Mesa llvmpipe through EGL, Drake 1.51.1.
BANDS = {
    "paper": {
        "peak_force": (38.8, 41.8, "seeds 0-4: 39.83-40.74 N; picometre spread 15 uN; +-1 N"),
        "first_contact_time": (2.244, 2.260, "seeds 0-4: 2.252 s each; +-8 ms, two force samples"),
        "contact_losses": (0, 1, "seeds 0-4: 0; the criterion's limit"),
        "residual_amplitude": (0.0, 1.4e-3, "seeds 0-4: 0.34-0.77 mm; picometre spread 0.63 mm"),
        "mean_final_force": (13.5, 17.3, "seeds 0-4: 14.73-16.04 N; picometre spread 1.22 N"),
        "estimation_rms": (0.0, 2e-4, "seeds 0-4: 0.11-0.13 mm; picometre spread 3 um; +70 um"),
    },
    "paper_improved": {
        # With the force sensor as a measurement (docs/improvements.md, seeds 0-9).
        "peak_force": (25.8, 29.1, "seeds 0-9: 26.8-28.1 N; +-1 N"),
        "first_contact_time": (2.530, 2.548, "seeds 0-4: 2.5388-2.5400 s; +-8 ms"),
        "contact_losses": (0, 1, "seeds 0-4: 0; the criterion's limit"),
        "residual_amplitude": (0.0, 4.5e-4, "seeds 0-9: 0.11-0.33 mm; picometre spread 0.10 mm"),
        "mean_final_force": (14.6, 14.9, "seeds 0-9: 0.16-0.23 N below 15 N (seed 0 14.84 N); "
                                         "picometre spread 0.02 N; +-0.1 N"),
        "estimation_rms": (0.0, 2e-4, "seeds 0-9: 0.049-0.069 mm; +130 um"),
    },
}
# The criteria each rendered scenario fails on seed 0: the paper as written misses its peak
# force (40.7 N at worst against 36 N, README), its improvement meets every criterion.
FAILING = {"paper": {"peak_force"}, "paper_improved": set()}


def test_the_pins_are_the_deterministic_scenarios():
    assert sorted(PINNED) == sorted(DETERMINISTIC)


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(PINNED))
def test_the_figures_have_not_moved(name):
    now = figures(name)
    for key in KEYS:
        if (name, key) in NOT_PINNED:
            continue
        pinned, value = PINNED[name]["figures"][key], now[key]
        if pinned is None or key == "contact_losses":
            assert value == pinned, (name, key, value, pinned)
        else:
            spread = PINNED[name]["spread"][key]
            assert value == pytest.approx(pinned, abs=TOLERANCE[key]), (
                name, key, value, pinned, f"spread under picometre perturbations: {spread:.3g}")


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(BANDS))
def test_a_rendered_run_stays_in_its_bands_and_meets_its_criteria(name):
    from active_damping.diagrams.running.simulation import simulate
    from active_damping.diagrams.scenario.schema import load_scenario
    metrics = simulate(load_scenario(name)).metrics()
    for key, (low, high, source) in BANDS[name].items():
        assert low <= metrics[key] <= high, (name, key, metrics[key], (low, high), source)
    failed = {key for key, check in metrics["criteria"].items() if check["passed"] is False}
    assert failed == FAILING[name], (name, failed)
