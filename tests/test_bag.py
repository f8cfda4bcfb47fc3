"""run.mcap (a run as a ROS 2 bag) and replay (a bag through the tracker, the observer and the
law): the recorder and player systems, the bag read with rosbags alone, the round trip, and bad
input."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource
from rosbags.highlevel import AnyReader

from active_damping.diagrams.commands.cli import main
from active_damping.systems.recording import SignalRecorder, StampedPlayer, stamp_ns

ROOT = Path(__file__).resolve().parents[1]
# A short run of the law: it starts at 2 s.
SHORT = ["--set", "simulation.duration=2.3"]


def test_the_player_shows_the_latest_sample_and_holds_one_on_its_clock():
    stamps = np.array([0, 4_000_000, 8_000_000], dtype=np.int64)
    player = StampedPlayer({"force": (stamps, [[1.0], [2.0], [3.0]])}, held=("force",),
                           period=0.004, before={"force": [-1.0]})
    context = player.CreateDefaultContext()
    for time, expected in ((0.0, 1.0), (0.0039, 1.0), (0.004, 2.0), (0.01, 3.0)):
        context.SetTime(time)
        assert player.GetOutputPort("force").Eval(context)[0] == expected
    simulator = Simulator(player)
    simulator.AdvanceTo(0.006)
    # The hold took the sample of 0.004 at 0.004.
    held = player.GetOutputPort("force_held").Eval(simulator.get_context())[0]
    assert held == 2.0
    with pytest.raises(ValueError, match="stamps must increase"):
        StampedPlayer({"force": (stamps[::-1], [[1.0], [2.0], [3.0]])})


def test_the_player_shows_each_frame_with_its_stamp():
    frames = [np.full((4, 5, 4), value, dtype=np.uint8) for value in (10, 20)]
    player = StampedPlayer({}, frames=(np.array([0, 40_000_000]), frames))
    context = player.CreateDefaultContext()
    context.SetTime(0.039)
    assert player.GetOutputPort("color_image").Eval(context).data[0, 0, 0] == 10
    assert player.GetOutputPort("image_time").Eval(context)[0] == 0.0
    context.SetTime(0.05)
    assert player.GetOutputPort("color_image").Eval(context).data[0, 0, 0] == 20
    assert player.GetOutputPort("image_time").Eval(context)[0] == pytest.approx(0.04)


class _Sink:
    def __init__(self):
        self.samples = []

    def record(self, time, samples):
        for name, values in samples.items():
            self.samples.append((name, round(time, 9), list(values)))


def test_the_recorder_samples_its_inputs_at_its_instants_and_only_with_a_sink():
    builder = DiagramBuilder()
    source = builder.AddSystem(ConstantVectorSource([1.0, 2.0]))
    recorder = builder.AddSystem(SignalRecorder({"pair": 2}, period=0.004))
    builder.Connect(source.get_output_port(), recorder.GetInputPort("pair"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(0.01)
    sink = _Sink()
    recorder.attach(sink)
    simulator.AdvanceTo(0.02)
    assert [time for _, time, _ in sink.samples] == [0.012, 0.016, 0.02]
    assert all(values == [1.0, 2.0] for _, _, values in sink.samples)


def _cli(*arguments):
    return subprocess.run([sys.executable, "-m", "active_damping", *arguments], cwd=ROOT,
                          capture_output=True, text=True)


@pytest.fixture(scope="module")
def rendered_run(tmp_path_factory):
    """paper_improved, rendered, seed 1, through the law's start: its folder."""
    out = tmp_path_factory.mktemp("rendered") / "run"
    assert main(["run", "paper_improved", "--out", str(out), "--quiet", "--set", "seed=1",
                 *SHORT]) == 0
    return out


@pytest.fixture(scope="module")
def synthetic_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("synthetic") / "run"
    assert main(["run", "paper_improved_synthetic", "--out", str(out), "--quiet",
                 *SHORT]) == 0
    return out


def _topics(path):
    with AnyReader([path]) as reader:
        topics = {c.topic: (c.msgtype, c.msgcount) for c in reader.connections}
        stamps = {}
        logged = []
        for connection, log_time, raw in reader.messages():
            logged.append(log_time)
            message = reader.deserialize(raw, connection.msgtype)
            header = getattr(message, "header", None)
            if header is not None:
                stamps.setdefault(connection.topic, []).append(
                    (log_time, header.stamp.sec * 10**9 + header.stamp.nanosec))
    return topics, stamps, logged


