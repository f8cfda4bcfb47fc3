"""Tests of the three-link arm (models/arm.sdf, systems/arm/feedback_linearization.py, diagrams/scenario/arm.py).

Tolerances, all measured in simulations of the continuous MultibodyPlant by Drake's Simulator:
- continuous inner loop: the tip's acceleration along n equals u to 1e-7 m/s^2 at every sample
  (free motion and in contact), z3(t) equals the double integral of u to 1e-6 m;
- sampled inner loop (4 ms, zero-order hold): the mean acceleration over each period equals u at
  the start of that period to 2e-3 m/s^2 (u of amplitude 1 m/s^2);
- unconstrained directions: tangent position and pitch follow the critically damped response of
  their PD laws to 1e-6 (m, rad).
"""

import numpy as np
import pytest
from pydrake.common.yaml import yaml_load_typed
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.multibody.tree import FixedOffsetFrame, RevoluteJoint, SpatialInertia, UnitInertia
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput, Sine

from active_damping.diagrams.scenario.arm import ArmConfig, add_arm, set_arm_initial_state
from active_damping.diagrams.builder import build_diagram
from active_damping.diagrams.scenario.schema import load_scenario
from active_damping.systems.arm.feedback_linearization import (
    PlanarToolTask,
    TaskSpaceFeedbackLinearization,
    ToolContactGeneralizedForce,
    ToolContactSpatialForce,
    ToolKinematics,
    ToolNormalState,
    wrap_angle,
)
from active_damping.systems.arm.loop import planar_chain_expressions
from active_damping.systems.arm.task import OutOfReach, solve3
from active_damping.systems.parameters import ParameterError

NORMAL = np.array([0.0, 0.0, -1.0])
ORIGIN = np.array([1.0, 0.0, 0.4])
ENVIRONMENT_MASS = 10.0
CONTACT_STIFFNESS = 10000.0

# models/arm.sdf: shoulder height above the base frame and the three link lengths.
SHOULDER_HEIGHT = 0.8
LINK_LENGTHS = np.array([0.7, 0.6, 0.25])


class SpringWall(LeafSystem):
    """f_c = k max(z3 - wall, 0): a rigid wall behind a contact spring, for tests."""

    def __init__(self, stiffness, wall):
        super().__init__()
        self._k = stiffness
        self._wall = wall
        self._tool_state = self.DeclareVectorInputPort("tool_state", 2)
        self.DeclareVectorOutputPort("contact_force", 1, self._calc)

    def _calc(self, context, output):
        z3 = self._tool_state.Eval(context)[0]
        output.SetFromVector([self._k * max(z3 - self._wall, 0.0)])


def hand_forward_kinematics(q, v, base_position=np.zeros(3)):
    """Tip position, velocity and pitch of models/arm.sdf from its link lengths: joint angles add
    up (parallel axes), a link at angle phi points along (cos phi, 0, -sin phi)."""
    phi = np.cumsum(q)
    phidot = np.cumsum(v)
    p = base_position + np.array([0.0, 0.0, SHOULDER_HEIGHT])
    p = p + np.array([np.sum(LINK_LENGTHS * np.cos(phi)), 0.0, -np.sum(LINK_LENGTHS * np.sin(phi))])
    pdot = np.array([-np.sum(LINK_LENGTHS * np.sin(phi) * phidot), 0.0,
                     -np.sum(LINK_LENGTHS * np.cos(phi) * phidot)])
    return p, pdot, wrap_angle(phi[-1] - np.pi / 2)


def tip_acceleration(plant, plant_context, vdot, tool_frame_name="tool"):
    """World acceleration of the tool-frame origin from vdot via body spatial accelerations
    (independent of the Jacobian and bias functions the controller uses)."""
    frame = plant.GetFrameByName(tool_frame_name)
    body = frame.body()
    accelerations = plant.CalcSpatialAccelerationsFromVdot(plant_context, vdot)
    A_WB = accelerations[int(body.index())]
    R_WB = body.EvalPoseInWorld(plant_context).rotation()
    w_WB = body.EvalSpatialVelocityInWorld(plant_context).rotational()
    p_BoTo_W = R_WB.multiply(frame.GetFixedPoseInBodyFrame().translation())
    return A_WB.Shift(p_BoTo_W, w_WB).translational()


