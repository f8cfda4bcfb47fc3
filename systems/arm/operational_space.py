"""Task-space inverse dynamics for a redundant arm (operational-space control): any arm model,
its tool point driven along the contact normal by the law's acceleration.

The task is the tool point's full pose, at the origin of the task frame P (the tool frame moved
by the probe's offset), in the world:

- along the contact normal n:    the law's acceleration u (z3 = n . (p_WP - surface_origin));
- across it:                     a PD to the target's components across n;
- the orientation:               a PD to R_ref (the rotation vector of R_ref R_WP^T);

and the joints' posture is held by a PD in the dynamically consistent null space of the task
(Khatib's formulation). With J the task Jacobian (6 x nv, [w; v] of P in the world), M the mass
matrix, Lambda = (J M^-1 J^T)^-1 and Jbar = M^-1 J^T Lambda,

    tau = J^T Lambda (a_des - Jdot v) + C v - tau_g + D v + f_c J_v^T n + (I - J^T Jbar^T) M a_0,

with D the model's joint damping, f_c the measured contact force (the environment pushes the
tool point by -n f_c) and a_0 = kp_q (q_posture - q) - kd_q v the posture's acceleration. With
the true force equal to the measured one, J vdot = a_des - Jdot v: the tool point obeys
z3'' = u. The torque is saturated at the joints' limits and held between the loop's samples.

:class:`SpatialToolTask` holds the kinematics (Drake's own functions on the controller's plant),
:class:`OperationalSpaceController` the loop and :class:`SpatialToolKinematics` the tool's
signals (the tool state along n, its position, its errors across n and in orientation).
"""

from dataclasses import dataclass

import numpy as np
from pydrake.math import RotationMatrix
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import LeafSystem

from active_damping.systems.arm.feedback_linearization import TaskSpaceGains
from active_damping.systems.parameters import (require_non_negative, require_optional_positive,
                                               require_positive)


@dataclass
class OperationalSpaceGains(TaskSpaceGains):
    """The PD gains of the directions the loop holds: the planar loop's across the normal
    (1/s^2, 1/s) and of the orientation (1/s^2, 1/s), and the posture's in the null space
    (1/s^2, 1/s)."""

    posture_stiffness: float = 25.0
    posture_damping: float = 10.0

    def validate(self):
        TaskSpaceGains.validate(self)
        for name in ("posture_stiffness", "posture_damping"):
            require_non_negative(name, getattr(self, name))
        return self


def rotation_error(R_ref, R):
    """The rotation vector (world, rad) that turns R into R_ref: the axis-angle of R_ref R^T."""
    angle_axis = (R_ref.multiply(R.inverse())).ToAngleAxis()
    return angle_axis.axis() * angle_axis.angle()


class SpatialToolTask:
    """The tool point's kinematics on the controller's plant of an arm: the task frame (a frame
    of ``plant``), the contact normal n, the velocity indices of the arm's joints."""

    def __init__(self, plant, task_frame, contact_normal):
        self.plant = plant
        self.frame = task_frame
        n = np.asarray(contact_normal, dtype=float)
        self.normal = n / np.linalg.norm(n)
        self.across = np.eye(3) - np.outer(self.normal, self.normal)

    def pose(self, context):
        return self.frame.CalcPoseInWorld(context)

    def jacobian(self, context):
        """J (6 x nv): [w_WP; v_WP] = J v."""
        world = self.plant.world_frame()
        return self.plant.CalcJacobianSpatialVelocity(
            context, JacobianWrtVariable.kV, self.frame, np.zeros(3), world, world)

    def bias(self, context):
        """Jdot v (6), [angular; translational]."""
        world = self.plant.world_frame()
        return self.plant.CalcBiasSpatialAcceleration(
            context, JacobianWrtVariable.kV, self.frame, np.zeros(3), world,
            world).get_coeffs()

    def normal_state(self, context, surface_origin):
        """[z3, z4]: the tool point along n from ``surface_origin``, and its speed."""
        position = self.pose(context).translation()
        velocity = self.jacobian(context)[3:] @ self.plant.GetVelocities(context)
        return np.array([float(self.normal @ (position - surface_origin)),
                         float(self.normal @ velocity)])

    def manipulability(self, context):
        """sqrt(det(J J^T)) of the task Jacobian (the arm's distance from a singularity)."""
        J = self.jacobian(context)
        return float(np.sqrt(max(np.linalg.det(J @ J.T), 0.0)))


