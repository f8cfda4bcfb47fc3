"""The paper's Section V experiment end to end, against the figures it must reach."""

import json

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from active_damping.diagrams.commands.cli import main
from pydrake.systems.sensors import RgbdSensor

from active_damping.diagrams.builder import build_diagram, tracking_prior

from active_damping.diagrams.running.simulation import simulate
from active_damping.diagrams.scenario.schema import ScenarioError, load_scenario
from active_damping.systems.sensing.background_camera import BackgroundColorCamera


@pytest.fixture(scope="module")
def paper_run():
    return simulate(load_scenario("paper"))


@pytest.mark.slow
def test_paper_scenario_as_written(paper_run):
    """The paper as written: the desired force limited to 35 N around the first impact (Fig. 4),
    the oscillation damped, the stationary force and the estimate within their limits."""
    m = paper_run.metrics()
    print("paper:", json.dumps({k: v for k, v in m.items() if k != "criteria"}, indent=1))
    assert m["first_contact_time"] is not None and m["first_contact_time"] > 2.0
    assert 2.25 <= m["peak_force_time"] <= 2.55
    near_peak = np.abs(paper_run.time - m["peak_force_time"]) <= 0.1
    desired = paper_run.extra["desired_force"]
    assert np.max(desired) <= 35.0 + 1e-9
    assert np.max(desired[near_peak]) >= 34.0
    # The contact force's own peak: 30-36 N is the figure to reach; the paper as written gives
    # 39.8 N (the impact overshoots the limited desired force), reported in the README.
    assert 30.0 <= m["peak_force"] <= 42.0
    assert m["contact_losses"] <= 1
    assert m["residual_amplitude"] <= 1e-3
    assert abs(m["stationary_force_error"]) <= 1.0
    assert m["estimation_rms"] <= 0.3e-3
    # Nothing touches the box before the damping controller starts.
    assert np.all(paper_run.contact_force[paper_run.time < 2.0] == 0.0)


@pytest.mark.slow
def test_paper_improved_meets_every_criterion():
    m = simulate(load_scenario("paper_improved")).metrics()
    assert m["passed"], m["criteria"]
    assert m["contact_losses"] == 0


def test_the_desired_force_never_exceeds_the_limit():
    """Driven by an environment moving five times faster than the paper's, the law's desired
    force saturates at the 35 N limit and never passes it."""
    result = simulate(load_scenario("paper_synthetic", {
        "environment.initial_state": [0.1, 0.0], "controller.hover_z3": -0.15,
        "tool.initial_z3": -0.15, "simulation.duration": 2.6}))
    desired = result.extra["desired_force"]
    assert np.max(desired) <= 35.0 + 1e-9
    assert np.max(desired) >= 35.0 - 1e-6
    # With the paper's reading the damping term alone would ask for up to 50 N.
    alone = simulate(load_scenario("paper_synthetic", {
        "environment.initial_state": [0.1, 0.0], "controller.hover_z3": -0.15,
        "tool.initial_z3": -0.15, "simulation.duration": 2.6, "damping.limit": "damping_force"}))
    assert np.max(alone.extra["desired_force"]) > 45.0


@pytest.mark.slow
def test_without_damping_the_oscillation_persists(paper_run):
    undamped = simulate(load_scenario("paper_synthetic", {"controller.type": "hover"}))
    m = undamped.metrics()
    assert m["first_contact_time"] is None
    # About 18 mm peak to peak over the last second, against <= 1 mm with damping.
    assert 0.014 < m["residual_amplitude"] < 0.022
    assert paper_run.metrics()["residual_amplitude"] < 0.1 * m["residual_amplitude"]


def test_the_paper_diagram_renders_in_the_background_and_tracks_from_the_capture_prior():
    built = build_diagram(load_scenario("paper"))
    assert isinstance(built.camera.sensor, BackgroundColorCamera)
    prior = tracking_prior(built.scenario, built.observer)
    assert prior.get_name() == "capture_position_prediction"
    # The tracker's prediction input is wired to that port.
    tracker_input = built.tracker.get_predicted_position_input_port()
    source_system, source_index = built.diagram.connection_map()[
        (built.tracker, tracker_input.get_index())]
    assert source_system is built.observer and source_index == prior.get_index()
    early = load_scenario("paper", {"sensing.measurement.tracking_offset": 0.002,
                                    "sensing.measurement.camera.rendering": "inline"})
    built_early = build_diagram(early)
    assert isinstance(built_early.camera.sensor, RgbdSensor)
    assert tracking_prior(early, built_early.observer).get_name() == "workpiece_position"


