"""The three-link arm: tool kinematics along the contact normal, task-space feedback linearisation
(computed torque with force feed-forward) and the contact force applied to the tool tip.

The arm moves in the world x-z plane (all joints about the world y axis). Its task space has three
coordinates, all taken at the origin of the tool frame T (the tool tip):

- along the contact normal n:        z = n . p_WT                (the direction z3 is measured in)
- along the in-plane tangent t:      x = t . p_WT,  t = n x y_W  (unit, in the x-z plane, orthogonal to n)
- the tool pitch:                    theta, with R_WT = Ry(theta)  (rotation about world +y)

For n = [0, 0, -1] the tangent is t = [1, 0, 0].

The maths lives in :class:`PlanarToolTask`, which evaluates positions, Jacobians and bias
accelerations with the MultibodyPlant's own functions; the LeafSystems are thin adapters around it.
"""

import dataclasses
import math

import numpy as np

from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import LeafSystem

_WORLD_Y = np.array([0.0, 1.0, 0.0])


def _unit_in_plane_normal(contact_normal):
    n = np.asarray(contact_normal, dtype=float).reshape(-1)
    if n.shape != (3,) or not np.all(np.isfinite(n)):
        raise ValueError(f"contact_normal must be a finite 3-vector, got {contact_normal!r}")
    norm = np.linalg.norm(n)
    if norm < 1e-12:
        raise ValueError("contact_normal must be nonzero")
    n = n / norm
    if abs(n[1]) > 1e-9:
        raise ValueError(f"contact_normal must lie in the arm's x-z plane (y component 0), got {contact_normal!r}")
    return n


def _vector3(value, name):
    v = np.asarray(value, dtype=float).reshape(-1)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ValueError(f"{name} must be a finite 3-vector, got {value!r}")
    return v


def _positive(value, name):
    value = float(value)
    if not np.isfinite(value) or value <= 0.0:
        raise ValueError(f"{name} must be positive and finite, got {value!r}")
    return value


def _nonnegative(value, name):
    value = float(value)
    if not np.isfinite(value) or value < 0.0:
        raise ValueError(f"{name} must be nonnegative and finite, got {value!r}")
    return value


def wrap_angle(angle):
    """Maps an angle to [-pi, pi)."""
    return (angle + np.pi) % (2.0 * np.pi) - np.pi


@dataclasses.dataclass
class TaskKinematics:
    """The tool tip's kinematics at one arm state (world frame; task order [n, t, pitch])."""

    tool_position: np.ndarray
    tool_velocity: np.ndarray
    task_position: np.ndarray
    task_velocity: np.ndarray
    spatial_jacobian: np.ndarray
    task_jacobian: np.ndarray