def build_arm_diagram(config, z3_0, acceleration_amplitude, omega, wall=None, feed_force=True,
                      surface_target=ORIGIN, orientation_target=None, z4_0=0.0,
                      tangential_offset=0.0, log_period=0.001):
    """Arm with u = A cos(omega t); optionally a spring wall (true force = measured force)."""
    builder = DiagramBuilder()
    arm = add_arm(builder, config, NORMAL, ORIGIN, z3_0)
    u = builder.AddSystem(Sine(acceleration_amplitude, omega, np.pi / 2, 1))
    builder.Connect(u.get_output_port(0), arm.tool_acceleration)
    if wall is None:
        force = builder.AddSystem(ConstantVectorSource([0.0]))
        force_port = force.get_output_port()
    else:
        force = builder.AddSystem(SpringWall(CONTACT_STIFFNESS, wall))
        builder.Connect(arm.tool_state, force.get_input_port())
        force_port = force.get_output_port()
    builder.Connect(force_port, arm.contact_force)
    if feed_force:
        builder.Connect(force_port, arm.measured_force)
    else:
        zero = builder.AddSystem(ConstantVectorSource([0.0]))
        builder.Connect(zero.get_output_port(), arm.measured_force)
    target = builder.AddSystem(ConstantVectorSource(np.asarray(surface_target, dtype=float)))
    builder.Connect(target.get_output_port(), arm.surface_target)
    if orientation_target is not None:
        pitch = builder.AddSystem(ConstantVectorSource([orientation_target]))
        builder.Connect(pitch.get_output_port(), arm.orientation_target)
    logs = {
        "tool_state": LogVectorOutput(arm.tool_state, builder, log_period),
        "tool_position": LogVectorOutput(arm.tool_position, builder, log_period),
        "tool_pitch": LogVectorOutput(arm.kinematics.get_tool_pitch_output_port(), builder, log_period),
        "arm_state": LogVectorOutput(arm.arm_state, builder, log_period),
        "u": LogVectorOutput(u.get_output_port(0), builder, log_period),
        "force": LogVectorOutput(force_port, builder, log_period),
    }
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    set_arm_initial_state(arm, context, z3_0, z4_0, tangential_offset=tangential_offset)
    return diagram, context, arm, logs


def run(diagram, context, logs, duration):
    simulator = Simulator(diagram, context)
    simulator.AdvanceTo(duration)
    out = {name: log.FindLog(context).data() for name, log in logs.items()}
    out["time"] = logs["u"].FindLog(context).sample_times()
    return out


def instantaneous_normal_acceleration(arm, diagram, context, result):
    """n . a_tip at each logged sample, from the plant's forward dynamics with the diagram's inputs
    at that state. Applies only to the continuous inner loop (feedthrough torques)."""
    plant = arm.plant
    plant_context = plant.GetMyMutableContextFromRoot(context)
    values = []
    for k, t in enumerate(result["time"]):
        context.SetTime(t)
        plant.SetPositionsAndVelocities(plant_context, result["arm_state"][:, k])
        vdot = plant.get_generalized_acceleration_output_port().Eval(plant_context)
        values.append(NORMAL @ tip_acceleration(plant, plant_context, vdot))
    return np.array(values)


def joint_limits(plant):
    joints = [plant.get_joint(i) for i in plant.GetJointIndices()]
    joints = [j for j in joints if isinstance(j, RevoluteJoint)]
    return (np.array([j.position_lower_limits()[0] for j in joints]),
            np.array([j.position_upper_limits()[0] for j in joints]))


def make_arm():
    builder = DiagramBuilder()
    arm = add_arm(builder, ArmConfig(), NORMAL, ORIGIN, -0.05)
    return builder, arm


# ---------------------------------------------------------------------------- model


def test_model_has_three_limited_joints_about_y_and_a_heavy_tip():
    _, arm = make_arm()
    plant = arm.plant
    joints = [plant.get_joint(i) for i in plant.GetJointIndices()]
    revolute = [j for j in joints if isinstance(j, RevoluteJoint)]
    assert len(revolute) == 3
    for joint in revolute:
        np.testing.assert_allclose(joint.revolute_axis(), [0, 1, 0])
        assert np.isfinite(joint.position_lower_limits()[0])
        assert joint.position_lower_limits()[0] < joint.position_upper_limits()[0]
    assert plant.time_step() == 0.0
    assert plant.HasFrameNamed("tool")

    # Effective mass along n at the tool over the working range, vs the 10 kg environment.
    context = plant.CreateDefaultContext()
    for z3 in (-0.10, 0.0, 0.05):
        plant.SetPositions(context, arm.configuration_for(z3))
        free, held = arm.task().effective_inertia_along_normal(context)
        assert free > 4.0 * ENVIRONMENT_MASS
        assert held > 5.0 * ENVIRONMENT_MASS