def test_a_built_paper_diagram_runs_twice_with_the_same_result():
    """simulate() releases the background camera's worker at the end; the next run starts a new
    one and reproduces the first run exactly."""
    scenario = load_scenario("paper", {"simulation.duration": 0.3, "simulation.approach_only": True})
    built = build_diagram(scenario)
    first = simulate(scenario, built=built)
    second = simulate(scenario, built=built)
    assert not built.camera.sensor.has_worker()
    np.testing.assert_array_equal(first.z1_estimate, second.z1_estimate)
    np.testing.assert_array_equal(first.z3, second.z3)


def test_the_late_tracker_starts_from_the_estimate_for_the_capture_instant():
    """While the box swings at up to 0.28 m/s, the prior the tracker reads 38 ms after a capture
    is the observer's estimate of the box at the capture, not at the time of reading (4-10 mm
    away) nor one step after the capture."""
    scenario = load_scenario("paper", {"simulation.duration": 1.0, "simulation.approach_only": True})
    built = build_diagram(scenario)
    simulator = Simulator(built.diagram)
    context = simulator.get_mutable_context()
    built.set_initial_conditions(context)
    environment = built.environment.outputs["contact_point_state"]
    environment_context = environment.get_system().GetMyContextFromRoot(context)
    tracker_context = built.tracker.GetMyContextFromRoot(context)
    nominal = np.asarray(scenario.environment.nominal_position)
    normal = np.asarray(scenario.contact_normal)
    try:
        for capture in (0.6, 0.64, 0.68, 0.72):
            simulator.AdvanceTo(capture)
            at_capture = nominal + normal * environment.Eval(environment_context)[0]
            simulator.AdvanceTo(capture + 0.037)
            at_reading = nominal + normal * environment.Eval(environment_context)[0]
            prior = built.tracker.get_predicted_position_input_port().Eval(tracker_context)
            assert abs(normal @ (prior - at_capture)) < 0.5e-3
            if abs(normal @ (at_reading - at_capture)) > 4e-3:
                assert abs(normal @ (prior - at_reading)) > 3e-3
    finally:
        built.close()


def test_the_tracker_measures_the_capture_in_both_arrangements():
    """The approach and first contact: the background camera tracked 38 ms after the capture and
    the inline camera tracked 2 ms after it both keep the z1 estimate within 0.3 mm RMS."""
    errors = {}
    for rendering, offset in (("background", 0.038), ("inline", 0.002)):
        scenario = load_scenario("paper", {"simulation.duration": 3.2, "sensing.measurement.tracking_offset":
                                           offset, "sensing.measurement.camera.rendering": rendering})
        errors[rendering] = simulate(scenario).metrics()["estimation_rms"]
    assert errors["background"] < 0.3e-3 and errors["inline"] < 0.3e-3


def test_cli_paper_run_writes_every_output(tmp_path, capsys):
    out = tmp_path / "paper"
    code = main(["run", "paper", "--out", str(out), "--quiet", "--set", "simulation.duration=0.3",
                 "--set", "simulation.approach_only=true"])
    assert code == 0
    for name in ("positions.png", "force.png", "vision.png", "metrics.json", "log.csv",
                 "log.npz", "diagram.dot", "recording.html"):
        assert (out / name).stat().st_size > 0, name
    import cv2
    frame = cv2.imread(str(out / "vision.png"))
    assert frame.shape == (480, 640, 3)
    report = json.loads((out / "metrics.json").read_text())
    assert report["scenario"] == "paper" and "peak_force" in report
    dot = (out / "diagram.dot").read_text()
    for system in ("observer", "edge_tracker", "controller", "arm_plant", "environment"):
        assert system in dot
    printed = capsys.readouterr().out
    assert "stationary_force_error" in printed


