"""How faithful ``paper_synthetic`` is to ``paper``: the tracker's error as measured in the paper
scenario (what the proxy's noise comes from), and both scenarios' figures over the same seeds.

    .venv/bin/python benchmarks/proxy_benchmark.py --noise [--seeds 10]
    .venv/bin/python benchmarks/proxy_benchmark.py --table [--seeds 10] [--two-phase]
    .venv/bin/python benchmarks/proxy_benchmark.py --replay [--seeds 3]
    .venv/bin/python benchmarks/proxy_benchmark.py --replay-others [--seeds 10]

``--noise`` runs ``paper`` (rendered camera, edge tracker) on each seed and compares every frame
the observer fuses with the true workpiece position at the frame's capture time: along the
contact normal (mm) and across it, the error's mean, its standard deviation, the correlation of
one frame's error with the next's (lag 1) and its frame-to-frame part, over the whole run, before
first contact (where the camera alone informs the estimate; what ``paper_synthetic``'s noise is)
and from first contact on.
``--table`` gives the paper's figures of both scenarios as median [min, max] over the seeds, and
whether the proxy's median falls inside the paper's range; with ``--two-phase`` the proxy's frames
in contact carry the tracker's error measured there (``IN_CONTACT``). ``--replay`` feeds each seed's recorded
frame errors of ``paper`` back into ``paper_synthetic``'s sensor (``sensing.measurement.replay``)
and sets the figures of both side by side: what is left of the difference once the noise is the
tracker's own is the pipeline's. ``--replay-others`` is the same with the errors of other seeds
(seed k of the proxy replays seed k + N of ``paper``, N the number of seeds), no longer the run's
own, against ``paper`` on seeds 0 to N-1, as ``--table`` sets the proxy.
"""

from active_damping.process import configure_process

configure_process()  # one BLAS thread, set before numpy is first imported

import argparse

import numpy as np

from active_damping.diagrams.commands.sweep import local_executor
from active_damping.diagrams.running.metrics import spread_text
from active_damping.diagrams.running.simulation import simulate
from active_damping.diagrams.scenario.criteria import shown
from active_damping.diagrams.scenario.schema import load_scenario

WORKERS = 2
FIGURES = (("peak_force", "peak contact force"), ("residual_amplitude", "z1 peak to peak, last 1 s"),
           ("mean_final_force", "mean force, last 0.5 s"),
           ("estimation_rms", "z1 estimate RMS from 0.5 s"),
           ("first_contact_time", "first contact"))


def frame_errors(scenario):
    """Runs the scenario; (its metrics, capture times s, world-frame errors m (n, 3), frame
    indices) of every frame the observer read, against the true workpiece position at its capture
    time."""
    logged = {}

    def keep_log(built, context):
        log = built.logger.FindLog(context)
        logged["position"] = log.data()[built.log_rows["position_measurement"]]

    result = simulate(scenario, at_end=keep_log)
    stamps, valid = result.extra["measurement_time"], np.isfinite(result.extra["z1_measured"])
    fresh = valid & np.concatenate([[True], np.diff(stamps) != 0])
    captured = stamps[fresh]
    normal = np.asarray(scenario.contact_normal, dtype=float)
    truth = (np.asarray(scenario.environment.nominal_position, dtype=float)[:, None]
             + normal[:, None] * np.interp(captured, result.time, result.z1))
    errors = (logged["position"][:, fresh] - truth).T
    frames = np.round(captured / scenario.sensing.measurement_period).astype(int)
    return result.metrics(), captured, errors, frames


def world_frame_errors(scenario):
    """Runs the scenario; (its metrics, {frame index: world-frame error m})."""
    metrics, _, errors, frames = frame_errors(scenario)
    return metrics, dict(zip(frames.tolist(), errors))


def _replayed(seed, source=None):
    """(paper's figures on ``seed``, the proxy's on ``seed`` replaying paper's errors of
    ``source``, the same seed by default)."""
    import tempfile
    from pathlib import Path

    paper, errors = world_frame_errors(load_scenario("paper", {"seed": seed}))
    if source is not None:
        _, errors = world_frame_errors(load_scenario("paper", {"seed": source}))
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "errors.npz"
        np.savez(path, frames=np.array(list(errors)), errors=np.array(list(errors.values())))
        replayed = simulate(load_scenario("paper_synthetic", {
            "seed": seed, "sensing.measurement.replay": str(path)})).metrics()
    return {key: paper[key] for key, _ in FIGURES}, {key: replayed[key] for key, _ in FIGURES}


