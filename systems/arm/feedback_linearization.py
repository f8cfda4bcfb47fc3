"""The three-link arm: tool kinematics along the contact normal, task-space feedback linearisation
(computed torque with force feed-forward) and the contact force applied to the tool tip.

The arm moves in the world x-z plane (all joints about the world y axis). Its task space has three
coordinates, all taken at the origin of the tool frame T (the tool tip):

- along the contact normal n:        z = n . p_WT                (the direction z3 is measured in)
- along the in-plane tangent t:      x = t . p_WT,  t = n x y_W  (unit, in the x-z plane, orthogonal to n)
- the tool pitch:                    theta, with R_WT = Ry(theta)  (rotation about world +y)

For n = [0, 0, -1] the tangent is t = [1, 0, 0].

The maths lives in :class:`active_damping.systems.arm.task.PlanarToolTask`, which evaluates positions, Jacobians
and bias accelerations with the MultibodyPlant's own functions; the LeafSystems are thin adapters
around it. :class:`TaskSpaceGains` holds the inner loop's gains and their defaults. The same tool
state and contact force, evaluated in C++ for the continuous-time loop, are in
:mod:`active_damping.systems.arm.loop` (``ToolNormalState``, ``ToolContactGeneralizedForce``, importable here).
"""

from dataclasses import dataclass

import numpy as np

from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.systems.framework import LeafSystem

from active_damping.systems.arm.loop import ToolContactGeneralizedForce, ToolNormalState
from active_damping.systems.arm.task import PlanarToolTask, TaskKinematics, _vector3, wrap_angle
from active_damping.systems.parameters import require_non_negative, require_optional_positive

__all__ = ["PlanarToolTask", "TaskKinematics", "TaskSpaceGains", "ToolKinematics",
           "TaskSpaceFeedbackLinearization", "ToolContactSpatialForce", "ToolNormalState",
           "ToolContactGeneralizedForce", "wrap_angle"]


@dataclass
class TaskSpaceGains:
    """The PD gains of the task directions the inner loop holds: the in-plane tangent
    (1/s^2, 1/s) and the tool pitch (1/s^2, 1/s)."""

    tangent_stiffness: float = 400.0
    tangent_damping: float = 40.0
    orientation_stiffness: float = 400.0
    orientation_damping: float = 40.0

    def validate(self):
        for name in ("tangent_stiffness", "tangent_damping", "orientation_stiffness",
                     "orientation_damping"):
            require_non_negative(name, getattr(self, name))
        return self


class ToolKinematics(LeafSystem):
    """The arm's tool tip, seen along the contact normal and in the world.

    ``tool_state`` = [z3, z4] with z3 = n . (p_WT - surface_origin), z4 = n . v_WT (z3 = 0 on the
    resting contact surface, positive into the environment). ``tool_position`` and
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
        # The outputs depend on the arm state alone (not on time): a value computed after a step
        # serves the next step's first evaluation.
        arm_state_only = {self.input_port_ticket(self._arm_state.get_index())}
        self._tool_state = self.DeclareVectorOutputPort(
            "tool_state", 2, self._calc_tool_state, prerequisites_of_calc=arm_state_only)
        self._tool_position = self.DeclareVectorOutputPort(
            "tool_position", 3, self._calc_tool_position, prerequisites_of_calc=arm_state_only)
        self._tool_velocity = self.DeclareVectorOutputPort(
            "tool_velocity", 3, self._calc_tool_velocity, prerequisites_of_calc=arm_state_only)
        self._tool_pitch = self.DeclareVectorOutputPort(
            "tool_pitch", 1, self._calc_tool_pitch, prerequisites_of_calc=arm_state_only)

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

    def __init__(self, plant, contact_normal, tool_frame_name="tool",
                 tangent_stiffness=TaskSpaceGains.tangent_stiffness,
                 tangent_damping=TaskSpaceGains.tangent_damping,
                 orientation_stiffness=TaskSpaceGains.orientation_stiffness,
                 orientation_damping=TaskSpaceGains.orientation_damping,
                 orientation_target=0.0, period=None):
        super().__init__()
        self._task = PlanarToolTask(plant, contact_normal, tool_frame_name)
        self._tangent_x, self._tangent_z = float(self._task.tangent[0]), float(self._task.tangent[2])
        gains = TaskSpaceGains(tangent_stiffness, tangent_damping, orientation_stiffness,
                               orientation_damping).validate()
        self._kp_t = float(gains.tangent_stiffness)
        self._kd_t = float(gains.tangent_damping)
        self._kp_r = float(gains.orientation_stiffness)
        self._kd_r = float(gains.orientation_damping)
        self._default_orientation_target = float(orientation_target)
        if not np.isfinite(self._default_orientation_target):
            raise ValueError(f"orientation_target must be finite, got {orientation_target!r}")
        self._period = require_optional_positive("period", period)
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
        return np.array(self._task_acceleration(
            kinematics.task_position.tolist(), kinematics.task_velocity.tolist(), float(u),
            np.asarray(surface_target, dtype=float).tolist(), float(orientation_target)))

    def _task_acceleration(self, x, xdot, u, surface_target, theta_ref):
        # The PD laws of the class docstring, in plain floats (t has no y component).
        target_x, _, target_z = surface_target
        tangent_target = self._tangent_x * target_x + self._tangent_z * target_z
        return (u, self._kp_t * (tangent_target - x[1]) - self._kd_t * xdot[1],
                self._kp_r * wrap_angle(theta_ref - x[2]) - self._kd_r * xdot[2])

    def _torque(self, context):
        # desired_task_acceleration and PlanarToolTask.computed_torque, in plain floats.
        task = self._task
        task.plant.SetPositionsAndVelocities(self._plant_context, self._arm_state.Eval(context))
        if self._orientation_target.HasValue(context):
            theta_ref = float(self._orientation_target.Eval(context)[0])
        else:
            theta_ref = self._default_orientation_target
        x, xdot, rows = task.task_terms(self._plant_context)
        a_des = self._task_acceleration(x, xdot, float(self._tool_acceleration.Eval(context)[0]),
                                        self._surface_target.Eval(context).tolist(), theta_ref)
        # F = -n f_c, so -Jv^T F = f_c Jv^T n = f_c times the normal row of J_task.
        measured_force = float(self._measured_force.Eval(context)[0])
        return task.torque_from_task_rows(self._plant_context, a_des, rows,
                                          [measured_force * r for r in rows[0]])

    def _calc_actuation(self, context, output):
        output.SetFromVector(self._torque(context))

    def _update_torque(self, context, discrete_state):
        discrete_state.set_value(self._torque(context))


class ToolContactSpatialForce(LeafSystem):
    """The scalar contact force f_c as the spatial force the environment applies to the tool:
    -n f_c at the origin of the tool frame (f_c pushes the tool along -n), for the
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
