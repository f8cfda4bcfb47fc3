"""``active-damping replay BAG --scenario SCENARIO [--topics MAP] --out DIR``: the tracker, the
observer and the law (open loop) on a recorded ROS 2 bag (see :mod:`active_damping.diagrams.replay`).

The folder gets ``replay.csv`` and ``replay.npz`` (the estimate, the law's outputs, the
innovations' NIS and the measurements, on the scenario's log samples), ``metrics.json`` (the
observer's frame counts and, where the bag holds the truth, the estimate's error),
``estimate.png``, ``law.png``, the resolved ``scenario.yaml``, ``topics.yaml`` (the topic map
used) and ``report.html``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from active_damping.diagrams.running.results import plain, write_atomically

OUTPUT_NAMES = ("replay.csv", "replay.npz", "metrics.json", "estimate.png", "law.png",
                "scenario.yaml", "topics.yaml", "report.html")


def _metrics(data, counts, recording):
    time = data["time"]
    # Replay's time 0 is the bag's first wrench (its stamp here, s).
    metrics = {"bag_start": recording.origin_ns * 1e-9,
               "duration": float(time[-1]) if time.size else 0.0, **counts}
    if "z1_true" in data:
        from active_damping.diagrams.running.metrics import estimation_rms
        # From 0.5 s on, as a run's estimation_rms.
        metrics["estimation_rms"] = estimation_rms(time, data["z1_estimate"], data["z1_true"])
        window = time >= 0.5
        metrics["estimation_max_error"] = float(np.max(np.abs(
            data["z1_estimate"][window] - data["z1_true"][window]))) if window.any() else None
    if "desired_force" in data:
        metrics["peak_desired_force"] = float(np.max(data["desired_force"]))
    metrics["supervisor_trips"] = int(np.count_nonzero(np.diff(data["supervisor_mode"]) > 0))
    return metrics


def _plots(data, out):
    from active_damping.diagrams.running.plots import subplots

    time = data["time"]
    figure, axis = subplots(figsize=(8, 4))
    if "z1_true" in data:
        axis.plot(time, 1e3 * data["z1_true"], color="0.3", label="z1, true (the bag's)")
    axis.plot(time, 1e3 * data["z1_estimate"], label="z1, estimate (replayed)")
    axis.plot(time, 1e3 * data["z1_measured"], ".", markersize=3, label="z1, measured")
    axis.set_xlabel("t (s)")
    axis.set_ylabel("mm")
    axis.set_title("the box along the contact normal")
    axis.legend(loc="upper right")
    write_atomically(out / "estimate.png", lambda p: figure.savefig(p, format="png", dpi=110))
    figure, axes = subplots(2, 1, figsize=(8, 6))
    axes[0].plot(time, data["measured_force"], label="measured (the bag's)")
    if "desired_force" in data:
        axes[0].plot(time, data["desired_force"], label="desired (the law's)")
    axes[0].set_ylabel("N")
    axes[0].legend(loc="upper right")
    axes[1].plot(time, data["law_acceleration"], label="the law's u")
    axes[1].plot(time, data["commanded_acceleration"], "--", label="after the supervisor")
    axes[1].set_ylabel("m/s^2")
    axes[1].set_xlabel("t (s)")
    axes[1].legend(loc="upper right")
    write_atomically(out / "law.png", lambda p: figure.savefig(p, format="png", dpi=110))


def _report(out, scenario, bag, metrics, recording):
    import html

    from active_damping.diagrams.running.report import _image, _links, _page

    rows = "".join(f"<tr><td>{html.escape(key)}</td><td class=\"number\">{html.escape(str(value))}"
                   f"</td></tr>" for key, value in metrics.items())
    topics = "".join(f"<tr><td>{html.escape(topic)}</td><td>{html.escape(kind)}</td>"
                     f"<td class=\"number\">{count}</td></tr>"
                     for topic, (kind, count) in sorted(recording.topics.items()))
    body = [f"<h1>replay of {html.escape(str(bag))}</h1>",
            f"<p>The tracker, the observer and the law of scenario "
            f"{html.escape(scenario.name)}, open loop on the bag's data.</p>",
            _image(out / "estimate.png", "the estimate against the measurements and the truth"),
            _image(out / "law.png", "what the law would have commanded"),
            "<h2>Metrics</h2><table><tr><th>metric</th><th>value</th></tr>" + rows + "</table>",
            "<h2>The bag</h2><table><tr><th>topic</th><th>type</th><th>messages</th></tr>"
            + topics + "</table>",
            _links(["replay.csv", "replay.npz", "metrics.json", "scenario.yaml", "topics.yaml"])]
    text = _page(f"replay: {scenario.name}", body)
    write_atomically(out / "report.html", lambda p: Path(p).write_text(text))


def replay_command(args) -> int:
    from pydrake.common.yaml import yaml_dump_typed

    from active_damping.diagrams.replay import replay
    from active_damping.diagrams.running.bag_reader import TopicMap, load_topic_map, read_recording
    from active_damping.diagrams.running.run import write_scenario
    from active_damping.diagrams.running.run_folder import RunFolder
    from active_damping.diagrams.scenario.documents import parse_overrides
    from active_damping.diagrams.scenario.schema import load_scenario

    scenario = load_scenario(args.scenario, parse_overrides(args.overrides))
    topics = load_topic_map(args.topics)
    recording = read_recording(args.bag, topics, scenario)
    folder = RunFolder(Path(args.out), OUTPUT_NAMES, command="replay")
    out = folder.prepare()
    try:
        data, counts = replay(scenario, recording)
        names = list(data)
        write_atomically(out / "replay.csv", lambda p: np.savetxt(
            p, np.column_stack([data[name] for name in names]), delimiter=",",
            header=",".join(names), comments="", fmt="%.9g"))

        def write_npz(p):
            with open(p, "wb") as stream:
                np.savez_compressed(stream, **data)

        write_atomically(out / "replay.npz", write_npz)
        metrics = _metrics(data, counts, recording)
        text = json.dumps({"scenario": scenario.name, "bag": str(args.bag),
                           **plain(metrics, non_finite_as_none=True)}, indent=2)
        write_atomically(out / "metrics.json", lambda p: Path(p).write_text(text + "\n"))
        write_scenario(scenario, out / "scenario.yaml")
        topic_text = yaml_dump_typed(topics, schema=TopicMap)
        write_atomically(out / "topics.yaml", lambda p: Path(p).write_text(topic_text))
        _plots(data, out)
        _report(out, scenario, args.bag, metrics, recording)
        folder.commit()
    finally:
        folder.abandon()
    width = max(len(key) for key in metrics)
    for key, value in metrics.items():
        shown = f"{value * 1e3:.3f} mm" if key.startswith("estimation") and value is not None \
            else (f"{value:.2f} N" if key.endswith("force") else
                  f"{value:.3f} s" if key in ("duration", "bag_start") else str(value))
        print(f"  {key.ljust(width)}  {shown}")
    sys.stderr.flush()
    print(f"outputs in {folder.path}/", flush=True)
    return 0


def add_parser(commands):
    replay = commands.add_parser(
        "replay", help="the tracker, the observer and the law (open loop) on a recorded ROS 2 bag")
    replay.add_argument("bag", help="a ROS 2 bag: a .mcap file (run writes run.mcap) or a "
                                    "rosbag2 folder")
    replay.add_argument("--scenario", required=True,
                        help="the scenario whose tracker, observer and law run (a name or a "
                             "YAML file)")
    replay.add_argument("--topics", default=None,
                        help="a YAML topic map (wrench, force_axis, tool_state, image, tracked, "
                             "truth); default: the topics run writes")
    replay.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="KEY=VALUE", help="override a scenario field")
    replay.add_argument("--out", required=True, help="output folder")
    return replay
