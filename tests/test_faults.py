"""Each fault does what it says, and shows in the log where it acts."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from active_damping.diagrams.running.simulation import simulate
from active_damping.diagrams.scenario.schema import ScenarioError, load_scenario
from active_damping.systems.sensing.faults import (DROPPED, LATE, NO_FAULT, OUT_OF_ORDER, OUTLIER, MeasurementFaults,
                            PushForce)
from active_damping.systems.sensing.force_sensor import ForceSensor

SYNTHETIC = {"simulation.duration": 1.5, "simulation.approach_only": True}


def frame_faults(result):
    """The fault of every frame the observer read (at the multiples of 40 ms)."""
    reads = np.isclose(np.mod(result.time + 1e-9, 0.04), 0.0, atol=1e-6) & (result.time > 0)
    return result.extra["measurement_fault"][reads]


def test_frame_drops_at_random_and_in_a_window():
    result = simulate(load_scenario("paper_synthetic", {
        **SYNTHETIC, "simulation.duration": 6.0, "simulation.approach_only": False,
        "faults.frame_drop_rate": 0.3, "faults.frame_drop_window": [1.0, 1.4]}))
    faults = frame_faults(result)
    # Every frame captured in [1.0, 1.4) is lost: those the observer reads 40 ms later (reads 26
    # to 35).
    assert np.all(faults[25:35] == DROPPED) and faults[24] != DROPPED
    outside = np.concatenate([faults[:25], faults[35:]])
    assert 0.2 < np.mean(outside == DROPPED) < 0.4
    # A dropped frame reaches the observer as invalid: no measured position in the log.
    dropped = result.extra["measurement_fault"] == DROPPED
    assert np.all(np.isnan(result.extra["z1_measured"][dropped]))


class FrameSource(LeafSystem):
    """A tracker's timing: the frame captured at k * period is ready 38 ms later, its z the
    capture time."""

    def __init__(self, period=0.04):
        super().__init__()
        self._frame = self.DeclareDiscreteState([np.nan])
        self.DeclarePeriodicDiscreteUpdateEvent(period, period - 0.002, self._ready)
        self._lag = period - 0.002
        time = {self.xd_ticket()}
        self.DeclareVectorOutputPort("position_measurement", 3, lambda context, out: out.SetFromVector(
            [1.0, 0.0, np.nan_to_num(context.get_discrete_state(self._frame).GetAtIndex(0))]),
            prerequisites_of_calc=time)
        self.DeclareVectorOutputPort("measurement_covariance", 9, lambda context, out:
                                     out.SetFromVector(np.eye(3).ravel() * 1e-8))
        self.DeclareVectorOutputPort("measurement_valid", 1, lambda context, out: out.SetAtIndex(
            0, float(np.isfinite(context.get_discrete_state(self._frame).GetAtIndex(0)))),
            prerequisites_of_calc=time)
        self.DeclareStateOutputPort("measurement_time", self._frame)

    def _ready(self, context, discrete_state):
        discrete_state.get_mutable_vector().SetAtIndex(0, context.get_time() - self._lag)


class FrameReader(LeafSystem):
    """An observer's timing: reads the frame every step, records the first read of each."""

    def __init__(self, step=0.004):
        super().__init__()
        self.ports = {name: self.DeclareVectorInputPort(name, size) for name, size in (
            ("position_measurement", 3), ("measurement_valid", 1), ("measurement_time", 1),
            ("fault", 1))}
        self.seen, self._last = [], None
        self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(step, 0.0, self._read)

    def _read(self, context, discrete_state):
        stamp = self.ports["measurement_time"].Eval(context)[0]
        if stamp == stamp and stamp != self._last:
            self.seen.append((context.get_time(), stamp,
                              self.ports["position_measurement"].Eval(context)[2],
                              self.ports["measurement_valid"].Eval(context)[0],
                              self.ports["fault"].Eval(context)[0]))
            self._last = stamp


def run_link(link, duration=2.4):
    """The frames a reader on the 4 ms clock sees through ``link``, fed a frame a period by a
    tracker: [(read time, capture time, z, valid, fault)], each at its first read."""
    builder = DiagramBuilder()
    source = builder.AddSystem(FrameSource())
    builder.AddSystem(link)
    reader = builder.AddSystem(FrameReader())
    for name in ("position_measurement", "measurement_covariance", "measurement_valid",
                 "measurement_time"):
        builder.Connect(source.GetOutputPort(name), link.GetInputPort(name))
    for name in ("position_measurement", "measurement_valid", "measurement_time", "fault"):
        builder.Connect(link.GetOutputPort(name), reader.ports[name])
    Simulator(builder.Build()).AdvanceTo(duration)
    return reader.seen