class PlanarToolTask:
    """Task-space kinematics of a planar arm's tool tip, from a finalised MultibodyPlant.

    The plant must hold exactly the arm: three positions, three velocities, three actuators. All
    functions take a plant context (the caller owns it) whose state has already been set.

    Args:
        plant: finalised MultibodyPlant.
        contact_normal: unit vector n in the world frame (normalised here), in the x-z plane.
        tool_frame_name: name of the frame at the tool tip.
    """

    def __init__(self, plant, contact_normal, tool_frame_name="tool"):
        if not plant.is_finalized():
            raise ValueError("plant must be finalized")
        if plant.num_positions() != 3 or plant.num_velocities() != 3:
            raise ValueError(
                f"plant must hold exactly the three-joint arm (3 positions and velocities), got "
                f"{plant.num_positions()} positions, {plant.num_velocities()} velocities")
        if plant.num_actuators() != 3:
            raise ValueError(f"plant must have 3 actuators, got {plant.num_actuators()}")
        if not plant.HasFrameNamed(tool_frame_name):
            raise ValueError(f"tool_frame_name {tool_frame_name!r} is not a frame of the plant")
        self.plant = plant
        self.normal = _unit_in_plane_normal(contact_normal)
        self.tangent = np.cross(self.normal, _WORLD_Y)
        self.tool_frame = plant.GetFrameByName(tool_frame_name)
        self.world_frame = plant.world_frame()
        # Rows of the 6D spatial quantities [w; v] selected by the task [n; t; pitch].
        self._selection = np.zeros((3, 6))
        self._selection[0, 3:] = self.normal
        self._selection[1, 3:] = self.tangent
        self._selection[2, :3] = _WORLD_Y
        self._nx, self._nz = float(self.normal[0]), float(self.normal[2])
        self._tx, self._tz = float(self.tangent[0]), float(self.tangent[2])
        self._origin = np.zeros(3)
        B = plant.MakeActuationMatrix()
        # None when actuators are in joint order with unit gains (the SDF's case).
        self._actuation_from_generalized = None if np.array_equal(B, np.eye(3)) else np.linalg.inv(B)

    def tool_pose(self, context):
        """X_WT, the pose of the tool frame in the world."""
        return self.tool_frame.CalcPoseInWorld(context)

    def tool_position(self, context):
        return self.tool_pose(context).translation().copy()

    def spatial_jacobian(self, context):
        """J (6 x 3) with [w_WT; v_WT] = J v, for the tool tip, expressed in the world."""
        return self.plant.CalcJacobianSpatialVelocity(
            context, JacobianWrtVariable.kV, self.tool_frame, self._origin,
            self.world_frame, self.world_frame)

    def translational_jacobian(self, context):
        """Jv (3 x 3) with v_WT = Jv v."""
        return self.spatial_jacobian(context)[3:, :]

    def tool_velocity(self, context):
        return self.tool_frame.CalcSpatialVelocityInWorld(context).translational()

    def normal_state(self, context, surface_origin):
        """(z3, z4) = (n . (p_WT - surface_origin), n . v_WT), without Jacobians."""
        p = self.tool_frame.CalcPoseInWorld(context).translation()
        v = self.tool_frame.CalcSpatialVelocityInWorld(context).translational()
        nx, nz = self._nx, self._nz
        return (nx * (p[0] - surface_origin[0]) + nz * (p[2] - surface_origin[2]),
                nx * v[0] + nz * v[2])

    def _task_position(self, X_WT):
        p = X_WT.translation()
        # R_WT = Ry(theta) = [[c, 0, s], [0, 1, 0], [-s, 0, c]].
        R = X_WT.rotation().matrix()
        return np.array([self._nx * p[0] + self._nz * p[2], self._tx * p[0] + self._tz * p[2],
                         math.atan2(R[0, 2], R[0, 0])])

    def kinematics(self, context):
        """All of :class:`TaskKinematics` from one pose and one Jacobian evaluation."""
        X_WT = self.tool_frame.CalcPoseInWorld(context)
        J = self.spatial_jacobian(context)
        v = self.plant.GetVelocities(context)
        J_task = self._selection @ J
        return TaskKinematics(tool_position=X_WT.translation(), tool_velocity=J[3:, :] @ v,
                              task_position=self._task_position(X_WT), task_velocity=J_task @ v,
                              spatial_jacobian=J, task_jacobian=J_task)

    def task_position(self, context):
        """[n . p_WT, t . p_WT, theta]."""
        return self._task_position(self.tool_frame.CalcPoseInWorld(context))

    def task_jacobian(self, context):
        """J_task (3 x 3): task velocity = J_task v."""
        return self._selection @ self.spatial_jacobian(context)

    def task_bias(self, context):
        """Jdot_task v: the task acceleration at zero generalized acceleration."""
        A = self.plant.CalcBiasSpatialAcceleration(
            context, JacobianWrtVariable.kV, self.tool_frame, self._origin,
            self.world_frame, self.world_frame)
        a = A.translational()
        return np.array([self._nx * a[0] + self._nz * a[2], self._tx * a[0] + self._tz * a[2],
                         A.rotational()[1]])

    def task_acceleration(self, context, vdot):
        """Task acceleration for generalized acceleration vdot."""
        return self.task_jacobian(context) @ np.asarray(vdot) + self.task_bias(context)

    def effective_inertia_along_normal(self, context):
        """The tip's effective mass along n, two ways.

        Returns (free, held): ``free`` = 1 / (n^T Jv M^-1 Jv^T n), the mass a force along n sees
        when the other task directions are free; ``held`` = Lambda_nn of the task-space inertia
        Lambda = (J M^-1 J^T)^-1, the mass it sees when the tangent and pitch are held rigidly.
        """
        M = self.plant.CalcMassMatrix(context)
        M_inv = np.linalg.inv(M)
        J = self.task_jacobian(context)
        free = 1.0 / float(J[0] @ M_inv @ J[0])
        held = float(np.linalg.inv(J @ M_inv @ J.T)[0, 0])
        return free, held

    def computed_torque(self, context, task_acceleration_desired, contact_force, kinematics=None):
        """Joint torques (in actuator order) that give the task acceleration
        ``task_acceleration_desired`` while the environment pushes the tip with ``contact_force``
        (3-vector, world frame). ``kinematics`` may pass :meth:`kinematics` of the same context.

        M vdot + C(q, v) v = tau_g(q) + tau + Jv^T F (MultibodyPlant's equations of motion), with
        vdot = J_task^-1 (a_des - Jdot_task v), gives
        tau = M vdot + C v - tau_g - Jv^T F.
        """
        plant = self.plant
        if kinematics is None:
            kinematics = self.kinematics(context)
        J_full = kinematics.spatial_jacobian
        J = kinematics.task_jacobian
        vdot = np.linalg.solve(J, np.asarray(task_acceleration_desired) - self.task_bias(context))
        M = plant.CalcMassMatrix(context)
        tau = (M @ vdot + plant.CalcBiasTerm(context)
               - plant.CalcGravityGeneralizedForces(context)
               - J_full[3:, :].T @ np.asarray(contact_force))
        if self._actuation_from_generalized is None:
            return tau
        return self._actuation_from_generalized @ tau

    def configuration_for(self, tool_position, pitch, q_guess, tolerance=1e-12, max_iterations=100):
        """Inverse kinematics: q with tool tip at ``tool_position`` (its y component is ignored)
        and tool pitch ``pitch``, by Newton's method on the task coordinates from ``q_guess``
        (which selects the branch, e.g. elbow up). Raises RuntimeError if it does not converge."""
        p = _vector3(tool_position, "tool_position")
        target = np.array([self.normal @ p, self.tangent @ p, float(pitch)])
        context = self.plant.CreateDefaultContext()
        q = np.array(q_guess, dtype=float)
        for _ in range(max_iterations):
            self.plant.SetPositions(context, q)
            error = target - self.task_position(context)
            error[2] = wrap_angle(error[2])
            if np.max(np.abs(error)) < tolerance:
                return q
            step = np.linalg.solve(self.task_jacobian(context), error)
            # Limit the step so that a poor guess does not jump branches.
            largest = np.max(np.abs(step))
            if largest > 0.3:
                step *= 0.3 / largest
            q = q + step
        raise RuntimeError(f"inverse kinematics did not converge for tool_position={p}, pitch={pitch}")


