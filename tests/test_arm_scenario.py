"""The arm scenarios: the feedback-linearised arm reproduces the ideal double integrator, and a run
with meshcat records the arm, the moving workpiece and the force arrow."""

import numpy as np
import pytest
from pydrake.geometry import Meshcat, MeshcatParams

from active_damping.diagrams.running.simulation import simulate
from active_damping.diagrams.scenario.schema import load_scenario
from test_visualization import animation_tracks


@pytest.mark.slow
def test_arm_reproduces_the_ideal_double_integrator():
    overrides = {"simulation.duration": 1.5}
    ideal = simulate(load_scenario("ideal", overrides))
    arm = simulate(load_scenario("arm_ideal", overrides))
    z1 = np.max(np.abs(arm.z1 - ideal.z1))
    z3 = np.max(np.abs(arm.z3 - ideal.z3))
    force = np.max(np.abs(arm.contact_force - ideal.contact_force))
    print(f"arm vs ideal: z1 {1e3 * z1:.3f} mm, z3 {1e3 * z3:.3f} mm, force {force:.3f} N")
    # The difference comes from the force feed-forward using the 4 ms force sample.
    assert z1 < 0.2e-3 and z3 < 0.2e-3 and force < 0.5
    assert np.any(arm.contact_force > 20.0)   # the comparison covers the impact
    values = arm.extra["lyapunov"]
    assert np.max(values - np.minimum.accumulate(values)) <= 1e-3 * values[0]


def test_joint_limits_hold_along_the_paper_motion():
    scenario = load_scenario("paper_synthetic", {"simulation.duration": 3.5})
    from active_damping.diagrams.builder import build_diagram
    built = build_diagram(scenario)
    plant = built.tool.handles.plant
    lower, upper = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    result = simulate(scenario, built=built)
    q = np.vstack([result.extra[f"q{i}"] for i in (1, 2, 3)])
    assert q.shape == (3, result.time.size)
    # Approach, impact and pressing: every sample well inside the limits.
    assert np.all(q > lower[:, None] + 0.1) and np.all(q < upper[:, None] - 0.1)
    assert result.metrics()["first_contact_time"] is not None
    assert np.ptp(q, axis=1).max() > 0.02   # the arm did move


def test_meshcat_recording_animates_the_workpiece_arm_and_arrow():
    meshcat = Meshcat(MeshcatParams(host="localhost", port=0))
    scenario = load_scenario("arm_ideal", {"simulation.duration": 0.7})
    result = simulate(scenario, meshcat=meshcat)
    tracks = animation_tracks(meshcat.StaticHtml())
    workpiece = [p for p in tracks if "workpiece" in p]
    assert workpiece, sorted(tracks)
    heights = [value[2] for _, value in tracks[workpiece[0]][".position"]]
    # The box follows z1 (it moves along -z by z1 from its centre at 0.2 m).
    assert max(heights) - min(heights) == pytest.approx(
        np.max(result.z1) - np.min(result.z1), rel=0.1)
    assert any(p.startswith("/drake/visualizer/arm/") for p in tracks)
    visible = dict(tracks["/contact_force"][".visible"])
    assert True in visible.values()