@pytest.mark.slow
def test_a_runs_bag_opens_with_rosbags_alone(rendered_run):
    topics, stamps, logged = _topics(rendered_run / "run.mcap")
    # A sample a force-sensor instant, 0 to 2.3 s (the last instant, k 0.004 in floating point,
    # may fall just after the end).
    samples = topics["/force_torque"][1]
    assert samples in (round(2.3 / 0.004), round(2.3 / 0.004) + 1)
    # What replay reads, at every sample; what a viewer shows, every 16 ms; states on change.
    for topic, kind in (("/force_torque", "geometry_msgs/msg/WrenchStamped"),
                        ("/tool/normal_state", "sensor_msgs/msg/JointState")):
        assert topics[topic] == (kind, samples), topic
    viewed = topics["/box/estimate"][1]
    assert viewed in (round(2.3 / 0.016), round(2.3 / 0.016) + 1)
    for topic, kind in (("/box/estimate", "geometry_msgs/msg/PointStamped"),
                        ("/box/true", "geometry_msgs/msg/PointStamped"),
                        ("/law/desired_force", "std_msgs/msg/Float64"),
                        ("/law/tool_acceleration", "std_msgs/msg/Float64"),
                        ("/joint_states", "sensor_msgs/msg/JointState"),
                        ("/tf", "tf2_msgs/msg/TFMessage")):
        assert topics[topic] == (kind, viewed), topic
    # The law's phases: hover, approach, contact, damping at 2 s.
    assert topics["/law/phase"][0] == "std_msgs/msg/Int32" and topics["/law/phase"][1] >= 2
    assert topics["/supervisor/mode"] == ("std_msgs/msg/Int32", 1)
    # A frame a capture, but the last (tracked after the run's end).
    frames = round(2.3 / 0.04)
    assert topics["/camera/image"] == ("sensor_msgs/msg/Image", frames)
    assert topics["/camera/camera_info"] == ("sensor_msgs/msg/CameraInfo", frames)
    assert topics["/tf_static"][1] == 1
    assert 0 < topics["/box/tracked"][1] <= frames
    # Time order, every stamp its log time but a measurement's (logged when it arrived).
    assert logged == sorted(logged)
    for topic, pairs in stamps.items():
        if topic == "/box/tracked":
            assert all(0 < log - stamp <= 0.08e9 for log, stamp in pairs)
        elif topic != "/tf_static":
            assert all(log == stamp for log, stamp in pairs), topic
    assert [stamp for _, stamp in stamps["/camera/image"]] == [stamp_ns(0.04 * k)
                                                               for k in range(frames)]


def _replayed(run, out, *arguments):
    """Replays a run folder's own bag under its own scenario into ``out``: (the run's log, the
    replay's)."""
    assert main(["replay", str(run / "run.mcap"), "--scenario", str(run / "scenario.yaml"),
                 *arguments, "--out", str(out)]) == 0
    return np.load(run / "log.npz"), np.load(out / "replay.npz")


@pytest.mark.slow
def test_replay_of_a_rendered_run_gives_the_runs_own_estimate_and_law(rendered_run, tmp_path):
    out = tmp_path / "replayed"
    run, replayed = _replayed(rendered_run, out)
    assert np.array_equal(run["time"], replayed["time"])
    assert np.max(np.abs(run["z1_estimate"] - replayed["z1_estimate"])) <= 1e-6
    # The same tool state at every sample, so the same desired force.
    assert np.array_equal(run["z3"], replayed["z3"])
    assert np.array_equal(run["desired_force"], replayed["desired_force"])
    assert np.nanmax(replayed["desired_force"]) > 30.0     # the law ran
    for name in ("replay.csv", "metrics.json", "estimate.png", "law.png", "report.html",
                 "topics.yaml", "scenario.yaml"):
        assert (out / name).is_file(), name


@pytest.mark.slow
def test_replay_of_a_synthetic_run_from_its_tracked_positions(synthetic_run, tmp_path):
    run, replayed = _replayed(synthetic_run, tmp_path / "replayed")
    assert np.max(np.abs(run["z1_estimate"] - replayed["z1_estimate"])) <= 1e-6
    assert np.array_equal(run["desired_force"], replayed["desired_force"])