class OperationalSpaceController(LeafSystem):
    """The loop of the module docstring, sampled every ``period`` (s) with zero-order hold (and
    at initialisation), or continuous (``period`` None: a direct-feedthrough function of the
    inputs); the torque saturated at ``torque_limits`` (N m, one per velocity of the
    controller's plant). ``saturation`` counts the joints at their limit in the held torque.

    With ``disturbance_time_constant`` (s), a disturbance observer estimates at every sample the
    generalized force the controller's model does not explain (the links' masses off, a
    gravity error, friction) from the velocity's change over the last period, filtered to that
    time constant, and the torque takes it out.

    The inputs' ``surface_target`` is a world position (its components across n are the
    target); ``measured_force`` the force the tool presses with along n.

    .. pydrake_system::

        name: OperationalSpaceController
        input_ports:
        - arm_state
        - tool_acceleration
        - surface_target
        - measured_force
        output_ports:
        - actuation
        - saturation
    """

    def __init__(self, plant, task_frame_name, contact_normal, orientation_target, posture,
                 torque_limits, period, gains=None, disturbance_time_constant=None):
        super().__init__()
        self._plant = plant
        self._context = plant.CreateDefaultContext()
        self._task = SpatialToolTask(plant, plant.GetFrameByName(task_frame_name),
                                     contact_normal)
        self._gains = (gains or OperationalSpaceGains()).validate()
        self._R_ref = RotationMatrix(orientation_target)
        self._posture = np.asarray(posture, dtype=float)
        nv = plant.num_velocities()
        self._limits = np.asarray(torque_limits, dtype=float)
        if self._posture.shape != (plant.num_positions(),) or self._limits.shape != (nv,):
            raise ValueError("posture and torque_limits must have one entry per joint")
        self._damping = np.zeros(nv)
        for index in plant.GetJointIndices():
            joint = plant.get_joint(index)
            if joint.num_velocities():
                self._damping[joint.velocity_start():joint.velocity_start()
                              + joint.num_velocities()] = joint.default_damping_vector()
        self._period = require_optional_positive("period", period)
        self._observer = require_optional_positive("disturbance_time_constant",
                                                   disturbance_time_constant)
        if self._observer is not None and self._period is None:
            raise ValueError("the disturbance observer needs a sampled loop (a period)")
        self._arm_state = self.DeclareVectorInputPort("arm_state", plant.num_multibody_states())
        self._tool_acceleration = self.DeclareVectorInputPort("tool_acceleration", 1)
        self._surface_target = self.DeclareVectorInputPort("surface_target", 3)
        self._measured_force = self.DeclareVectorInputPort("measured_force", 1)
        if self._period is None:
            # Continuous: the torque a direct-feedthrough function of the inputs.
            self.DeclareVectorOutputPort("actuation", nv, self._calc_continuous_actuation)
            self.DeclareVectorOutputPort("saturation", 1, self._calc_continuous_saturation)
            return
        # The held torque, the number of joints at their limit in it, the disturbance's
        # estimate, the velocity at the last sample and whether there was one.
        self._nv = nv
        self._state = self.DeclareDiscreteState(3 * nv + 2)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)
        self.DeclareInitializationDiscreteUpdateEvent(self._update)
        self.DeclareVectorOutputPort("actuation", nv, self._calc_actuation,
                                     {self.xd_ticket()})
        self.DeclareVectorOutputPort("saturation", 1, self._calc_saturation,
                                     {self.xd_ticket()})

    def task(self):
        return self._task

    def period(self):
        return self._period

    def _terms(self, x):
        """The model's terms at the arm state ``x``: (q, v, M, C v - tau_g + D v, J)."""
        plant, context = self._plant, self._context
        plant.SetPositionsAndVelocities(context, x)
        q, v = x[:plant.num_positions()], x[plant.num_positions():]
        return (q, v, plant.CalcMassMatrix(context), plant.CalcBiasTerm(context)
                - plant.CalcGravityGeneralizedForces(context) + self._damping * v,
                self._task.jacobian(context))

    def torque(self, x, u, surface_target, measured_force, disturbance=None, terms=None):
        """The unsaturated torque at the arm state ``x`` (see the module docstring), less the
        estimated ``disturbance`` (generalized forces) when given; ``terms``: :meth:`_terms`
        at ``x``, when already evaluated."""
        context, task, gains = self._context, self._task, self._gains
        q, v, M, passive, J = terms if terms is not None else self._terms(x)
        X = task.pose(context)
        V = J @ v
        n = task.normal
        p, w, velocity = X.translation(), V[:3], V[3:]
        linear = n * u + task.across @ (
            gains.tangent_stiffness * (np.asarray(surface_target) - p)
            - gains.tangent_damping * velocity)
        angular = (gains.orientation_stiffness * rotation_error(self._R_ref, X.rotation())
                   - gains.orientation_damping * w)
        a_des = np.concatenate([angular, linear])
        M_inv = np.linalg.inv(M)
        Lambda = np.linalg.inv(J @ M_inv @ J.T)
        Jbar = M_inv @ J.T @ Lambda
        a_posture = (gains.posture_stiffness * (self._posture - q)
                     - gains.posture_damping * v)
        null = np.eye(v.size) - J.T @ Jbar.T
        tau = (J.T @ (Lambda @ (a_des - task.bias(context))) + passive
               + measured_force * (J[3:].T @ n) + null @ (M @ a_posture))
        return tau if disturbance is None else tau - disturbance

    def _disturbance(self, terms, measured_force, state):
        """The disturbance observer's estimate after this sample: the generalized force the
        model does not explain over the last period (its mass matrix times the velocity's
        change, Coriolis, gravity, the damping, the torque held and the measured contact),
        filtered to its time constant; ``terms``: :meth:`_terms` at the sample's state."""
        nv = self._nv
        held, estimate, v_before, seen = (state[:nv], state[nv + 1:2 * nv + 1],
                                          state[2 * nv + 1:3 * nv + 1], state[-1])
        _, v, M, passive, J = terms
        if seen < 0.5:
            return estimate
        residual = (M @ ((v - v_before) / self._period) + passive - held
                    + measured_force * (J[3:].T @ self._task.normal))
        gain = self._period / (self._observer + self._period)
        return estimate + gain * (residual - estimate)

    def _saturated(self, context, disturbance=None, terms=None):
        """[the torque saturated at the limits, the number of joints at their limit]."""
        tau = self.torque(self._arm_state.Eval(context), float(self._tool_acceleration.Eval(
            context)[0]), self._surface_target.Eval(context), float(
            self._measured_force.Eval(context)[0]), disturbance, terms)
        held = np.clip(tau, -self._limits, self._limits)
        return np.append(held, float(np.sum(np.abs(tau) > self._limits)))

    def _update(self, context, discrete_state):
        if self._observer is None:
            held = self._saturated(context)
            discrete_state.set_value(np.concatenate([held, np.zeros(2 * self._nv + 1)]))
            return
        state = context.get_discrete_state_vector().value()
        terms = self._terms(self._arm_state.Eval(context))
        force = float(self._measured_force.Eval(context)[0])
        estimate = self._disturbance(terms, force, state)
        held = self._saturated(context, estimate, terms)
        discrete_state.set_value(np.concatenate([held, estimate, terms[1], [1.0]]))

    def _calc_continuous_actuation(self, context, output):
        output.SetFromVector(self._saturated(context)[:-1])

    def _calc_continuous_saturation(self, context, output):
        output.SetAtIndex(0, self._saturated(context)[-1])

    def _calc_actuation(self, context, output):
        output.SetFromVector(context.get_discrete_state_vector().value()[:self._nv])

    def _calc_saturation(self, context, output):
        output.SetAtIndex(0, context.get_discrete_state_vector().value()[self._nv])