def test_workspace_is_far_from_limits_and_singularities():
    _, arm = make_arm()
    plant = arm.plant
    lower, upper = joint_limits(plant)
    context = plant.CreateDefaultContext()
    for z3 in np.linspace(-0.10, 0.05, 7):
        for offset in (-0.05, 0.0, 0.05):
            q = arm.configuration_for(z3, tangential_offset=offset)
            assert np.all(q > lower + 0.3) and np.all(q < upper - 0.3), q
            plant.SetPositions(context, q)
            np.testing.assert_allclose(arm.task().tool_position(context),
                                       arm.tool_position_for(z3, offset), atol=1e-10)
            # Elbow well bent (q2 far from 0 and pi) and a well-conditioned task Jacobian.
            assert 0.5 < q[1] < np.pi - 0.5
            assert np.linalg.cond(arm.task().task_jacobian(context)) < 20.0


# ---------------------------------------------------------------------------- kinematics


def test_tool_kinematics_matches_hand_forward_kinematics():
    base_position = np.array([0.1, 0.0, 0.05])
    builder = DiagramBuilder()
    arm = add_arm(builder, ArmConfig(base_position=base_position.tolist()), NORMAL, ORIGIN, -0.05)
    kinematics = ToolKinematics(arm.plant, NORMAL, ORIGIN)
    context = kinematics.CreateDefaultContext()
    rng = np.random.default_rng(3)
    lower, upper = joint_limits(arm.plant)
    for _ in range(10):
        q = rng.uniform(lower, upper)
        v = rng.uniform(-1.0, 1.0, 3)
        kinematics.get_arm_state_input_port().FixValue(context, np.concatenate([q, v]))
        p, pdot, pitch = hand_forward_kinematics(q, v, base_position)
        z3, z4 = kinematics.get_tool_state_output_port().Eval(context)
        np.testing.assert_allclose(kinematics.get_tool_position_output_port().Eval(context), p, atol=1e-12)
        np.testing.assert_allclose(kinematics.get_tool_velocity_output_port().Eval(context), pdot, atol=1e-12)
        np.testing.assert_allclose(z3, NORMAL @ (p - ORIGIN), atol=1e-12)
        np.testing.assert_allclose(z4, NORMAL @ pdot, atol=1e-12)
        assert abs(wrap_angle(kinematics.get_tool_pitch_output_port().Eval(context)[0] - pitch)) < 1e-12


def test_inverse_kinematics_reaches_the_target_pointing_down():
    _, arm = make_arm()
    plant = arm.plant
    q = arm.configuration_for(-0.08, pitch=0.1, tangential_offset=0.03)
    p, _, pitch = hand_forward_kinematics(q, np.zeros(3))
    np.testing.assert_allclose(p, ORIGIN + NORMAL * -0.08 + np.array([0.03, 0, 0]), atol=1e-10)
    assert abs(pitch - 0.1) < 1e-10
    np.testing.assert_allclose(plant.GetDefaultPositions(), arm.configuration_for(-0.05), atol=1e-12)