class ToolKinematics(LeafSystem):
    """The arm's tool tip, seen along the contact normal and in the world.

    ``tool_state`` = [z3, z4] with z3 = n . (p_WT - surface_origin), z4 = n . v_WT (DESIGN.md:
    z3 = 0 on the resting contact surface, positive into the environment). ``tool_position`` and
    ``tool_velocity`` are the tip's world position and velocity, ``tool_pitch`` the tool's pitch
    angle (0: pointing straight down for the arm in models/arm.sdf).

    .. pydrake_system::

        name: ToolKinematics
        input_ports:
        - arm_state
        output_ports:
        - tool_state
        - tool_position
        - tool_velocity
        - tool_pitch

    Args:
        plant: the finalised MultibodyPlant of the arm (read only; the system keeps its own
            plant context).
        contact_normal: n, world frame, in the x-z plane.
        surface_origin: world point where z3 = 0 (the contact point at rest).
        tool_frame_name: frame at the tool tip.
    """

    def __init__(self, plant, contact_normal, surface_origin, tool_frame_name="tool"):
        super().__init__()
        self._task = PlanarToolTask(plant, contact_normal, tool_frame_name)
        self._surface_origin = _vector3(surface_origin, "surface_origin")
        self._plant_context = plant.CreateDefaultContext()
        self._last_state = None
        nx = plant.num_multibody_states()
        self._arm_state = self.DeclareVectorInputPort("arm_state", nx)
        self._tool_state = self.DeclareVectorOutputPort("tool_state", 2, self._calc_tool_state)
        self._tool_position = self.DeclareVectorOutputPort("tool_position", 3, self._calc_tool_position)
        self._tool_velocity = self.DeclareVectorOutputPort("tool_velocity", 3, self._calc_tool_velocity)
        self._tool_pitch = self.DeclareVectorOutputPort("tool_pitch", 1, self._calc_tool_pitch)

    def get_arm_state_input_port(self):
        return self._arm_state

    def get_tool_state_output_port(self):
        return self._tool_state

    def get_tool_position_output_port(self):
        return self._tool_position

    def get_tool_velocity_output_port(self):
        return self._tool_velocity

    def get_tool_pitch_output_port(self):
        return self._tool_pitch

    def task(self):
        return self._task

    def _update_plant(self, context):
        # Outputs are usually evaluated together at one arm state; setting the same state again
        # would throw away the plant context's kinematics cache.
        state = self._arm_state.Eval(context)
        key = state.tobytes()
        if key != self._last_state:
            self._task.plant.SetPositionsAndVelocities(self._plant_context, state)
            self._last_state = key
        return self._plant_context

    def _calc_tool_state(self, context, output):
        output.SetFromVector(self._task.normal_state(self._update_plant(context), self._surface_origin))

    def _calc_tool_position(self, context, output):
        output.SetFromVector(self._task.tool_position(self._update_plant(context)))

    def _calc_tool_velocity(self, context, output):
        output.SetFromVector(self._task.tool_velocity(self._update_plant(context)))

    def _calc_tool_pitch(self, context, output):
        output.SetFromVector([self._task.task_position(self._update_plant(context))[2]])


