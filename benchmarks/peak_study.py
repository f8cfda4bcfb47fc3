"""What sets the peak contact force of a paper scenario: the law's terms, the time of first contact
against the box's turnaround, and the peak's sensitivity to the paper's open choices.

    .venv/bin/python benchmarks/peak_study.py --terms [--scenario paper] [--seeds 10]
    .venv/bin/python benchmarks/peak_study.py --contact-times [--scenario paper]
    .venv/bin/python benchmarks/peak_study.py --gaps 0.03 0.04 0.05 0.06 [--scenario paper]
    .venv/bin/python benchmarks/peak_study.py --bands [--scenario paper] [--seeds 5]

``--terms`` splits the penetration at the peak (the true contact is linear, so the peak force is
its stiffness times it) into what made it between the first contact t_c and the peak t_p:

    delta(t_p) = (z4 - z2)(t_c) (t_p - t_c)                          the closing speed at contact
               + sum over the law's terms i of  int (t_p - s) u_i(s) ds     (each term of Eq. 55)
               - [z1(t_p) - z1(t_c) - z2(t_c) (t_p - t_c)]          the box's own acceleration
               + the rest (the arm's tracking of u, the supervisor)

each as a force (N), median [min, max] over the seeds. ``--contact-times`` runs the start time
and the hover gap over a range and gives the peak against the time of first contact less the
box's nearest turnaround (z2 from + to -: the box at its farthest from the tool, turning back
towards it). ``--bands`` gives the peak's range over each open choice, one at a time.
"""

from active_damping.process import configure_process

configure_process()  # one BLAS thread, set before numpy is first imported

import argparse
import numpy as np

from active_damping.diagrams.commands.sweep import local_executor
from active_damping.diagrams.running.metrics import spread_text
from active_damping.diagrams.running.simulation import simulate
from active_damping.diagrams.scenario.schema import load_scenario
from active_damping.systems.control.backstepping import LAW_TERMS

WORKERS = 2

TERM_TITLES = {"velocity": "-(k3 + k4)(z4 - alpha1')", "position": "-k3 k4 e_p",
               "feed_forward": "alpha1''", "cross": "-k4 K z2_hat / p3",
               "cross_rate": "-d/dt(K z2_hat) / p3"}


def nearest_turnaround(time, z2, moment):
    """The time nearest ``moment`` at which z2 goes from + to - (s; interpolated): the box at its
    farthest from the tool, turning back towards it."""
    crossings = np.where((z2[:-1] > 0) & (z2[1:] <= 0))[0]
    if not len(crossings):
        return float("nan")
    times = time[crossings] + (time[crossings + 1] - time[crossings]) * z2[crossings] / (
        z2[crossings] - z2[crossings + 1])
    return float(times[np.argmin(np.abs(times - moment))])


def contact_instant(result):
    """The first contact's instant (s): where the penetration z3 - z1 first crosses zero,
    interpolated linearly between the log's samples (the monitor's ``first_contact_time`` is the
    end of the first integrator step that ends in contact, up to a step later)."""
    penetration = result.z3 - result.z1
    i = int(np.flatnonzero(penetration > 0)[0])
    if i == 0:
        return float(result.time[0])
    t0, t1, p0, p1 = result.time[i - 1], result.time[i], penetration[i - 1], penetration[i]
    return float(t0 + (t1 - t0) * -p0 / (p1 - p0))


def contact_facts(result):
    """(first contact s, interpolated; turnaround s; closing speed at contact m/s, at the first
    logged sample in contact; peak N; peak time s; the box's speed at contact m/s)."""
    metrics = result.metrics()
    first = contact_instant(result)
    index = int(np.searchsorted(result.time, first))
    closing = float(result.z4[index] - result.z2[index])
    return (first, nearest_turnaround(result.time, result.z2, first), closing,
            metrics["peak_force"], metrics["peak_force_time"], float(result.z2[index]))


def applied_lag(scenario):
    """Log samples from the start of a step to the sample that holds the law's term the tool
    applies over that step. The log at t_k holds the law's output from before its update at t_k
    (the term of the step ending there): an ideal tool applies the update at t_k over
    [t_k, t_k+1), logged at t_k+1 (1); the arm's sampled loop reads it a period late, so it
    applies over [t_k, t_k+1) the term logged at t_k (0)."""
    tool = scenario.tool
    return 0 if tool.type_name == "arm" and tool.arm.control_period is not None else 1


