"""The robots people use as the tool: the Panda and the UR5 from example-robot-data, any URDF or
SDF arm, driven by the operational-space loop (systems/arm/operational_space.py)."""

import numpy as np
import pytest
from pydrake.math import RollPitchYaw

from active_damping import ScenarioError, load_scenario, simulate
from active_damping.diagrams.builder import build_diagram
from active_damping.diagrams.running.run import build
from active_damping.diagrams.scenario.spatial_arm import control_plant
from active_damping.systems.arm.model import TASK_FRAME
from active_damping.systems.arm.operational_space import OperationalSpaceController


def _panda_config():
    return load_scenario("paper_panda_synthetic").tool.arm


def test_the_loop_gives_the_commanded_task_acceleration_and_its_posture_stays_in_the_null_space():
    # At random states of the Panda, with the true contact force equal to the measured one, the
    # forward dynamics under the loop's torque give J vdot + Jdot v = a_des: along n the law's u.
    config = _panda_config()
    plant, model = control_plant(config)
    normal = np.array([0.0, 0.0, -1.0])
    R_ref = RollPitchYaw(config.tool_orientation).ToRotationMatrix()
    posture = config.posture_for(plant.num_positions())
    limits = np.full(plant.num_velocities(), 1e6)
    loop = OperationalSpaceController(plant, TASK_FRAME, normal, R_ref, posture, limits, 0.001)
    context = plant.CreateDefaultContext()
    task = loop.task()
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = posture + rng.uniform(-0.3, 0.3, posture.size)
        v = rng.uniform(-0.5, 0.5, posture.size)
        u, force, target = 1.7, 12.0, np.array([1.0, 0.02, 0.4])
        tau = loop.torque(np.concatenate([q, v]), u, target, force)
        plant.SetPositionsAndVelocities(context, np.concatenate([q, v]))
        J = task.jacobian(context)
        # The environment pushes the probe's tip by -n f; the joints' damping acts.
        generalized = (tau - plant.CalcBiasTerm(context)
                       + plant.CalcGravityGeneralizedForces(context)
                       - loop._damping * v - force * (J[3:].T @ normal))
        vdot = np.linalg.solve(plant.CalcMassMatrix(context), generalized)
        acceleration = J @ vdot + task.bias(context)
        assert normal @ acceleration[3:] == pytest.approx(u, abs=1e-8)
        # Across n and in orientation: the PD's, whatever the posture asks.
        moved = OperationalSpaceController(plant, TASK_FRAME, normal, R_ref, posture + 0.4,
                                           limits, 0.001)
        tau_moved = moved.torque(np.concatenate([q, v]), u, target, force)
        plant.SetPositionsAndVelocities(context, np.concatenate([q, v]))
        delta = np.linalg.solve(plant.CalcMassMatrix(context), tau_moved - tau)
        np.testing.assert_allclose(J @ delta, np.zeros(6), atol=1e-8)
        assert np.linalg.norm(delta) > 1e-3      # the posture did change the joints' motion


def test_the_panda_follows_the_ideal_tool_with_the_true_state():
    # paper_improved's law with the true state: the Panda (its 1 kHz loop and disturbance
    # observer, the force sensor's 4 ms) against the ideal double integrator, the same law and
    # sensing.
    truth = {"sensing.estimate": "truth", "controller.use_estimated_parameters": False}
    panda = simulate(load_scenario("paper_panda_synthetic", truth))
    ideal = simulate(load_scenario("paper_panda_synthetic", {**truth, "tool.type": "ideal"}))
    assert np.max(np.abs(panda.z1 - ideal.z1)) < 0.5e-3
    assert np.max(np.abs(panda.contact_force - ideal.contact_force)) < 2.0
    assert panda.metrics()["passed"] and ideal.metrics()["passed"]


@pytest.mark.parametrize("name", ["paper_panda_synthetic", "paper_ur5_synthetic"])
def test_the_robot_meets_the_criteria_within_its_task_and_its_limits(name):
    scenario = load_scenario(name)
    built = build_diagram(scenario)
    result = simulate(scenario, built=built)
    assert result.metrics()["passed"]
    extra = result.extra
    assert np.max(extra["tool_tangential_error"]) < 1e-3
    assert np.degrees(np.max(extra["tool_orientation_error"])) < 1.0
    handles = built.tool.handles
    plant = handles.plant
    q = np.vstack([extra[f"q{i + 1}"] for i in range(plant.num_positions())])
    tau = np.vstack([extra[f"tau{i + 1}"] for i in range(plant.num_velocities())])
    assert np.all(q > plant.GetPositionLowerLimits()[:, None])
    assert np.all(q < plant.GetPositionUpperLimits()[:, None])
    assert np.all(np.abs(tau) <= handles.controller._limits[:, None] + 1e-9)
    assert np.all(extra["arm_saturation"] == 0)
    assert np.ptp(q, axis=1).max() > 0.01          # the arm moved


def test_the_torque_is_saturated_at_the_limits_and_the_saturation_logged():
    result = simulate(load_scenario("paper_panda_synthetic", {
        "simulation.duration": 3.0, "tool.arm.torque_limits": [20, 20, 20, 20, 5, 5, 5]}))
    tau = np.vstack([result.extra[f"tau{i + 1}"] for i in range(7)])
    limits = np.array([20, 20, 20, 20, 5, 5, 5], dtype=float)[:, None]
    assert np.all(np.abs(tau) <= limits + 1e-9)
    assert np.any(np.isclose(np.abs(tau), limits))
    assert np.any(result.extra["arm_saturation"] > 0)