class TaskSpaceFeedbackLinearization(LeafSystem):
    """Computed-torque inner loop that makes the tool tip a double integrator along the contact
    normal (the paper's Section II: robot dynamics feedback-linearised to z3'' = u), and holds the
    other task directions with PD control.

    Desired task accelerations (world frame, see the module docstring for n, t, theta):

        a_n = u                                                (tool_acceleration)
        a_t = kp_t t.(surface_target - p_WT) - kd_t t.v_WT     (feed-forward from the workpiece)
        a_theta = kp_r wrap(theta_ref - theta) - kd_r w_y      (orientation_target)

    and, with F = -n f_c the force the environment applies to the tip (f_c = measured_force),

        tau = M J^-1 (a_des - Jdot v) + C(q, v) v - tau_g(q) - Jv^T F.

    With the true force equal to the measured one, the plant then obeys z3'' = u exactly. M, C v,
    tau_g, J and Jdot v come from the plant (CalcMassMatrix, CalcBiasTerm,
    CalcGravityGeneralizedForces, CalcJacobianSpatialVelocity, CalcBiasSpatialAcceleration)
    evaluated on a plant context owned by this system.

    ``period=None``: continuous, the torque is a direct-feedthrough function of the inputs.
    ``period > 0``: the torque is computed by a periodic discrete update (and at initialisation)
    and held between updates (zero-order hold); ``actuation`` then depends on the state only. Like
    every Drake discrete update, the update at t_k reads the inputs' values from before t_k: a
    discrete controller updating at the same instants is seen one period late.

    Only the components of ``surface_target`` orthogonal to n (in the arm's plane) are used; its
    component along n and its y component are ignored. ``orientation_target`` is optional: left
    unconnected, the constructor's ``orientation_target`` is used.

    .. pydrake_system::

        name: TaskSpaceFeedbackLinearization
        input_ports:
        - arm_state
        - tool_acceleration
        - surface_target
        - orientation_target (optional)
        - measured_force
        output_ports:
        - actuation

    Args:
        plant: the finalised MultibodyPlant of the arm.
        contact_normal: n, world frame, in the x-z plane.
        tool_frame_name: frame at the tool tip.
        tangent_stiffness, tangent_damping: kp_t [1/s^2], kd_t [1/s].
        orientation_stiffness, orientation_damping: kp_r [1/s^2], kd_r [1/s].
        orientation_target: theta_ref [rad] used when the orientation_target port is unconnected.
        period: None (continuous) or the sampling period [s] of the torque loop.
    """

    def __init__(self, plant, contact_normal, tool_frame_name="tool", tangent_stiffness=400.0,
                 tangent_damping=40.0, orientation_stiffness=400.0, orientation_damping=40.0,
                 orientation_target=0.0, period=None):
        super().__init__()
        self._task = PlanarToolTask(plant, contact_normal, tool_frame_name)
        self._kp_t = _nonnegative(tangent_stiffness, "tangent_stiffness")
        self._kd_t = _nonnegative(tangent_damping, "tangent_damping")
        self._kp_r = _nonnegative(orientation_stiffness, "orientation_stiffness")
        self._kd_r = _nonnegative(orientation_damping, "orientation_damping")
        self._default_orientation_target = float(orientation_target)
        if not np.isfinite(self._default_orientation_target):
            raise ValueError(f"orientation_target must be finite, got {orientation_target!r}")
        self._period = None if period is None else _positive(period, "period")
        self._plant_context = plant.CreateDefaultContext()

        nx = plant.num_multibody_states()
        self._arm_state = self.DeclareVectorInputPort("arm_state", nx)
        self._tool_acceleration = self.DeclareVectorInputPort("tool_acceleration", 1)
        self._surface_target = self.DeclareVectorInputPort("surface_target", 3)
        self._orientation_target = self.DeclareVectorInputPort("orientation_target", 1)
        self._measured_force = self.DeclareVectorInputPort("measured_force", 1)
        if self._period is None:
            self._actuation = self.DeclareVectorOutputPort("actuation", 3, self._calc_actuation)
        else:
            self._torque_state = self.DeclareDiscreteState(3)
            self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update_torque)
            self.DeclareInitializationDiscreteUpdateEvent(self._update_torque)
            self._actuation = self.DeclareStateOutputPort("actuation", self._torque_state)

    def get_arm_state_input_port(self):
        return self._arm_state

    def get_tool_acceleration_input_port(self):
        return self._tool_acceleration

    def get_surface_target_input_port(self):
        return self._surface_target

    def get_orientation_target_input_port(self):
        return self._orientation_target

    def get_measured_force_input_port(self):
        return self._measured_force

    def get_actuation_output_port(self):
        return self._actuation

    def period(self):
        return self._period

    def task(self):
        return self._task

    def desired_task_acceleration(self, kinematics, u, surface_target, orientation_target):
        """a_des = [u, a_t, a_theta] for the tool kinematics ``kinematics`` (a
        :class:`TaskKinematics`)."""
        task = self._task
        x = kinematics.task_position
        xdot = kinematics.task_velocity
        a_t = self._kp_t * (task.tangent @ np.asarray(surface_target) - x[1]) - self._kd_t * xdot[1]
        a_r = self._kp_r * wrap_angle(orientation_target - x[2]) - self._kd_r * xdot[2]
        return np.array([u, a_t, a_r])

    def _torque(self, context):
        task = self._task
        task.plant.SetPositionsAndVelocities(self._plant_context, self._arm_state.Eval(context))
        if self._orientation_target.HasValue(context):
            theta_ref = self._orientation_target.Eval(context)[0]
        else:
            theta_ref = self._default_orientation_target
        kinematics = task.kinematics(self._plant_context)
        a_des = self.desired_task_acceleration(
            kinematics, self._tool_acceleration.Eval(context)[0],
            self._surface_target.Eval(context), theta_ref)
        contact_force = -task.normal * self._measured_force.Eval(context)[0]
        return task.computed_torque(self._plant_context, a_des, contact_force, kinematics)

    def _calc_actuation(self, context, output):
        output.SetFromVector(self._torque(context))

    def _update_torque(self, context, discrete_state):
        discrete_state.set_value(self._torque(context))