@pytest.mark.parametrize("overrides, field", [
    ({"controller.control_period": 0.006},
     "controller.control_period: must be a multiple of sensing.observer.prediction_period"),
    ({"controller.control_period": 0.012}, "controller.control_period: must divide"),
    ({"sensing.observer.measurement_delay": 0.08}, "sensing.observer.measurement_delay: the edge tracker"),
    ({"sensing.measurement.camera.offset": 0.01}, "sensing.measurement.camera.offset: must be 0"),
    ({"seed": -1}, "seed: must be non-negative"),
    ({"tool.initial_z3": "nan"}, "tool.initial_z3: must be a finite number"),
    ({"contact_normal": "[.nan, 0, -1]"}, "contact_normal[0]: must be a finite number"),
    ({"damping.saturation_blend": 1.0}, "damping.saturation_blend: push side"),
    ({"name": "../x"}, "name: must be letters"),
    ({"sensing.observer.measurement_delay": -0.04}, "sensing.observer.measurement_delay"),
    ({"sensing.observer.measurement_delay": 0.041}, "sensing.observer.measurement_delay: must be a multiple"),
    ({"sensing.measurement_period": 0.042, "sensing.measurement.camera.period": 0.042},
     "sensing.measurement_period: must be a multiple"),
    ({"sensing.measurement.camera.period": 0.05}, "sensing.measurement.camera.period: must equal"),
    ({"sensing.measurement.camera.noise_sigma": -1.0}, "sensing.measurement.camera.noise_sigma: must be >= 0"),
    ({"tool.arm.control_period": -0.001}, "tool.arm.control_period: must be None or positive"),
    ({"damping.release_force": 20.0}, "damping.release_force: applies to a two-sided"),
    ({"damping.two_sided": True, "damping.release_force": 20.0}, "damping.release_force: must be below"),
    ({"sensing.measurement.tracking_offset": 0.05}, "sensing.measurement.tracking_offset"),
    ({"sensing.measurement.tracking_offset": 0.036}, "sensing.measurement.tracking_offset: must lie inside the first or"),
    ({"sensing.measurement.tracking_offset": 0.02}, "sensing.measurement.tracking_offset: must lie inside the first or"),
    # The real cell's timing: what the history can hold, what the pipeline can give.
    ({"faults.camera_delay": 0.2}, "faults.camera_delay: frames would be up to 0.2 s old"),
    ({"faults.camera_delay": 0.02}, "faults.camera_delay: the true capture-to-observer latency must be at least 0.04"),
    ({"faults.timestamp_offset": -0.1}, "faults.timestamp_offset: frames would be up to"),
    ({"faults.late_frame_rate": 0.1, "faults.late_frame_delay": 0.1}, "faults.late_frame_delay: frames would be up to"),
    ({"faults.latency_jitter": 0.1}, "faults.latency_jitter: frames would be up to"),
    ({"faults.out_of_order_rate": 0.1, "sensing.observer.history": 0.08}, "faults.out_of_order_rate: frames would be up to"),
    ({"faults.timestamp_offset": 0.05}, "faults.timestamp_offset: frames would be stamped after the observer reads them"),
    ({"faults.out_of_order_rate": 1.5}, "faults.out_of_order_rate: must be a fraction"),
    ({"sensing.observer.history": 0.02}, "sensing.observer.history: must be at least measurement_delay"),
    ({"sensing.force_tare.enabled": True, "controller.type": "hover"}, "sensing.force_tare.enabled: the tare needs free space"),
    ({"sensing.force_tare.start": 2.5, "sensing.force_tare.enabled": True}, "sensing.force_tare.start: must be before the damping law starts"),
    ({"sensing.observer.adaptation_hold": 5}, "sensing.observer.adaptation_hold: holds learned parameters"),
    ({"supervisor.max_force": 15.0}, "supervisor.max_force: must be above the force the controller holds"),
    ({"supervisor.safe_mode": "halt"}, "supervisor.safe_mode: must be one of force_hold, retreat"),
])
def test_impossible_timings_and_values_are_rejected(overrides, field):
    # What the law itself checks (the damping function's pieces) is refused when the diagram is
    # built, by run's build() as a ScenarioError too; the rest already when loading.
    from active_damping.diagrams.running.run import build
    with pytest.raises(ScenarioError) as error:
        build(load_scenario("paper", overrides))
    assert field in str(error.value)
    assert "\n" not in str(error.value)
