"""Task-space kinematics of the planar three-link arm's tool tip (plain Python on a MultibodyPlant).

The arm moves in the world x-z plane (all joints about the world y axis). Its task space has three
coordinates, all taken at the origin of the tool frame T (the tool tip):

- along the contact normal n:        z = n . p_WT                (the direction z3 is measured in)
- along the in-plane tangent t:      x = t . p_WT,  t = n x y_W  (unit, in the x-z plane, orthogonal to n)
- the tool pitch:                    theta, with R_WT = Ry(theta)  (rotation about world +y)

For n = [0, 0, -1] the tangent is t = [1, 0, 0]. :class:`PlanarToolTask` evaluates positions,
Jacobians, bias accelerations and the computed torque with the MultibodyPlant's own functions.
"""

import dataclasses
import math

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable, MultibodyForces

_WORLD_Y = np.array([0.0, 1.0, 0.0])


class OutOfReach(ValueError):
    """A tool pose the arm cannot take: its inverse kinematics has no solution from the guess,
    or the solution is outside the joint limits."""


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


def wrap_angle(angle):
    """Maps an angle to [-pi, pi)."""
    return (angle + np.pi) % (2.0 * np.pi) - np.pi


def solve3(rows, rhs):
    """x with A x = rhs for a 3x3 A given by its rows, by Cramer's rule in floats (the task
    Jacobian away from singular configurations); raises LinAlgError when A is singular."""
    (a, b, c), (d, e, f), (g, h, i) = rows
    r0, r1, r2 = rhs
    c0, c1, c2 = e * i - f * h, f * g - d * i, d * h - e * g
    determinant = a * c0 + b * c1 + c * c2
    if determinant == 0.0 or not math.isfinite(determinant):
        raise np.linalg.LinAlgError("singular task Jacobian")
    return ((r0 * c0 + b * (f * r2 - r1 * i) + c * (r1 * h - e * r2)) / determinant,
            (a * (r1 * i - f * r2) + r0 * c1 + c * (d * r2 - r1 * g)) / determinant,
            (a * (e * r2 - r1 * h) + b * (r1 * g - d * r2) + r0 * c2) / determinant)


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
        self._force_elements = MultibodyForces(plant)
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
        return np.array(self._task_bias_terms(context))

    def _task_bias_terms(self, context):
        A = self.plant.CalcBiasSpatialAcceleration(
            context, JacobianWrtVariable.kV, self.tool_frame, self._origin,
            self.world_frame, self.world_frame)
        ax, _, az = A.translational().tolist()
        return (self._nx * ax + self._nz * az, self._tx * ax + self._tz * az,
                float(A.rotational()[1]))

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

    def task_terms(self, context):
        """(x, xdot, rows) in plain floats: the task position [n . p_WT, t . p_WT, theta], the
        task velocity, and the rows of J_task (xdot = J_task v), from one pose and one Jacobian
        evaluation (what the torque loop needs, without numpy's per-call overhead)."""
        X_WT = self.tool_frame.CalcPoseInWorld(context)
        _, pitch, _, Jx, _, Jz = self.spatial_jacobian(context).tolist()
        v0, v1, v2 = self.plant.GetVelocities(context).tolist()
        nx, nz, tx, tz = self._nx, self._nz, self._tx, self._tz
        normal = (nx * Jx[0] + nz * Jz[0], nx * Jx[1] + nz * Jz[1], nx * Jx[2] + nz * Jz[2])
        tangent = (tx * Jx[0] + tz * Jz[0], tx * Jx[1] + tz * Jz[1], tx * Jx[2] + tz * Jz[2])
        rows = (normal, tangent, tuple(pitch))
        px, _, pz = X_WT.translation().tolist()
        (r00, _, r02), _, _ = X_WT.rotation().matrix().tolist()
        x = (nx * px + nz * pz, tx * px + tz * pz, math.atan2(r02, r00))
        xdot = tuple(r0 * v0 + r1 * v1 + r2 * v2 for r0, r1, r2 in rows)
        return x, xdot, rows

    def computed_torque(self, context, task_acceleration_desired, contact_force, kinematics=None):
        """Joint torques (in actuator order) that give the task acceleration
        ``task_acceleration_desired`` while the environment pushes the tip with ``contact_force``
        (3-vector, world frame). ``kinematics`` may pass :meth:`kinematics` of the same context.

        M vdot + C(q, v) v = tau_g(q) + tau + Jv^T F (MultibodyPlant's equations of motion), with
        vdot = J_task^-1 (a_des - Jdot_task v), gives
        tau = M vdot + C v - tau_g - Jv^T F. The first three terms are one inverse-dynamics call
        of the plant (its force elements, gravity here, given as the applied forces).
        """
        if kinematics is None:
            kinematics = self.kinematics(context)
        Jv = kinematics.spatial_jacobian[3:, :]
        return self.torque_from_task_rows(
            context, task_acceleration_desired, kinematics.task_jacobian.tolist(),
            -(Jv.T @ np.asarray(contact_force, dtype=float)))

    def torque_from_task_rows(self, context, task_acceleration_desired, rows, contact_torque):
        """:meth:`computed_torque` from the rows of J_task (:meth:`task_terms`) and the generalized
        force of the contact, ``contact_torque`` = -Jv^T F (3 floats or an array)."""
        b0, b1, b2 = self._task_bias_terms(context)
        a0, a1, a2 = task_acceleration_desired
        vdot = solve3(rows, (a0 - b0, a1 - b1, a2 - b2))
        self.plant.CalcForceElementsContribution(context, self._force_elements)
        tau = (self.plant.CalcInverseDynamics(context, np.array(vdot), self._force_elements)
               + np.asarray(contact_torque, dtype=float))
        if self._actuation_from_generalized is None:
            return tau
        return self._actuation_from_generalized @ tau

    def configuration_for(self, tool_position, pitch, q_guess, tolerance=1e-12, max_iterations=100):
        """Inverse kinematics: q with tool tip at ``tool_position`` (its y component is ignored)
        and tool pitch ``pitch``, by Newton's method on the task coordinates from ``q_guess``
        (which selects the branch, e.g. elbow up). Raises :class:`OutOfReach` if it does not
        converge or meets a singular configuration."""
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
            try:
                step = np.linalg.solve(self.task_jacobian(context), error)
            except np.linalg.LinAlgError:
                raise OutOfReach(f"the arm is singular (stretched or folded) on the way to "
                                 f"tool_position={p}, pitch={pitch}") from None
            # Limit the step so that a poor guess does not jump branches.
            largest = np.max(np.abs(step))
            if largest > 0.3:
                step *= 0.3 / largest
            q = q + step
        raise OutOfReach(f"inverse kinematics did not converge for tool_position={p}, pitch={pitch}")