def test_constructors_reject_bad_parameters():
    _, arm = make_arm()
    plant = arm.plant
    with pytest.raises(ValueError, match="contact_normal"):
        ToolKinematics(plant, [0.0, 1.0, 0.0], ORIGIN)
    with pytest.raises(ValueError, match="contact_normal"):
        TaskSpaceFeedbackLinearization(plant, [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="tool_frame_name"):
        TaskSpaceFeedbackLinearization(plant, NORMAL, tool_frame_name="nope")
    with pytest.raises(ValueError, match="period"):
        TaskSpaceFeedbackLinearization(plant, NORMAL, period=0.0)
    with pytest.raises(ValueError, match="tangent_damping"):
        TaskSpaceFeedbackLinearization(plant, NORMAL, tangent_damping=-1.0)
    with pytest.raises(ValueError, match="surface_origin"):
        ToolKinematics(plant, NORMAL, [1.0, 0.0])
    with pytest.raises(ValueError, match="control_period"):
        add_arm(DiagramBuilder(), ArmConfig(control_period=-0.004), NORMAL, ORIGIN, 0.0)
    with pytest.raises(ValueError, match="model"):
        add_arm(DiagramBuilder(), ArmConfig(model="models/missing.sdf"), NORMAL, ORIGIN, 0.0)


def test_arm_config_loads_from_yaml():
    config = yaml_load_typed(schema=ArmConfig, data="control_period: 0.004\ntangent_stiffness: 100.0\n")
    assert config.control_period == 0.004
    assert config.tangent_stiffness == 100.0
    assert yaml_load_typed(schema=ArmConfig, data="{}").control_period is None


# ---------------------------------------------------------------------------- dynamics


def test_spatial_force_adapter_applies_minus_n_f_at_the_tip():
    _, arm = make_arm()
    adapter = ToolContactSpatialForce(arm.plant, NORMAL)
    context = adapter.CreateDefaultContext()
    adapter.get_contact_force_input_port().FixValue(context, [12.5])
    (force,) = adapter.get_spatial_forces_output_port().Eval(context)
    tool = arm.plant.GetFrameByName("tool")
    assert force.body_index == tool.body().index()
    np.testing.assert_allclose(force.p_BoBq_B, tool.GetFixedPoseInBodyFrame().translation())
    np.testing.assert_allclose(force.F_Bq_W.translational(), [0.0, 0.0, 12.5])
    np.testing.assert_allclose(force.F_Bq_W.rotational(), np.zeros(3))


ARM_STATES = np.random.default_rng(7).uniform([-0.6, -1.2, -1.0, -2.0, -2.0, -2.0],
                                               [0.6, 1.2, 1.0, 2.0, 2.0, 2.0], size=(20, 6))


@pytest.mark.parametrize("normal", [NORMAL, np.array([0.6, 0.0, -0.8])])
def test_normal_state_in_cpp_equals_the_python_kinematics(normal):
    """ToolNormalState (symbolic expressions evaluated in C++) gives ToolKinematics' tool_state,
    and the hand-written forward kinematics, at random arm states and a tilted normal."""
    _, arm = make_arm()
    python = ToolKinematics(arm.plant, normal, ORIGIN)
    cpp = ToolNormalState(arm.plant, normal, ORIGIN)
    python_context, cpp_context = python.CreateDefaultContext(), cpp.CreateDefaultContext()
    unit = normal / np.linalg.norm(normal)
    for x in ARM_STATES:
        python.get_arm_state_input_port().FixValue(python_context, x)
        cpp.get_arm_state_input_port().FixValue(cpp_context, x)
        expected = python.get_tool_state_output_port().Eval(python_context)
        np.testing.assert_allclose(cpp.get_tool_state_output_port().Eval(cpp_context), expected,
                                   rtol=0, atol=1e-12)
        p, pdot, _ = hand_forward_kinematics(x[:3], x[3:])
        np.testing.assert_allclose(expected, [unit @ (p - ORIGIN), unit @ pdot], atol=1e-12)


@pytest.mark.parametrize("force", [0.0, 12.5, 40.0])
def test_generalized_contact_force_moves_the_arm_as_the_spatial_force(force):
    """The plant's accelerations under ToolContactGeneralizedForce (-f_c g, g the normal Jacobian
    row of ToolNormalState, on applied_generalized_force) equal those under
    ToolContactSpatialForce (-n f_c at the tip on applied_spatial_force), at random states with
    the actuation fixed; g equals Jv^T n of the plant."""
    # The arm's model alone with its SceneGraph (its collision shapes need the query port to
    # evaluate derivatives), its inputs free to fix.
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, 0.0)
    config = ArmConfig()
    (instance,) = Parser(plant).AddModels(str(config.resolved_model()[0]))
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base", instance),
                     config.base_transform())
    plant.Finalize()
    root = builder.Build().CreateDefaultContext()
    task = PlanarToolTask(plant, NORMAL, "tool")
    kinematics = ToolNormalState(plant, NORMAL, ORIGIN)
    generalized = ToolContactGeneralizedForce(plant.num_velocities())
    spatial = ToolContactSpatialForce(plant, NORMAL)
    k_context = kinematics.CreateDefaultContext()
    g_context, s_context = generalized.CreateDefaultContext(), spatial.CreateDefaultContext()
    generalized.get_contact_force_input_port().FixValue(g_context, [force])
    spatial.get_contact_force_input_port().FixValue(s_context, [force])
    (applied,) = spatial.get_spatial_forces_output_port().Eval(s_context)
    plant_context = plant.GetMyMutableContextFromRoot(root)
    plant.get_actuation_input_port().FixValue(plant_context, [1.0, -2.0, 0.5])
    for x in ARM_STATES:
        plant.SetPositionsAndVelocities(plant_context, x)
        kinematics.get_arm_state_input_port().FixValue(k_context, x)
        g = kinematics.get_normal_jacobian_output_port().Eval(k_context)
        np.testing.assert_allclose(g, task.translational_jacobian(plant_context).T @ NORMAL,
                                   atol=1e-12)
        generalized.get_normal_jacobian_input_port().FixValue(g_context, g)
        tau = generalized.get_generalized_force_output_port().Eval(g_context)
        plant.get_applied_generalized_force_input_port().FixValue(plant_context, tau)
        with_generalized = plant.EvalTimeDerivatives(plant_context).CopyToVector()
        plant.get_applied_generalized_force_input_port().FixValue(plant_context, np.zeros(3))
        plant.get_applied_spatial_force_input_port().FixValue(plant_context, [applied])
        with_spatial = plant.EvalTimeDerivatives(plant_context).CopyToVector()
        plant.get_applied_spatial_force_input_port().FixValue(plant_context, [])
        np.testing.assert_allclose(with_generalized, with_spatial, rtol=0, atol=1e-9)
        if force > 0:
            assert np.linalg.norm(tau) > 0