class SpatialToolKinematics(LeafSystem):
    """The tool point of an arm, from its state on the controller's plant: ``tool_state`` [z3, z4]
    along n from ``surface_origin``, ``tool_position`` (world), ``task_error`` [the distance
    across n to the target line through ``surface_target`` (m), the orientation's error from
    ``orientation_target`` (rad)] and ``manipulability``.

    .. pydrake_system::

        name: SpatialToolKinematics
        input_ports:
        - arm_state
        - surface_target
        output_ports:
        - tool_state
        - tool_position
        - task_error
        - manipulability
    """

    def __init__(self, plant, task_frame_name, contact_normal, surface_origin,
                 orientation_target):
        super().__init__()
        self._plant = plant
        self._context = plant.CreateDefaultContext()
        self._task = SpatialToolTask(plant, plant.GetFrameByName(task_frame_name),
                                     contact_normal)
        self._origin = np.asarray(surface_origin, dtype=float)
        self._R_ref = RotationMatrix(orientation_target)
        self._arm_state = self.DeclareVectorInputPort("arm_state", plant.num_multibody_states())
        self._target = self.DeclareVectorInputPort("surface_target", 3)
        self.DeclareVectorOutputPort("tool_state", 2, self._calc_state)
        self.DeclareVectorOutputPort("tool_position", 3, self._calc_position)
        self.DeclareVectorOutputPort("task_error", 2, self._calc_error)
        self.DeclareVectorOutputPort("manipulability", 1, self._calc_manipulability)

    def task(self):
        return self._task

    def _update(self, context):
        x = self._arm_state.Eval(context)
        self._plant.SetPositionsAndVelocities(self._context, x)
        return self._context

    def _calc_state(self, context, output):
        output.SetFromVector(self._task.normal_state(self._update(context), self._origin))

    def _calc_position(self, context, output):
        output.SetFromVector(self._task.pose(self._update(context)).translation())

    def _calc_error(self, context, output):
        X = self._task.pose(self._update(context))
        across = self._task.across @ (X.translation() - self._target.Eval(context))
        output.SetFromVector([float(np.linalg.norm(across)), float(np.linalg.norm(
            rotation_error(self._R_ref, X.rotation())))])

    def _calc_manipulability(self, context, output):
        output.SetAtIndex(0, self._task.manipulability(self._update(context)))


class JointFriction(LeafSystem):
    """The joints' Coulomb friction on a simulated arm: tau_f = -mu tanh(v / v_s) (N m, one per
    velocity; ``stiction_velocity`` v_s smooths the sign through zero), for an arm whose
    controller's model has none (its loop's disturbance observer, when on, takes it out).

    .. pydrake_system::

        name: JointFriction
        input_ports:
        - arm_state
        output_ports:
        - friction_torque
    """

    def __init__(self, num_positions, friction, stiction_velocity=0.01):
        super().__init__()
        self._nq = int(num_positions)
        self._mu = np.asarray(friction, dtype=float)
        self._vs = require_positive("stiction_velocity", stiction_velocity)
        self._state = self.DeclareVectorInputPort("arm_state", self._nq + self._mu.size)
        self.DeclareVectorOutputPort("friction_torque", self._mu.size, self._calc)

    def _calc(self, context, output):
        v = self._state.Eval(context)[self._nq:]
        output.SetFromVector(-self._mu * np.tanh(v / self._vs))
