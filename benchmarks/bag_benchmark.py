"""run.mcap and replay, measured: the bag's size (synthetic, rendered, without the frames), what
writing it costs a whole ``run`` (whole-process pairs against ``--bag none``, interleaved), and
the round trip (replay of a rendered run's own bag against its log). Prints the Markdown table
of docs/bags.md.

    .venv/bin/python benchmarks/bag_benchmark.py [--pairs N]
"""

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

CLI = [sys.executable, "-m", "active_damping"]


def _run(*arguments):
    started = time.perf_counter()
    subprocess.run([*CLI, *arguments], check=True, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL)
    return time.perf_counter() - started


def _pairs(scenario, folder, pairs):
    """Whole-process wall-time ratios, the bag against none, interleaved (A B, B A, ...)."""
    ratios = []
    for index in range(pairs):
        order = ("full", "none") if index % 2 == 0 else ("none", "full")
        times = {bag: _run("run", scenario, "--out", str(folder / bag), "--quiet", "--bag", bag)
                 for bag in order}
        ratios.append(times["full"] / times["none"])
    return ratios


def _spread(values, digits=2):
    return (f"{statistics.median(values):.{digits}f} [{min(values):.{digits}f}, "
            f"{max(values):.{digits}f}]x")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pairs", type=int, default=6)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as name:
        folder = Path(name)
        synthetic = _pairs("paper_improved_synthetic", folder / "synthetic", args.pairs)
        rendered = _pairs("paper_improved", folder / "rendered", max(2, args.pairs // 3))
        sizes = {"synthetic": (folder / "synthetic" / "full" / "run.mcap").stat().st_size,
                 "rendered": (folder / "rendered" / "full" / "run.mcap").stat().st_size}
        _run("run", "paper_improved", "--out", str(folder / "no_images"), "--quiet",
             "--bag", "no-images")
        sizes["no_images"] = (folder / "no_images" / "run.mcap").stat().st_size
        run = folder / "rendered" / "full"
        _run("replay", str(run / "run.mcap"), "--scenario", str(run / "scenario.yaml"),
             "--out", str(folder / "replay"))
        logged, replayed = np.load(run / "log.npz"), np.load(folder / "replay" / "replay.npz")
        z1 = float(np.max(np.abs(logged["z1_estimate"] - replayed["z1_estimate"])))
        force = float(np.max(np.abs(logged["desired_force"] - replayed["desired_force"])))
    print("| | figure |")
    print("|---|---|")
    print(f"| `paper_improved_synthetic`, 6 s: `run.mcap` | {sizes['synthetic'] / 1e6:.2f} MB |")
    print(f"| `paper_improved`, 6 s, rendered: `run.mcap` | {sizes['rendered'] / 1e6:.0f} MB; "
          f"{sizes['no_images'] / 1e6:.2f} MB with `--bag no-images` |")
    print(f"| the whole `run` with the bag against `--bag none`, `paper_improved_synthetic` "
          f"({len(synthetic)} whole-process pairs) | {_spread(synthetic)} |")
    print(f"| the same, `paper_improved` rendered ({len(rendered)} pairs) | {_spread(rendered)} |")
    print(f"| replay of the rendered run's own bag against its log: the estimate, the desired "
          f"force | largest difference {z1:.1e} m, {force:.1e} N |")


if __name__ == "__main__":
    main()