def _chain(axes, tool_on=-1, parent_pitch=0.0, weld_after=None, tool_pitch=0.0):
    """A three-joint chain for the kinematics tests: joint i about ``axes[i]`` (in its parent
    frame, which is pitched by ``parent_pitch`` about y), the tool frame on link ``tool_on``,
    optionally a welded extra body after joint ``weld_after``."""
    plant = MultibodyPlant(0.0)
    parent = plant.world_frame()
    links = []
    for i, axis in enumerate(axes):
        body = plant.AddRigidBody(f"link{i}", SpatialInertia(
            1.0, np.zeros(3), UnitInertia.SolidSphere(0.05)))
        joint = plant.AddJoint(RevoluteJoint(f"joint{i}", parent, body.body_frame(), axis))
        plant.AddJointActuator(f"motor{i}", joint)
        links.append(body)
        end = body.body_frame()
        if weld_after == i:
            extra = plant.AddRigidBody(f"extra{i}", SpatialInertia(
                1.0, np.zeros(3), UnitInertia.SolidSphere(0.05)))
            plant.WeldFrames(end, extra.body_frame(), RigidTransform([0.2, 0.0, -0.1]))
            end = extra.body_frame()
        parent = plant.AddFrame(FixedOffsetFrame(
            f"end{i}", end, RigidTransform(RollPitchYaw(0.0, parent_pitch, 0.0),
                                           [0.5 - 0.1 * i, 0.0, 0.1])))
    plant.AddFrame(FixedOffsetFrame("tool", links[tool_on].body_frame(), RigidTransform(
        RollPitchYaw(0.0, tool_pitch, 0.0), [0.3, 0.0, 0.1])))
    plant.Finalize()
    return plant


Y, MINUS_Y = [0.0, 1.0, 0.0], [0.0, -1.0, 0.0]


@pytest.mark.parametrize("chain, planar", [
    (dict(axes=(Y, MINUS_Y, Y)), True),
    (dict(axes=(MINUS_Y, MINUS_Y, MINUS_Y)), True),
    (dict(axes=(Y, Y, Y), tool_on=1), True),
    (dict(axes=(Y, Y, Y), tool_on=0), True),
    (dict(axes=(Y, Y, Y), parent_pitch=0.4, tool_pitch=-0.3), True),
    (dict(axes=(Y, Y, Y), weld_after=1), True),
    (dict(axes=(Y, Y, [1.0, 0.0, 0.0])), False),
    (dict(axes=(Y, [0.0, 0.6, 0.8], Y)), False),
])
def test_normal_kinematics_of_other_chains(chain, planar):
    """Axes along -y, the tool on an inner link, pitched frames, a weld in the chain: the compact
    planar form where every joint on the tool's path turns about y, the plant's symbolic
    kinematics otherwise; either way the tool state and the normal Jacobian row agree with the
    plant's own kinematics."""
    plant = _chain(**chain)
    normal = np.array([0.6, 0.0, -0.8])
    task = PlanarToolTask(plant, normal, "tool")
    assert (planar_chain_expressions(plant, task, ORIGIN, np.zeros(3)) is not None) == planar
    cpp = ToolNormalState(plant, normal, ORIGIN)
    python = ToolKinematics(plant, normal, ORIGIN)
    cpp_context, python_context = cpp.CreateDefaultContext(), python.CreateDefaultContext()
    plant_context = plant.CreateDefaultContext()
    for x in ARM_STATES[:6]:
        cpp.get_arm_state_input_port().FixValue(cpp_context, x)
        python.get_arm_state_input_port().FixValue(python_context, x)
        np.testing.assert_allclose(cpp.get_tool_state_output_port().Eval(cpp_context),
                                   python.get_tool_state_output_port().Eval(python_context),
                                   atol=1e-12)
        plant.SetPositionsAndVelocities(plant_context, x)
        np.testing.assert_allclose(cpp.get_normal_jacobian_output_port().Eval(cpp_context),
                                   task.translational_jacobian(plant_context).T @ task.normal,
                                   atol=1e-12)