def test_a_bag_without_images_is_small(tmp_path):
    out = tmp_path / "run"
    assert main(["run", "paper_improved_synthetic", "--out", str(out), "--quiet"]) == 0
    assert (out / "run.mcap").stat().st_size < 5e6
    assert main(["run", "paper_improved_synthetic", "--out", str(tmp_path / "none"), "--quiet",
                 "--bag", "none", *SHORT]) == 0
    assert not (tmp_path / "none" / "run.mcap").exists()


@pytest.mark.slow
def test_no_images_leaves_out_the_frames(tmp_path):
    out = tmp_path / "run"
    assert main(["run", "paper_improved", "--out", str(out), "--quiet", "--bag", "no-images",
                 "--set", "simulation.approach_only=true", "--set",
                 "simulation.duration=0.3"]) == 0
    topics, _, _ = _topics(out / "run.mcap")
    assert "/camera/image" not in topics and "/box/tracked" in topics


def _one_line_exit_2(result, *words):
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    for word in words:
        assert word in lines[0], lines[0]


def test_a_file_that_is_not_a_bag(tmp_path):
    fake = tmp_path / "fake.mcap"
    fake.write_text("not a bag\n")
    _one_line_exit_2(_cli("replay", str(fake), "--scenario", "paper_improved_synthetic",
                          "--out", str(tmp_path / "out")), "not a ROS 2 bag")
    _one_line_exit_2(_cli("replay", str(tmp_path / "missing.mcap"), "--scenario",
                          "paper_improved_synthetic", "--out", str(tmp_path / "out")),
                     "not found")
    assert not (tmp_path / "out").exists()


def _bag_with(path, topics):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    T = store.types
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        for topic in topics:
            connection = writer.add_connection(topic, "sensor_msgs/msg/JointState",
                                               typestore=store)
            message = T["sensor_msgs/msg/JointState"](
                header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](
                    sec=0, nanosec=0), frame_id=""), name=["tool_normal"],
                position=np.zeros(1), velocity=np.zeros(1), effort=np.zeros(0))
            writer.write(connection, 0, store.serialize_cdr(message,
                                                            "sensor_msgs/msg/JointState"))
    return path


def test_a_bag_with_no_wrench_and_a_map_naming_what_the_bag_lacks(tmp_path):
    bag = _bag_with(tmp_path / "cell", ["/tool/normal_state"])
    _one_line_exit_2(_cli("replay", str(bag), "--scenario", "paper_improved_synthetic",
                          "--out", str(tmp_path / "out")),
                     "no topic /force_torque", "wrench", "it holds /tool/normal_state")
    topics = tmp_path / "topics.yaml"
    topics.write_text("wrench: /tool/normal_state\n")
    _one_line_exit_2(_cli("replay", str(bag), "--scenario", "paper_improved_synthetic",
                          "--topics", str(topics), "--out", str(tmp_path / "out")),
                     "/tool/normal_state", "sensor_msgs/msg/JointState",
                     "not geometry_msgs/msg/WrenchStamped")
    topics.write_text("wrenches: /ft\n")
    _one_line_exit_2(_cli("replay", str(bag), "--scenario", "paper_improved_synthetic",
                          "--topics", str(topics), "--out", str(tmp_path / "out")),
                     "--topics", "wrenches")


@pytest.mark.slow
def test_images_of_another_size_than_the_scenarios_camera(rendered_run, tmp_path):
    _one_line_exit_2(_cli("replay", str(rendered_run / "run.mcap"), "--scenario",
                          str(rendered_run / "scenario.yaml"), "--set",
                          "sensing.measurement.camera.width=320", "--out", str(tmp_path / "o")),
                     "640x480", "320x480", "sensing.measurement.camera")


def test_a_law_that_reads_the_true_state_cannot_be_replayed(synthetic_run, tmp_path):
    _one_line_exit_2(_cli("replay", str(synthetic_run / "run.mcap"), "--scenario",
                          "paper_improved_synthetic", "--set", "controller.type=full_state",
                          "--out", str(tmp_path / "o")), "full_state", "true")