def test_the_link_hands_frames_on_at_their_arrival_with_their_true_capture_times():
    plain = run_link(MeasurementFaults(0.04))
    # With no fault a frame reaches the reader as it comes: 40 ms after its capture.
    assert all(np.isclose(t - stamp, 0.04) and fault == NO_FAULT for t, stamp, *_, fault in plain)
    delayed = run_link(MeasurementFaults(0.04, latency=0.104))
    assert all(np.isclose(t - stamp, 0.144) for t, stamp, *_ in delayed)
    assert len(delayed) == len(plain) - 2          # the last two still on their way
    offset = run_link(MeasurementFaults(0.04, timestamp_offset=-0.01))
    assert all(np.isclose(t - stamp, 0.05) for t, stamp, *_ in offset)


def test_the_link_moves_outliers_and_loses_frames_by_the_draws_of_their_index():
    link = MeasurementFaults(0.04, seed=4, outlier_rate=0.3, outlier_magnitude=0.02,
                             drop_rate=0.2)
    seen = run_link(link)
    faults = [fault for *_, fault in seen]
    assert faults.count(OUTLIER) > 5 and faults.count(DROPPED) > 5
    for t, stamp, z, valid, fault in seen:
        expected, displacement, _, _ = link.fate_of(link.frame_index(stamp))
        assert fault == expected
        if fault == OUTLIER:
            assert abs(z - stamp) == pytest.approx(abs(displacement[2]))
            assert np.linalg.norm(displacement) == pytest.approx(0.02)
        elif fault == DROPPED:
            assert valid == 0.0
        else:
            assert z == stamp and valid == 1.0


def test_late_frames_arrive_in_order_and_out_of_order_frames_after_the_next():
    late = run_link(MeasurementFaults(0.04, seed=1, late_rate=0.3, late_delay=0.08))
    stamps = [stamp for _, stamp, *_ in late]
    # Nothing is lost, the order is kept, a late frame and those behind it come later.
    assert stamps == sorted(stamps) and len(stamps) >= 57
    assert any(fault == LATE and np.isclose(t - stamp, 0.12) for t, stamp, *_, fault in late)
    assert all(t - stamp >= 0.04 - 1e-9 for t, stamp, *_ in late)
    swapped = run_link(MeasurementFaults(0.04, seed=2, out_of_order_rate=0.3))
    stamps = [stamp for _, stamp, *_ in swapped]
    overtaken = [(t, stamp) for t, stamp, *_, fault in swapped if fault == OUT_OF_ORDER]
    assert len(overtaken) > 5 and len(set(stamps)) == len(stamps) >= 57
    assert stamps != sorted(stamps)
    # Each overtaken frame comes one period and one step late, after the next one.
    assert all(np.isclose(t - stamp, 0.084) for t, stamp in overtaken)


def test_no_frame_is_lost_when_late_ones_and_jittered_ones_meet():
    seen = run_link(MeasurementFaults(0.04, seed=3, out_of_order_rate=0.5, jitter=0.02))
    stamps = [stamp for _, stamp, *_ in seen]
    reads = [t for t, *_ in seen]
    assert len(set(stamps)) == len(stamps) >= 56
    assert len(set(np.round(reads, 6))) == len(reads)      # one frame a read


def test_the_true_camera_delay_is_the_one_asked_for():
    scenario = load_scenario("paper_synthetic", {
        **SYNTHETIC, "faults.camera_delay": 0.064,
        "sensing.measurement.noise_std": [1e-9, 1e-9, 1e-9]})
    result = simulate(scenario)
    t, stamps = result.time, result.extra["measurement_time"]
    new = np.flatnonzero(np.isfinite(stamps[1:]) & (stamps[1:] != stamps[:-1])) + 1
    new = new[t[new] > 0.2]
    # Each frame is read 64 ms after its capture (the observer models 40 ms), and is the box at
    # its capture time, the time it is stamped with.
    np.testing.assert_allclose(t[new] - stamps[new], 0.064, atol=1e-9)
    measured = result.extra["z1_measured"][new]
    np.testing.assert_allclose(measured, np.interp(stamps[new], t, result.z1), atol=1e-5)
    assert np.max(np.abs(measured - np.interp(t[new] - 0.040, t, result.z1))) > 2e-3
    with pytest.raises(ScenarioError, match="faults.camera_delay: .* beyond the observer's "
                                            "history"):
        load_scenario("paper_synthetic", {"faults.camera_delay": 0.3})
    with pytest.raises(ScenarioError, match="faults.timestamp_offset: .* history"):
        load_scenario("paper_synthetic", {"faults.timestamp_offset": -0.25})


def test_force_sensor_bias_drift_and_scale():
    sensor = ForceSensor(0.004, bias=1.0, drift=0.5, scale_error=0.1)
    assert sensor.reading(20.0, 2.0) == pytest.approx(1.1 * 20.0 + 1.0 + 0.5 * 2.0)
    result = simulate(load_scenario("paper_synthetic", {
        **SYNTHETIC, "faults.force_bias": 1.0}))
    # Out of contact the sensor reads the bias.
    np.testing.assert_allclose(result.measured_force[result.time > 0.01], 1.0)