def test_the_planar_fit_holds_beyond_narrow_joint_limits():
    """The fit samples whole turns, not the joint limits: with limits of +-1 mrad the tool state
    still agrees with the plant's kinematics at angles of several radians."""
    plant = MultibodyPlant(0.0)
    parent = plant.world_frame()
    for i in range(3):
        body = plant.AddRigidBody(f"link{i}", SpatialInertia(
            1.0, np.zeros(3), UnitInertia.SolidSphere(0.05)))
        joint = plant.AddJoint(RevoluteJoint(f"joint{i}", parent, body.body_frame(), Y,
                                             -1e-3, 1e-3))
        plant.AddJointActuator(f"motor{i}", joint)
        parent = plant.AddFrame(FixedOffsetFrame(f"end{i}", body.body_frame(),
                                                 RigidTransform([0.5, 0.0, 0.0])))
    plant.AddFrame(FixedOffsetFrame("tool", parent, RigidTransform([0.2, 0.0, 0.0])))
    plant.Finalize()
    cpp = ToolNormalState(plant, NORMAL, ORIGIN)
    python = ToolKinematics(plant, NORMAL, ORIGIN)
    cpp_context, python_context = cpp.CreateDefaultContext(), python.CreateDefaultContext()
    for x in np.random.default_rng(1).uniform(-3.0, 3.0, size=(10, 6)):
        cpp.get_arm_state_input_port().FixValue(cpp_context, x)
        python.get_arm_state_input_port().FixValue(python_context, x)
        np.testing.assert_allclose(cpp.get_tool_state_output_port().Eval(cpp_context),
                                   python.get_tool_state_output_port().Eval(python_context),
                                   atol=1e-12)


def test_task_terms_in_floats_equal_the_kinematics():
    _, arm = make_arm()
    task = arm.task()
    context = arm.plant.CreateDefaultContext()
    for x in ARM_STATES:
        arm.plant.SetPositionsAndVelocities(context, x)
        kinematics = task.kinematics(context)
        position, velocity, rows = task.task_terms(context)
        np.testing.assert_allclose(position, kinematics.task_position, atol=1e-14)
        np.testing.assert_allclose(velocity, kinematics.task_velocity, atol=1e-13)
        np.testing.assert_allclose(rows, kinematics.task_jacobian, atol=1e-14)