def test_the_foxglove_layout_shows_topics_a_run_writes():
    import json

    from active_damping.diagrams.running.bag import TOPICS

    layout = json.loads((ROOT / "docs" / "data" / "foxglove_layout.json").read_text())
    named = []
    for panel in layout["configById"].values():
        if "imageMode" in panel:
            named.append(panel["imageMode"]["imageTopic"])
        named += [path["value"].split(".")[0] for path in panel.get("paths", [])]
        named += list(panel.get("topics", {}))
    assert named and set(named) <= set(TOPICS.values())


def test_an_interrupted_run_leaves_no_bag(tmp_path, monkeypatch):
    from active_damping.diagrams.commands import cli

    def interrupted(*arguments, **keywords):
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "run_simulation", interrupted)
    out = tmp_path / "run"
    assert main(["run", "paper_improved_synthetic", "--out", str(out), "--quiet"]) == 130
    assert not out.exists() or not any(out.rglob("*.mcap"))


@pytest.mark.slow
def test_the_tools_state_from_its_pose_in_tf(synthetic_run, tmp_path):
    # A cell's bag has the tool's pose (here /tf's tool_tip, every 16 ms), not its normal state:
    # z3 along the normal, z4 by differences; the estimate does not read the tool.
    topics = tmp_path / "topics.yaml"
    topics.write_text("tool_pose: /tf\ntool_frame: tool_tip\n")
    run, replayed = _replayed(synthetic_run, tmp_path / "replayed", "--topics", str(topics))
    assert np.max(np.abs(run["z1_estimate"] - replayed["z1_estimate"])) <= 1e-6
    # Held over the 16 ms between poses, the tool moving at up to about 0.2 m/s.
    assert np.max(np.abs(run["z3"] - replayed["z3"])) <= 0.005
    assert not np.array_equal(run["z3"], replayed["z3"])
    topics.write_text("tool_pose: /tf\ntool_frame: gripper\n")
    result = _cli("replay", str(synthetic_run / "run.mcap"), "--scenario",
                  str(synthetic_run / "scenario.yaml"), "--topics", str(topics),
                  "--out", str(tmp_path / "o"))
    _one_line_exit_2(result, "/tf", "gripper", "topics.tool_frame")


def test_a_bag_whose_writer_fails_says_why(tmp_path):
    from active_damping.diagrams.running.bag import BagLayout
    from active_damping.diagrams.running.bag_deferred import DeferredBag

    bag = DeferredBag(tmp_path / "missing" / "run.mcap", BagLayout((0, 0, -1), (1, 0, 0.2),
                                                                    (1, 0, 0.4)))
    bag.record(0.0, {"force_sample": np.array([1.0])})
    job = bag.write_in_background()
    with pytest.raises(OSError, match="run.mcap: FileNotFoundError"):
        job.wait()
    job.cancel()          # a finished writer: nothing to stop
    good = DeferredBag(tmp_path / "run.mcap", BagLayout((0, 0, -1), (1, 0, 0.2), (1, 0, 0.4)))
    for k in range(3):
        good.record(0.004 * k, {"force_sample": np.array([float(k)]),
                                "tool_state": np.array([0.01, 0.0])})
    good.write_in_background().wait()
    topics, _, _ = _topics(tmp_path / "run.mcap")
    assert topics["/force_torque"] == ("geometry_msgs/msg/WrenchStamped", 3)