def test_a_push_moves_the_box():
    push = PushForce(20.0, 0.5, 0.1)
    context = push.CreateDefaultContext()
    simulator = Simulator(push, context)
    values = []
    for t in (0.4, 0.52, 0.59, 0.61, 0.9):
        simulator.AdvanceTo(t)
        values.append(push.get_force_output_port().Eval(context)[0])
    assert values == [0.0, 20.0, 20.0, 0.0, 0.0]
    quiet = simulate(load_scenario("paper_synthetic", {**SYNTHETIC, "controller.type": "hover"}))
    pushed = simulate(load_scenario("paper_synthetic", {
        **SYNTHETIC, "controller.type": "hover", "faults.push_force": 20.0,
        "faults.push_time": 0.5, "faults.push_duration": 0.1}))
    assert np.max(pushed.extra["push_force"]) == 20.0
    assert np.all(pushed.extra["push_force"][pushed.time < 0.5] == 0.0)
    # 2 N s of impulse on 10 kg: about 0.2 m/s more, some 14 mm more swing at 14 rad/s.
    assert np.max(np.abs(pushed.z1 - quiet.z1)) > 0.005


def test_torque_limits_saturate_the_arm():
    limits = [30.0, 20.0, 5.0]
    result = simulate(load_scenario("paper_synthetic", {
        "simulation.duration": 3.0, "faults.torque_limits": limits}))
    for joint, limit in enumerate(limits):
        tau = result.extra[f"tau{joint + 1}"]
        assert np.all(np.abs(tau) <= limit + 1e-9)
    assert np.any(np.isclose(np.abs(result.extra["tau1"]), 30.0))
    with pytest.raises(ScenarioError, match="faults.torque_limits: apply to the arm"):
        load_scenario("ideal", {"faults.torque_limits": limits})


@pytest.mark.slow
def test_calibration_error_and_occlusion_act_on_the_rendered_camera():
    base = {"simulation.duration": 0.6, "simulation.approach_only": True}
    clean = simulate(load_scenario("paper", base))
    shifted = simulate(load_scenario("paper", {**base,
                                               "faults.calibration_translation": [0, 0, 0.004]}))
    # A camera believed 4 mm higher sees the box 4 mm higher: 4 mm less along the normal.
    bias = np.nanmean(shifted.extra["z1_measured"][shifted.time > 0.1]
                      - clean.extra["z1_measured"][clean.time > 0.1])
    assert bias == pytest.approx(-0.004, abs=0.0005)
    occluded = simulate(load_scenario("paper", {**base, "faults.occlusion_window": [0.2, 0.5],
                                                "faults.occlusion_fraction": 0.9}))
    covered = occluded.extra["occluded"] == 1.0
    assert np.all(covered[(occluded.time > 0.2) & (occluded.time < 0.5)])
    assert not np.any(covered[occluded.time > 0.5])
    # Most of the box hidden: the tracker loses frames it tracks without the occluder.
    window = (occluded.time > 0.25) & (occluded.time <= 0.5)
    assert np.mean(np.isnan(occluded.extra["z1_measured"][window])) > 0.3
    assert not np.any(np.isnan(clean.extra["z1_measured"][window]))


def test_the_occluder_covers_the_box_for_its_window_only():
    """Occluder: perception geometry at its position (and ``occluded`` 1) from start for duration,
    far below the scene (and 0) before and after; the window is checked."""
    from pydrake.geometry import Role, SceneGraph
    from pydrake.math import RotationMatrix

    from active_damping.systems.sensing.faults import Occluder

    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    occluder = builder.AddSystem(Occluder(scene_graph, [1.0, 0.0, 0.6], RotationMatrix(),
                                          [0.2, 0.2, 0.005], start=0.3, duration=0.2))
    builder.Connect(occluder.get_geometry_pose_output_port(),
                    scene_graph.get_source_pose_port(occluder.source_id()))
    diagram = builder.Build()
    inspector = scene_graph.model_inspector()
    assert len(inspector.GetAllGeometryIds(Role.kPerception)) == 1
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    occluder_context = occluder.GetMyContextFromRoot(context)
    seen = []
    for t in (0.1, 0.35, 0.45, 0.55, 0.8):
        simulator.AdvanceTo(t)
        covered = occluder.get_occluded_output_port().Eval(occluder_context)[0]
        (pose,) = [occluder.get_geometry_pose_output_port().Eval(occluder_context).value(frame)
                   for frame in occluder.get_geometry_pose_output_port().Eval(
                       occluder_context).ids()]
        seen.append((covered, pose.translation()[2]))
    assert [covered for covered, _ in seen] == [0.0, 1.0, 1.0, 0.0, 0.0]
    assert [z for _, z in seen] == [-100.0, 0.6, 0.6, -100.0, -100.0]
    for start, duration in ((-0.1, 0.2), (0.3, 0.0)):
        with pytest.raises(Exception, match="occlusion_window"):
            Occluder(SceneGraph(), [1.0, 0.0, 0.6], RotationMatrix(), [0.2, 0.2, 0.005],
                     start=start, duration=duration)