def test_three_by_three_solve_matches_numpy_and_refuses_a_singular_matrix():
    rng = np.random.default_rng(3)
    for _ in range(200):
        A, b = rng.normal(size=(3, 3)), rng.normal(size=3)
        np.testing.assert_allclose(solve3(A.tolist(), b.tolist()), np.linalg.solve(A, b),
                                   rtol=1e-9, atol=1e-9)
    with pytest.raises(np.linalg.LinAlgError):
        solve3([[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [0.0, 1.0, 1.0]], [1.0, 2.0, 3.0])


@pytest.mark.parametrize("force", [0.0, 40.0])
def test_computed_torque_gives_the_commanded_task_acceleration(force):
    """Forward dynamics of the plant under the computed torque and the contact force reproduce
    a_des = [u, a_t, a_theta] exactly, at several states with nonzero velocity."""
    builder, arm = make_arm()
    u = builder.AddSystem(ConstantVectorSource([0.7]))
    builder.Connect(u.get_output_port(), arm.tool_acceleration)
    f = builder.AddSystem(ConstantVectorSource([force]))
    builder.Connect(f.get_output_port(), arm.measured_force)
    builder.Connect(f.get_output_port(), arm.contact_force)
    target = builder.AddSystem(ConstantVectorSource(ORIGIN + [0.02, 0.0, 0.0]))
    builder.Connect(target.get_output_port(), arm.surface_target)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant = arm.plant
    plant_context = plant.GetMyMutableContextFromRoot(context)
    rng = np.random.default_rng(7)
    for z3 in (-0.10, -0.02, 0.05):
        set_arm_initial_state(arm, context, z3, pitch=0.03)
        plant.SetVelocities(plant_context, rng.uniform(-0.5, 0.5, 3))
        vdot = plant.get_generalized_acceleration_output_port().Eval(plant_context)
        a_tip = tip_acceleration(plant, plant_context, vdot)
        p = arm.task().tool_position(plant_context)
        v_tip = arm.task().tool_velocity(plant_context)
        w_y = (arm.task().spatial_jacobian(plant_context) @ plant.GetVelocities(plant_context))[1]
        assert abs(NORMAL @ a_tip - 0.7) < 1e-9
        a_t_expected = 400.0 * (ORIGIN[0] + 0.02 - p[0]) - 40.0 * v_tip[0]
        assert abs(a_tip[0] - a_t_expected) < 1e-9
        pitch = arm.task().task_position(plant_context)[2]
        alpha_y = (arm.task().task_jacobian(plant_context) @ vdot + arm.task().task_bias(plant_context))[2]
        # orientation_target is unconnected: the constructor's target (0) is used.
        assert abs(alpha_y - (400.0 * (0.0 - pitch) - 40.0 * w_y)) < 1e-9


WORKSPACE = [(-0.10, -0.05), (-0.05, 0.0), (0.0, 0.05)]


@pytest.mark.parametrize("z3_0, tangential_offset", WORKSPACE)
def test_free_motion_tip_is_a_double_integrator(z3_0, tangential_offset):
    """u = a w^2 cos(w t): z3 = z3_0 + a (1 - cos w t), a 5 cm stroke down and back in 1 s."""
    a, omega = 0.025, 2 * np.pi
    target = ORIGIN + np.array([tangential_offset, 0.0, 0.0])
    diagram, context, arm, logs = build_arm_diagram(
        ArmConfig(), z3_0, a * omega**2, omega, surface_target=target,
        tangential_offset=tangential_offset)
    result = run(diagram, context, logs, 1.0)
    t = result["time"]
    z3, z4 = result["tool_state"]
    np.testing.assert_allclose(z3, z3_0 + a * (1 - np.cos(omega * t)), atol=1e-6)
    np.testing.assert_allclose(z4, a * omega * np.sin(omega * t), atol=1e-6)
    # Tip acceleration along n, from forward dynamics at the logged states and from z4.
    a_n = instantaneous_normal_acceleration(arm, diagram, context, result)
    assert np.max(np.abs(a_n - result["u"][0])) < 1e-7
    dt = np.diff(t)[0]
    finite_difference = (z4[2:] - z4[:-2]) / (2 * dt)
    assert np.max(np.abs(finite_difference - result["u"][0, 1:-1])) < 1e-3
    # Unconstrained directions stay on target; joints stay inside their limits.
    assert np.max(np.abs(result["tool_position"][0] - target[0])) < 1e-6
    assert np.max(np.abs(result["tool_pitch"][0])) < 1e-6
    lower, upper = joint_limits(arm.plant)
    q = result["arm_state"][:3]
    assert np.all(q.min(axis=1) > lower + 0.3) and np.all(q.max(axis=1) < upper - 0.3)


def test_unconstrained_directions_follow_their_pd_response():
    """Start 2 cm off the tangential target and 0.05 rad off the pitch target; with kp = 400,
    kd = 40 each error follows e(t) = e0 (1 + 20 t) exp(-20 t) while z3 moves."""
    a, omega = 0.02, 2 * np.pi
    diagram, context, arm, logs = build_arm_diagram(
        ArmConfig(), -0.06, a * omega**2, omega, orientation_target=0.05,
        surface_target=ORIGIN + np.array([0.02, 0.0, 0.0]))
    result = run(diagram, context, logs, 0.5)
    t = result["time"]
    response = (1 + 20 * t) * np.exp(-20 * t)
    tangential_error = result["tool_position"][0] - (ORIGIN[0] + 0.02)
    pitch_error = result["tool_pitch"][0] - 0.05
    np.testing.assert_allclose(tangential_error, -0.02 * response, atol=1e-6)
    np.testing.assert_allclose(pitch_error, -0.05 * response, atol=1e-6)
    assert abs(tangential_error[-1]) < 2e-5 and abs(pitch_error[-1]) < 5e-5
    np.testing.assert_allclose(result["tool_state"][0], -0.06 + a * (1 - np.cos(omega * t)), atol=1e-6)


def test_in_contact_tip_is_a_double_integrator_with_force_feed_forward():
    """The tip moves 1 cm past a spring wall (10000 N/m) at z3 = 0.04: up to about 100 N of contact
    force, and z3'' = u throughout. Without the force feed-forward the tip deviates by f/m_eff."""
    a, omega, z3_0, wall = 0.025, 2 * np.pi, 0.0, 0.04
    diagram, context, arm, logs = build_arm_diagram(ArmConfig(), z3_0, a * omega**2, omega, wall=wall)
    result = run(diagram, context, logs, 1.0)
    t = result["time"]
    assert result["force"][0].max() > 90.0
    np.testing.assert_allclose(result["tool_state"][0], z3_0 + a * (1 - np.cos(omega * t)), atol=1e-6)
    a_n = instantaneous_normal_acceleration(arm, diagram, context, result)
    assert np.max(np.abs(a_n - result["u"][0])) < 1e-7

    diagram, context, arm, logs = build_arm_diagram(
        ArmConfig(), z3_0, a * omega**2, omega, wall=wall, feed_force=False)
    result = run(diagram, context, logs, 1.0)
    a_n = instantaneous_normal_acceleration(arm, diagram, context, result)
    deviation = np.abs(a_n - result["u"][0])
    in_contact = result["force"][0] > 10.0
    # Without feed-forward the contact force decelerates a tip of roughly 50-60 kg effective mass.
    assert np.all(deviation[in_contact] > result["force"][0, in_contact] / 100.0)


def sampled_double_integrator(z3_0, z4_0, u, period):
    """z3 at t_k of a double integrator driven by u held over each period."""
    z3 = np.empty(len(u))
    z3[0], z4 = z3_0, z4_0
    for k in range(len(u) - 1):
        z3[k + 1] = z3[k] + period * z4 + 0.5 * period**2 * u[k]
        z4 += period * u[k]
    return z3


@pytest.mark.parametrize("wall", [None, -0.01])
def test_sampled_inner_loop_tracks_within_the_zero_order_hold_error(wall):
    """Torques computed every 4 ms and held (measured force sampled with them). Over each period
    the mean tip acceleration equals u(t_k) to 1e-3 m/s^2 in free motion; in contact it is off by
    the force change within the period over the effective mass (<= |df| / 40 kg), since the
    feed-forward holds f_c(t_k). The torque output depends on the state only."""
    period, a, omega = 0.004, 0.025, 2 * np.pi
    diagram, context, arm, logs = build_arm_diagram(
        ArmConfig(control_period=period), -0.05, a * omega**2, omega, wall=wall, log_period=period)
    feedback = arm.feedback_linearization
    assert feedback.period() == period
    assert not feedback.HasDirectFeedthrough(
        feedback.get_tool_acceleration_input_port().get_index(),
        feedback.get_actuation_output_port().get_index())
    result = run(diagram, context, logs, 1.0)
    z3, z4 = result["tool_state"]
    u = result["u"][0]
    force = result["force"][0]
    error = np.diff(z4) / period - u[:-1]
    if wall is None:
        assert np.max(np.abs(error)) < 1e-3
        assert np.max(np.abs(z3 - sampled_double_integrator(-0.05, 0.0, u, period))) < 1e-4
    else:
        assert force.max() > 90.0
        assert np.all(np.abs(error) <= np.abs(np.diff(force)) / 40.0 + 1e-3)
        assert np.max(np.abs(z3 - sampled_double_integrator(-0.05, 0.0, u, period))) < 2e-3
    assert np.max(np.abs(result["tool_position"][0] - ORIGIN[0])) < 1e-4
    assert np.max(np.abs(result["tool_pitch"][0])) < 1e-4


def test_unreachable_initial_position_is_rejected():
    _, arm = make_arm()
    # Beyond the arm's length: the inverse kinematics does not converge.
    with pytest.raises(OutOfReach, match="did not converge"):
        arm.configuration_for(-1.2)
    # Within its length, but the tool pitched up needs a wrist angle past the joint's limit.
    with pytest.raises(OutOfReach, match="within its joint limits"):
        arm.configuration_for(-0.05, pitch=3.0)
    # A singular Jacobian on the way (as at a fully stretched arm) is out of reach too.
    task = arm.task()
    task.task_jacobian = lambda context: np.zeros((3, 3))
    with pytest.raises(OutOfReach, match="singular"):
        task.configuration_for(arm.tool_position_for(-0.05), 0.0, [0.1, 0.2, 0.3])


def test_a_scenario_names_the_start_the_arm_cannot_reach_and_nothing_else():
    scenario = load_scenario("arm_ideal", {"tool.initial_z3": -1.5})
    with pytest.raises(ParameterError, match="tool.initial_z3: the arm cannot reach z3 = -1.5 m"):
        build_diagram(scenario)


def test_another_fault_while_adding_the_arm_is_not_called_out_of_reach(monkeypatch):
    import active_damping.diagrams.scenario.tools

    def broken_add_arm(*args, **kwargs):
        raise ValueError("a fault that has nothing to do with reach")

    monkeypatch.setattr(active_damping.diagrams.scenario.tools, "add_arm", broken_add_arm)
    with pytest.raises(ValueError, match="nothing to do with reach") as raised:
        build_diagram(load_scenario("arm_ideal"))
    assert not isinstance(raised.value, ParameterError)


def test_desired_task_acceleration_is_the_pd_laws_of_the_docstring():
    _, arm = make_arm()
    feedback = arm.feedback_linearization
    context = arm.plant.CreateDefaultContext()
    arm.plant.SetPositionsAndVelocities(context, ARM_STATES[3])
    kinematics = arm.task().kinematics(context)
    target = np.array([1.03, 0.2, 0.5])
    a = feedback.desired_task_acceleration(kinematics, 0.7, target, 0.1)
    x, xdot = kinematics.task_position, kinematics.task_velocity
    tangent = arm.task().tangent
    np.testing.assert_allclose(a, [
        0.7,
        400.0 * (tangent @ target - x[1]) - 40.0 * xdot[1],
        400.0 * wrap_angle(0.1 - x[2]) - 40.0 * xdot[2]], rtol=1e-12)