def replay_table(seeds):
    with local_executor(WORKERS) as pool:
        runs = list(pool.map(_replayed, range(seeds)))
    print("| seed | " + " | ".join(f"{title}: `paper` / replayed" for _, title in FIGURES[:4])
          + " |")
    print("|---" * 5 + "|")
    for seed, (paper, replayed) in enumerate(runs):
        cells = [f"{shown(key, paper[key])} / {shown(key, replayed[key])}" for key, _ in FIGURES[:4]]
        print(f"| {seed} | " + " | ".join(cells) + " |")


def _replayed_other(args):
    return _replayed(*args)


def replay_others_table(seeds):
    with local_executor(WORKERS) as pool:
        runs = list(pool.map(_replayed_other, [(seed, seed + seeds) for seed in range(seeds)]))
    print(f"| figure (seeds 0-{seeds - 1}: median [min, max]) | `paper` | `paper_synthetic` "
          f"replaying `paper`'s errors of seeds {seeds}-{2 * seeds - 1} | its median inside "
          f"paper's range |")
    print("|---|---|---|---|")
    for key, title in FIGURES[:4]:
        paper = [run[0][key] for run in runs]
        proxy = [run[1][key] for run in runs]
        inside = min(paper) <= float(np.median(proxy)) <= max(paper)
        print(f"| {title} | {spread_text(paper, lambda v: shown(key, v))} | "
              f"{spread_text(proxy, lambda v: shown(key, v))} | {'yes' if inside else 'no'} |")


def error_figures(errors):
    """(mean, standard deviation, lag-1 correlation, white part) of one axis's frame errors; the
    white part is the frame-to-frame one, the standard deviation of successive differences over
    sqrt(2) (what is left of a slowly varying error once it is differenced away)."""
    centred = errors - errors.mean()
    lag_one = float(np.dot(centred[:-1], centred[1:]) / np.dot(centred, centred))
    return (float(errors.mean()), float(errors.std()), lag_one,
            float(np.std(np.diff(errors)) / np.sqrt(2.0)))


def axis_figures(errors, normal):
    """(r_xy, r_xz, r_yz, the standard deviation along the normal that the three axes together
    give, (n^T C^-1 n)^-1/2, m) of world-frame frame errors (n, 3)."""
    covariance = np.cov(errors.T)
    scale = np.sqrt(np.diag(covariance))
    correlation = covariance / np.outer(scale, scale)
    together = 1.0 / np.sqrt(normal @ np.linalg.solve(covariance, normal))
    return correlation[0, 1], correlation[0, 2], correlation[1, 2], float(together)


def _noise_of(seed):
    scenario = load_scenario("paper", {"seed": seed})
    metrics, captured, errors, _ = frame_errors(scenario)
    contact = captured >= metrics["first_contact_time"]
    normal = np.asarray(scenario.contact_normal, dtype=float)
    # Along the normal, then the two world axes across it.
    axes = [errors @ normal] + [errors[:, axis] for axis in range(3) if abs(normal[axis]) < 0.5]
    return ([[error_figures(axis[rows]) for axis in axes]
             for rows in (slice(None), ~contact, contact)],
            [axis_figures(errors[rows], normal) for rows in (slice(None), ~contact, contact)])


PHASES = ("every frame", "before first contact (the camera alone)", "from first contact on")