class ToolContactSpatialForce(LeafSystem):
    """The scalar contact force f_c as the spatial force the environment applies to the tool:
    -n f_c at the origin of the tool frame (DESIGN.md: f_c pushes the tool along -n), for the
    MultibodyPlant's ``applied_spatial_force`` input.

    .. pydrake_system::

        name: ToolContactSpatialForce
        input_ports:
        - contact_force
        output_ports:
        - spatial_forces

    Args:
        plant: the finalised MultibodyPlant of the arm.
        contact_normal: n, world frame.
        tool_frame_name: frame at the tool tip (the point of application).
    """

    def __init__(self, plant, contact_normal, tool_frame_name="tool"):
        super().__init__()
        if not plant.is_finalized():
            raise ValueError("plant must be finalized")
        if not plant.HasFrameNamed(tool_frame_name):
            raise ValueError(f"tool_frame_name {tool_frame_name!r} is not a frame of the plant")
        n = np.asarray(contact_normal, dtype=float).reshape(-1)
        if n.shape != (3,) or not np.all(np.isfinite(n)) or np.linalg.norm(n) < 1e-12:
            raise ValueError(f"contact_normal must be a finite nonzero 3-vector, got {contact_normal!r}")
        self._normal = n / np.linalg.norm(n)
        frame = plant.GetFrameByName(tool_frame_name)
        self._force = ExternallyAppliedSpatialForce()
        self._force.body_index = frame.body().index()
        self._force.p_BoBq_B = frame.GetFixedPoseInBodyFrame().translation().copy()
        self._torque_free = np.zeros(3)
        self._contact_force = self.DeclareVectorInputPort("contact_force", 1)
        self._spatial_forces = self.DeclareAbstractOutputPort(
            "spatial_forces", lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._calc_spatial_forces)

    def get_contact_force_input_port(self):
        return self._contact_force

    def get_spatial_forces_output_port(self):
        return self._spatial_forces

    def _calc_spatial_forces(self, context, output):
        f_c = self._contact_force.Eval(context)[0]
        self._force.F_Bq_W = SpatialForce(self._torque_free, -self._normal * f_c)
        output.set_value([self._force])