@pytest.mark.parametrize("overrides, message", [
    ({"tool.arm.model": "models/no_such_arm.urdf"}, "tool.arm.model: file not found"),
    ({"tool.arm.model": "package://no-such-package/robot.urdf"},
     "tool.arm.model: unknown package 'no-such-package'"),
    ({"tool.arm.tool_frame": "panda_flange"}, "tool.arm.tool_frame: no frame 'panda_flange'"),
    ({"tool.arm.probe_offset": [0.0, 0.0, -0.1]}, "tool.arm.probe_offset: points back into "
                                                  "the tool"),
    ({"tool.arm.upper_limits": [2.8, 1.7, 2.8, -2.5, 2.8, 3.7, 2.8]},
     "tool.arm.upper_limits: tighter than the start pose"),
    ({"tool.arm.torque_limits": [90, 87, 87, 87, 12, 12, 12]},
     "tool.arm.torque_limits: may only tighten the model's limits"),
    ({"tool.arm.locked_joints": {"panda_finger_joint1": 0.0}},
     "tool.arm.locked_joints: panda_finger_joint2 mimics panda_finger_joint1"),
    ({"tool.arm.manipulability_threshold": 1.0}, "tool.arm.manipulability_threshold: the "
                                                 "arm's manipulability is"),
    ({"tool.initial_z3": -0.9}, "tool.initial_z3: the arm cannot reach"),
])
def test_bad_robot_input_names_the_field(overrides, message):
    # Loading checks the files; building, the model against the scenario: one line either way.
    with pytest.raises(ScenarioError, match="^" + message.replace("(", r"\(")) as raised:
        build(load_scenario("paper_panda_synthetic", overrides))
    assert "\n" not in str(raised.value)


def test_the_panda_on_the_multibody_plant_touches_the_box_through_its_probe():
    result = simulate(load_scenario("paper_panda_drake_synthetic", {"simulation.duration": 3.5}))
    metrics = result.metrics()
    assert metrics["first_contact_time"] is not None and not metrics["diverged"]
    assert np.max(result.contact_force) > 10.0
    assert abs(metrics["energy_account_error"]) < 0.01


def test_the_disturbance_observer_takes_out_the_links_mass_error():
    # The simulated Panda's links 10 % heavier than the controller's model: the gravity error
    # alone presses the probe tens of newtons too hard; the loop's observer takes it out.
    heavier = {"tool.arm.inertia_errors": {f"panda_link{i}": 1.1 for i in range(1, 8)}}
    observed = simulate(load_scenario("paper_panda_synthetic", heavier)).metrics()
    blind = simulate(load_scenario("paper_panda_synthetic", {
        **heavier, "tool.arm.disturbance_time_constant": None})).metrics()
    assert observed["passed"]
    assert abs(observed["stationary_force_error"]) < 1.0
    assert blind["stationary_force_error"] > 20.0 and not blind["passed"]


def test_meshcat_shows_the_robot():
    from pydrake.geometry import Meshcat, MeshcatParams
    from test_visualization import animation_tracks
    meshcat = Meshcat(MeshcatParams(host="localhost", port=0))
    simulate(load_scenario("paper_panda_synthetic", {
        "simulation.duration": 0.3, "simulation.approach_only": True}), meshcat=meshcat)
    tracks = animation_tracks(meshcat.StaticHtml())
    links = {path.rsplit("/", 1)[-1] for path in tracks if path.startswith("/drake/visualizer/panda/")}
    assert {f"panda_link{i}" for i in range(8)} <= links


def test_a_probe_tip_inside_one_of_the_arms_links_is_refused():
    # Behind the hand, inside the wrist's link: bad input naming probe_offset (the builder
    # refuses a probe pointing back into the tool before it gets there).
    import dataclasses

    from active_damping.diagrams.scenario.spatial_arm import _check_tip_outside_links
    from active_damping.systems.parameters import ParameterError
    config = _panda_config()
    posture = config.posture_for(7)
    _check_tip_outside_links(config, posture)
    with pytest.raises(ParameterError, match=r"^probe_offset: puts the probe's tip inside the "
                                             r"arm's panda_link7"):
        _check_tip_outside_links(dataclasses.replace(config, probe_offset=[0, 0, -0.15]),
                                 posture)


def test_joint_friction_opposes_the_joints_motion_on_the_simulated_arm():
    from active_damping.systems.arm.operational_space import JointFriction
    friction = JointFriction(2, [0.5, 2.0], stiction_velocity=0.01)
    context = friction.CreateDefaultContext()
    friction.get_input_port().FixValue(context, [0.0, 0.0, 1.0, -0.001])
    torque = friction.get_output_port().Eval(context)
    assert torque[0] == pytest.approx(-0.5, rel=1e-6)
    assert torque[1] == pytest.approx(2.0 * np.tanh(0.1), rel=1e-9)
    # In the diagram it acts beside the motors' torque; a wrong count is named.
    built = build_diagram(load_scenario("paper_panda_synthetic",
                                        {"tool.arm.joint_friction": [0.5] * 7}))
    assert built.diagram.HasSubsystemNamed("joint_friction")
    with pytest.raises(ScenarioError, match=r"^tool\.arm\.joint_friction: must have one entry"):
        build(load_scenario("paper_panda_synthetic", {"tool.arm.joint_friction": [0.5] * 6}))