def _cell_bag(path, start_ns, seconds=0.3):
    """A cell's bag: a wrench and the tool's state every 4 ms and a tracked box centre every
    40 ms, stamped from ``start_ns`` (a wall clock's)."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    T = store.types

    def header(ns):
        return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](
            sec=ns // 10**9, nanosec=ns % 10**9), frame_id="world")

    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        kinds = {"/force_torque": "geometry_msgs/msg/WrenchStamped",
                 "/tool/normal_state": "sensor_msgs/msg/JointState",
                 "/box/tracked": "geometry_msgs/msg/PointStamped"}
        connections = {topic: writer.add_connection(topic, kind, typestore=store)
                       for topic, kind in kinds.items()}
        vector = T["geometry_msgs/msg/Vector3"]
        for k in range(round(seconds / 0.004) + 1):
            ns = start_ns + k * 4_000_000
            messages = {
                "/force_torque": T["geometry_msgs/msg/WrenchStamped"](
                    header=header(ns), wrench=T["geometry_msgs/msg/Wrench"](
                        force=vector(0.0, 0.0, 0.0), torque=vector(0.0, 0.0, 0.0))),
                "/tool/normal_state": T["sensor_msgs/msg/JointState"](
                    header=header(ns), name=["tool_normal"], position=np.array([-0.05]),
                    velocity=np.zeros(1), effort=np.zeros(0))}
            if k % 10 == 0:
                messages["/box/tracked"] = T["geometry_msgs/msg/PointStamped"](
                    header=header(ns), point=T["geometry_msgs/msg/Point"](x=1.0, y=0.0, z=0.2))
            for topic, message in messages.items():
                writer.write(connections[topic], ns + (20_000_000 if topic == "/box/tracked"
                                                       else 0),
                             store.serialize_cdr(message, kinds[topic]))
    return path


def test_a_cells_bag_stamped_with_its_wall_clock_replays_from_its_first_wrench(tmp_path):
    import json

    start = 1_766_400_000_123_456_789          # 2025-12-22, in ns since 1970
    bag = _cell_bag(tmp_path / "cell", start)
    out = tmp_path / "replayed"
    assert main(["replay", str(bag), "--scenario", "paper_improved_synthetic",
                 "--out", str(out)]) == 0
    replayed = np.load(out / "replay.npz")
    assert replayed["time"][0] == 0.0 and replayed["time"][-1] == pytest.approx(0.3)
    # The frames are fused at their own stamps, from the bag's time 0.
    fused = replayed["measurement_time"][np.isfinite(replayed["measurement_time"])]
    assert set(np.round(fused, 9)) == {round(0.04 * k, 9) for k in range(8)}
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["bag_start"] == pytest.approx(start * 1e-9)
    assert metrics["frames_accepted"] >= 5


def test_a_topic_map_that_is_not_yaml_or_not_readable(tmp_path):
    bag = _cell_bag(tmp_path / "cell", 0, seconds=0.02)
    topics = tmp_path / "topics.yaml"
    for text, says in (("wrench: [unclosed\n", "--topics"),
                       ("force_axis: x\n", "force_axis"),
                       ("force_axis: [0, 0]\n", "force_axis")):
        topics.write_text(text)
        _one_line_exit_2(_cli("replay", str(bag), "--scenario", "paper_improved_synthetic",
                              "--topics", str(topics), "--out", str(tmp_path / "o")), says)


def _tool_states_agree(run, scenario_name=None):
    from active_damping.diagrams.running.bag_reader import TopicMap, read_recording
    from active_damping.diagrams.scenario.schema import load_scenario

    scenario = load_scenario(str(run / "scenario.yaml"))
    normal = read_recording(run / "run.mcap", TopicMap(), scenario)
    joints = read_recording(run / "run.mcap", TopicMap(joint_states="/joint_states"), scenario)
    by_stamp = dict(zip(normal.tool_state[0].tolist(), normal.tool_state[1]))
    common = [(by_stamp[t], z) for t, z in zip(joints.tool_state[0].tolist(),
                                               joints.tool_state[1]) if t in by_stamp]
    assert len(common) >= 15
    return max(float(np.max(np.abs(np.asarray(a) - b))) for a, b in common)


@pytest.mark.slow
def test_the_tools_state_from_the_arms_joint_states(synthetic_run, tmp_path):
    # The planar arm's joints (every 16 ms in a run's bag) through the scenario's own arm model
    # give the tool's normal state the run recorded at the same instants.
    assert _tool_states_agree(synthetic_run) <= 1e-9
    out = tmp_path / "panda"
    assert main(["run", "paper_panda_synthetic", "--out", str(out), "--quiet", "--set",
                 "simulation.approach_only=true", "--set", "simulation.duration=0.3"]) == 0
    assert _tool_states_agree(out) <= 1e-9
    topics = tmp_path / "topics.yaml"
    topics.write_text("joint_states: /joint_states\n")
    _one_line_exit_2(_cli("replay", str(synthetic_run / "run.mcap"), "--scenario",
                          "paper_drake_synthetic", "--topics", str(topics),
                          "--out", str(tmp_path / "o")), "joint_states", "arm")
    _one_line_exit_2(_cli("replay", str(out / "run.mcap"), "--scenario",
                          str(synthetic_run / "scenario.yaml"), "--topics", str(topics),
                          "--out", str(tmp_path / "o")), "lacks the arm's joints")