def noise_table(seeds):
    with local_executor(WORKERS) as pool:
        runs = list(pool.map(_noise_of, range(seeds)))
    print(f"| the tracker's error (`paper`, seeds 0-{seeds - 1}: median [min, max]) | frames | "
          f"mean, mm | standard deviation, mm | lag-1 correlation | frame-to-frame (white) part, "
          f"mm |")
    print("|---|---|---|---|---|---|")
    for axis, axis_name in enumerate(("along the normal", "across it (x)", "across it (y)")):
        for index, label in enumerate(PHASES):
            figures = [run[0][index][axis] for run in runs]
            cells = [spread_text([1e3 * f[0] for f in figures], lambda v: f"{v:+.3f}"),
                     spread_text([1e3 * f[1] for f in figures], lambda v: f"{v:.3f}"),
                     spread_text([f[2] for f in figures], lambda v: f"{v:.2f}"),
                     spread_text([1e3 * f[3] for f in figures], lambda v: f"{v:.3f}")]
            print(f"| {axis_name if index == 0 else ''} | {label} | " + " | ".join(cells) + " |")
    print()
    print(f"| the tracker's error across axes (`paper`, seeds 0-{seeds - 1}: median [min, max]) | "
          f"r_xy | r_xz | r_yz | along the normal, from all three axes, mm |")
    print("|---|---|---|---|---|")
    for index, label in enumerate(PHASES):
        figures = [run[1][index] for run in runs]
        cells = [spread_text([f[i] for f in figures], lambda v: f"{v:+.2f}") for i in range(3)]
        cells.append(spread_text([1e3 * f[3] for f in figures], lambda v: f"{v:.3f}"))
        print(f"| {label} | " + " | ".join(cells) + " |")


# The tracker's error from first contact on (the --noise tables: `paper`, seeds 0-9, medians),
# as the synthetic sensor's noise in contact (``sensing.measurement.in_contact``): the standard
# deviations across (x, y) and along the normal (z), the lag-1 correlation along the normal, the
# correlations across the axes and the mean (world frame: the normal is -z).
IN_CONTACT = {"sensing.measurement.in_contact": {
    "noise_std": [0.000133, 0.000183, 0.000186], "noise_correlation": 0.73,
    "axis_correlation": [-0.95, 0.90, -0.98], "mean": [-0.000093, 0.000061, -0.000041]}}


def _figures_of(args):
    name, seed, overrides = args
    metrics = simulate(load_scenario(name, {"seed": seed, **overrides})).metrics()
    return {key: metrics[key] for key, _ in FIGURES}


def proxy_table(seeds, two_phase=False):
    names = ("paper", "paper_synthetic")
    proxy_overrides = IN_CONTACT if two_phase else {}
    with local_executor(WORKERS) as pool:
        runs = list(pool.map(_figures_of, [
            (name, seed, proxy_overrides if name == "paper_synthetic" else {})
            for name in names for seed in range(seeds)]))
    by_name = {name: runs[index * seeds:(index + 1) * seeds] for index, name in enumerate(names)}
    proxy = "`paper_synthetic` with the noise in contact" if two_phase else "`paper_synthetic`"
    print(f"| figure (seeds 0-{seeds - 1}: median [min, max]) | `paper` | {proxy} | "
          f"proxy's median inside paper's range |")
    print("|---|---|---|---|")
    for key, title in FIGURES:
        paper = [run[key] for run in by_name["paper"]]
        proxy = [run[key] for run in by_name["paper_synthetic"]]
        inside = min(paper) <= float(np.median(proxy)) <= max(paper)
        print(f"| {title} | {spread_text(paper, lambda v: shown(key, v))} | "
              f"{spread_text(proxy, lambda v: shown(key, v))} | {'yes' if inside else 'no'} |")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    what = parser.add_mutually_exclusive_group(required=True)
    what.add_argument("--noise", action="store_true", help="the tracker's error in `paper`")
    what.add_argument("--table", action="store_true", help="paper and paper_synthetic side by side")
    what.add_argument("--replay", action="store_true",
                      help="paper's own frame errors replayed into paper_synthetic, per seed")
    what.add_argument("--replay-others", action="store_true",
                      help="paper's frame errors of other seeds replayed into paper_synthetic")
    parser.add_argument("--two-phase", action="store_true",
                        help="with --table: the proxy with the tracker's noise in contact "
                             "(IN_CONTACT)")
    args = parser.parse_args()
    if args.noise:
        noise_table(args.seeds)
    elif args.replay:
        replay_table(args.seeds)
    elif args.replay_others:
        replay_others_table(args.seeds)
    else:
        proxy_table(args.seeds, args.two_phase)


if __name__ == "__main__":
    main()
