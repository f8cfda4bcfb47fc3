"""The robustness maps side by side: which (true mass, true stiffness) pass the criteria, for each
sweep folder given (made by `active-damping sweep benchmarks/sweeps/mass_stiffness*.yaml`).

    .venv/bin/python benchmarks/robustness_maps.py OUT.png LABEL=FOLDER [LABEL=FOLDER ...]
"""

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np


from active_damping.diagrams.commands.sweep import RESULTS, finished_runs


def grid(folder):
    rows = list(finished_runs(Path(folder) / RESULTS).values())
    masses = sorted({row["overrides"]["environment.masses"][0] for row in rows})
    stiffnesses = sorted({row["overrides"]["environment.stiffnesses"][0] for row in rows})
    rate = np.full((len(stiffnesses), len(masses)), np.nan)
    peak = np.full_like(rate, np.nan)
    for i, k in enumerate(stiffnesses):
        for j, m in enumerate(masses):
            cell = [row for row in rows if row["overrides"]["environment.masses"][0] == m
                    and row["overrides"]["environment.stiffnesses"][0] == k]
            rate[i, j] = np.mean([row["passed"] for row in cell])
            peaks = [row["metrics"]["peak_force"] for row in cell if row["metrics"]]
            peak[i, j] = max(peaks) if peaks else np.nan
    return masses, stiffnesses, rate, peak, len(rows)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path, help="the figure to write (PNG)")
    parser.add_argument("panels", nargs="+", metavar="LABEL=FOLDER",
                        help="a panel's title and the sweep folder it draws")
    args = parser.parse_args()
    out, panels = args.out, [item.split("=", 1) for item in args.panels]
    figure, axes = plt.subplots(1, len(panels), figsize=(4.6 * len(panels), 4.2), squeeze=False)
    for axis, (label, folder) in zip(axes[0], panels):
        masses, stiffnesses, rate, peak, count = grid(folder)
        axis.imshow(rate, origin="lower", cmap="RdYlGn", vmin=0, vmax=1, aspect="auto")
        for (i, j), value in np.ndenumerate(peak):
            if np.isfinite(value):
                axis.text(j, i, f"{value:.0f}", ha="center", va="center", fontsize=6)
        axis.set_xticks(range(len(masses)), [f"{m:g}" for m in masses], fontsize=7)
        axis.set_yticks(range(len(stiffnesses)), [f"{k:g}" for k in stiffnesses], fontsize=7)
        axis.set_xlabel("true mass (kg); the model's is 10")
        axis.set_ylabel("true stiffness (N/m); the model's is 2000")
        passed = int(np.nansum(rate))
        axis.set_title(f"{label}: {passed} of {rate.size} pass", fontsize=9)
    figure.suptitle("Green: every criterion met (peak <= 45 N, estimate <= 0.5 mm off nominal); "
                    "numbers: peak force (N)", fontsize=8)
    figure.tight_layout()
    figure.savefig(out, dpi=110)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