def peak_shares(result, stiffness, lag=1):
    """The peak force split as the module docstring says: {source: N}, with ``peak`` itself;
    ``lag`` as :func:`applied_lag` gives it."""
    t = result.time
    first = result.metrics()["first_contact_time"]
    # From the last logged sample out of contact to the logged sample of the largest force.
    c = int(np.searchsorted(t, first)) - 1
    p = int(np.argmax(result.contact_force))
    span = t[p] - t[c]
    shares = {"closing speed at first contact": (result.z4[c] - result.z2[c]) * span
              + (result.z3[c] - result.z1[c])}
    steps = np.diff(t[c:p + 1])
    # A term u_i held over [t_k, t_k+1) moves z3(t_p) by u_i (t_p - s) integrated over the step.
    weights = steps * (t[p] - t[c:p]) - 0.5 * steps**2
    law_total = 0.0
    for name in LAW_TERMS:
        held = result.extra[f"law_term_{name}"][c + lag:p + lag]
        value = float(np.dot(held, weights))
        shares[f"law: {name}, {TERM_TITLES[name]}"] = value
        law_total += value
    tool_moved = result.z3[p] - result.z3[c] - result.z4[c] * span
    box_moved = result.z1[p] - result.z1[c] - result.z2[c] * span
    shares["the box's own acceleration"] = -box_moved
    shares["the rest (the arm's tracking)"] = tool_moved - law_total
    shares = {key: stiffness * value for key, value in shares.items()}
    shares["peak (sum)"] = float(result.contact_force[p])
    return shares


def _shares_of(args):
    scenario_name, overrides, seed = args
    scenario = load_scenario(scenario_name, {**overrides, "seed": seed})
    if scenario.contact.type_name != "linear":
        raise SystemExit("--terms needs a linear true contact (the peak is K times delta)")
    result = simulate(scenario)
    return (peak_shares(result, scenario.contact.stiffness, applied_lag(scenario)),
            contact_facts(result))


def _facts_of(args):
    scenario_name, overrides = args
    return contact_facts(simulate(load_scenario(scenario_name, overrides)))


def _pool():
    """The sweeps' local pool (spawned workers, recycled: Drake keeps every Python system)."""
    return local_executor(WORKERS)


def hover_gap(gap):
    """The overrides that hover the tool ``gap`` (m) short of the resting surface and start it
    there."""
    return {"controller.hover_z3": -gap, "tool.initial_z3": -gap}


def terms_table(scenario_name, seeds, overrides):
    with _pool() as pool:
        runs = list(pool.map(_shares_of, [(scenario_name, overrides, s) for s in range(seeds)]))
    print(f"| what made the peak (`{scenario_name}`, seeds 0-{seeds - 1}) | N, median [min, max] |")
    print("|---|---|")
    for key in runs[0][0]:
        print(f"| {key} | {spread_text([shares[key] for shares, _ in runs], _newtons)} |")
    facts = np.array([facts for _, facts in runs])
    print(f"| first contact less turnaround, ms | "
          f"{spread_text(1e3 * (facts[:, 0] - facts[:, 1]), lambda v: f'{v:.1f}')} |")
    print(f"| peak less first contact, ms | "
          f"{spread_text(1e3 * (facts[:, 4] - facts[:, 0]), lambda v: f'{v:.1f}')} |")


def _newtons(value):
    return f"{value:+.1f}"


def contact_time_table(scenario_name, starts, gaps, overrides):
    """The peak against the first contact's time less the turnaround, over start times (at the
    scenario's gap), hover gaps (at its start time) and the other reading of the d error."""
    cases = [(f"start {start:g} s", {**overrides, "controller.start_time": start})
             for start in starts]
    cases += [(f"gap {1e3 * gap:g} mm", {**overrides, **hover_gap(gap)}) for gap in gaps]
    cases.append(("d error in the law only", {**overrides, "model.observer_damping": 3.0}))
    with _pool() as pool:
        facts = list(pool.map(_facts_of, [(scenario_name, case) for _, case in cases]))
    rows = sorted(zip(cases, facts), key=lambda row: row[1][0] - row[1][1])
    print(f"| varied (`{scenario_name}`, seed 0) | first contact less turnaround | closing speed "
          f"at contact | the box's speed at contact | peak |")
    print("|---|---|---|---|---|")
    for (label, _), (first, turn, closing, peak, _, box) in rows:
        print(f"| {label} | {1e3 * (first - turn):+.1f} ms | {closing:.3f} m/s | {box:+.3f} m/s "
              f"| {peak:.1f} N |")
    # The other reading's peak against the start times' at its own contact offset: what the
    # earlier contact alone accounts for.
    offsets = [(f[0] - f[1], f[3]) for (label, _), f in rows if label.startswith("start ")]
    offsets.sort()
    (_, d_facts), = [(label, f) for (label, _), f in rows if label.startswith("d error")]
    at = d_facts[0] - d_facts[1]
    print(f"\nAlong the start times, at the d reading's contact offset ({1e3 * at:+.1f} ms), the "
          f"peak interpolates to {np.interp(at, *zip(*offsets)):.1f} N; the d reading's own peak "
          f"is {d_facts[3]:.1f} N.")


