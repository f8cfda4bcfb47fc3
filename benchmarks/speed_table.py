"""The speed of each shipped scenario on this machine, as one Markdown table: the fastest of
``--repeat`` plain runs, its real-time factor, and where the time goes (``active-damping bench``'s
stages, the largest first; for a rendering scenario its CPU floor too).

    .venv/bin/python benchmarks/speed_table.py [SCENARIO ...] [--repeat 3]
"""

from active_damping.process import configure_process

configure_process()  # one BLAS thread, set before numpy is first imported

import argparse

from active_damping.diagrams.commands.bench import bench
from active_damping.diagrams.scenario.schema import load_scenario

SCENARIOS = ("ideal", "arm_ideal", "paper_synthetic", "paper", "paper_improved")


def row(report) -> str:
    stages = sorted(report.stages.items(), key=lambda item: -item[1])
    where = ", ".join(f"{name} {100 * seconds / report.wall:.0f} %" for name, seconds in stages[:4])
    if report.floor is not None:
        where += (f"; CPU floor {report.duration / report.floor.best_wall:.2f}x (frames "
                  f"{report.floor.cpu:.2f} s of CPU, main thread {report.main_cpu:.2f} s)")
    return (f"| `{report.scenario}` | {report.wall:.2f} s for {report.duration:g} s | "
            f"{report.real_time_factor:.2f}x | {where} |")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenarios", nargs="*", default=list(SCENARIOS))
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    print(f"| scenario | wall (best of {args.repeat}) | real time | where the time goes |")
    print("|---|---|---|---|")
    for name in args.scenarios:
        print(row(bench(load_scenario(name), args.repeat)), flush=True)


if __name__ == "__main__":
    main()