def gap_table(scenario_name, gaps, overrides):
    """The peak against the hover gap, with the closing speed (z4 - z2) and the time at first
    contact: one Markdown table (seed 0)."""
    print("| hover gap | closing speed at first contact | first contact | peak |")
    print("|---|---|---|---|")
    cases = [(scenario_name, {**overrides, **hover_gap(gap)}) for gap in gaps]
    with _pool() as pool:
        for gap, (first, _, closing, peak, *_) in zip(gaps, pool.map(_facts_of, cases)):
            print(f"| {1e3 * gap:g} mm | {closing:.3f} m/s | {first:.4f} s | {peak:.1f} N |")


# The open choices the peak depends on, each over a range: (title, [(value shown, overrides)]),
# the scenario's value first. The starts are a fifth of the box's 0.444 s period apart.
BANDS = (
    ("hover gap", [(f"{1e3 * g:g} mm", hover_gap(g)) for g in (0.05, 0.03, 0.04, 0.06)]),
    ("model contact's smoothing width", [(f"{1e3 * w:g} mm", {"model.contact.transition": w})
                                         for w in (0.001, 0.0005, 0.0015, 0.002)]),
    ("start of the law (phase of the oscillation)",
     [(f"{s:g} s", {"controller.start_time": s}) for s in (2.0, 2.089, 2.178, 2.266, 2.355)]),
    ("d reading", [("error in law and observer", {}),
                   ("error in the law only", {"model.observer_damping": 3.0})]),
)


def _peak_of(args):
    scenario_name, overrides = args
    return simulate(load_scenario(scenario_name, overrides)).metrics()["peak_force"]


def bands_table(scenario_name, seeds, overrides):
    cases = [(band, index, seed) for band, (_, values) in enumerate(BANDS)
             for index in range(len(values)) for seed in range(seeds)]
    with _pool() as pool:
        peaks = list(pool.map(_peak_of, [
            (scenario_name, {**overrides, **BANDS[band][1][index][1], "seed": seed})
            for band, index, seed in cases]))
    print(f"| open choice (`{scenario_name}`, seeds 0-{seeds - 1}) | value | peak, median [min, "
          f"max] | band over the choice |")
    print("|---|---|---|---|")
    for band, (title, values) in enumerate(BANDS):
        of_band = [peak for (b, _, _), peak in zip(cases, peaks) if b == band]
        for index, (shown, _) in enumerate(values):
            of_value = [peak for (b, i, _), peak in zip(cases, peaks) if (b, i) == (band, index)]
            mark = " (scenario)" if index == 0 else ""
            band_text = f"{min(of_band):.1f}-{max(of_band):.1f} N" if index == 0 else ""
            print(f"| {title if index == 0 else ''} | {shown}{mark} | "
                  f"{spread_text(of_value, lambda v: f'{v:.1f} N')} | {band_text} |")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="paper")
    parser.add_argument("--set", dest="overrides", action="append", default=[])
    parser.add_argument("--seeds", type=int, default=None,
                        help="seeds 0 to N-1 (default: 10 with --terms, 5 with --bands)")
    what = parser.add_mutually_exclusive_group(required=True)
    what.add_argument("--terms", action="store_true", help="what made the peak, over the seeds")
    what.add_argument("--contact-times", action="store_true",
                      help="the peak against the first contact less the turnaround")
    what.add_argument("--gaps", type=float, nargs="+", help="hover gaps (m): the peak against them")
    what.add_argument("--bands", action="store_true", help="the peak over each open choice")
    args = parser.parse_args()
    overrides = dict(item.split("=", 1) for item in args.overrides)
    if args.terms:
        terms_table(args.scenario, args.seeds or 10, overrides)
    elif args.contact_times:
        contact_time_table(args.scenario, np.round(np.arange(1.90, 2.0501, 0.01), 3),
                           (0.03, 0.04, 0.06), overrides)
    elif args.gaps:
        gap_table(args.scenario, args.gaps, overrides)
    else:
        bands_table(args.scenario, args.seeds or 5, overrides)


if __name__ == "__main__":
    main()
