"""The arm's part of the continuous-time loop, evaluated in C++: the tool state along the contact
normal and the contact's generalized force on the arm, as Drake symbolic expressions of the arm
state in ``SymbolicVectorSystem``s (the same values as :class:`active_damping.systems.arm.feedback_linearization.ToolKinematics` and
:class:`active_damping.systems.arm.feedback_linearization.ToolContactSpatialForce`, which run in Python). Importable from
:mod:`active_damping.systems.arm.feedback_linearization` as well.
"""

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable, RevoluteJoint
from pydrake.symbolic import MakeVectorVariable
from pydrake.symbolic import cos as symbolic_cos
from pydrake.symbolic import sin as symbolic_sin
from pydrake.systems.primitives import Demultiplexer, Multiplexer

from active_damping.systems.arm.task import PlanarToolTask, _vector3
from active_damping.systems.parts import PartDiagram, Ports, named
from active_damping.systems.symbolic import symbolic_function

__all__ = ["ToolNormalState", "ToolContactGeneralizedForce", "normal_expressions"]


def normal_expressions(plant, contact_normal, surface_origin, tool_frame_name):
    """The arm state as symbolic variables x = [q, v], and, as expressions of x: z3 = n . (p_WT(q)
    - surface_origin), z4 = n . v_WT(q, v), and the normal Jacobian row g(q) = Jv(q)^T n
    (v_WT = Jv v, so z4 = g . v).

    For a planar chain (every joint on the tool's path about the world y axis: the arm this module
    is for), z3 is a constant plus a cosine and a sine term in each link's absolute angle phi_k
    (phi = the joint angles summed from the base, each with the sign of its axis): the
    coefficients are fitted to the plant's own kinematics and checked on other configurations, and
    z4 and g follow by differentiation. These expressions are several times smaller than the
    plant's symbolic kinematics (``MultibodyPlant<Expression>``), which is used when the check
    fails."""
    task = PlanarToolTask(plant, contact_normal, tool_frame_name)
    origin = _vector3(surface_origin, "surface_origin")
    x = MakeVectorVariable(plant.num_multibody_states(), "x")
    q, v = x[:plant.num_positions()], x[plant.num_positions():]
    planar = planar_chain_expressions(plant, task, origin, q)
    if planar is not None:
        z3, g = planar
    else:
        symbolic = plant.ToSymbolic()
        context = symbolic.CreateDefaultContext()
        symbolic.SetPositionsAndVelocities(context, x)
        frame = symbolic.GetFrameByName(tool_frame_name)
        world = symbolic.world_frame()
        position = frame.CalcPoseInWorld(context).translation()
        Jv = symbolic.CalcJacobianTranslationalVelocity(
            context, JacobianWrtVariable.kV, frame, np.zeros(3), world, world)
        # Sums written out: numpy's matmul on Expression arrays warns about invalid values.
        n = task.normal.tolist()
        z3 = sum(n[i] * (position[i] - origin[i]) for i in range(3))
        g = [sum(n[i] * Jv[i, j] for i in range(3)) for j in range(Jv.shape[1])]
    return x, z3, sum(gj * vj for gj, vj in zip(g, v)), g


def planar_chain_expressions(plant, task, origin, q, samples=24, tolerance=1e-10):
    """(z3, g) as expressions of q for a planar chain, or None when the plant is not one (see
    :func:`normal_expressions`)."""
    # The joints from the base to the tool, each with its position index and axis sign.
    path, body = [], task.tool_frame.body()
    joints = [plant.get_joint(index) for index in plant.GetJointIndices()]
    context = plant.CreateDefaultContext()
    while body.index() != plant.world_body().index():
        joint = next((j for j in joints if j.child_body().index() == body.index()), None)
        if joint is None:
            return None
        if joint.num_positions() == 1:
            if not isinstance(joint, RevoluteJoint):
                return None
            axis = joint.frame_on_parent().CalcRotationMatrixInWorld(context).multiply(
                joint.revolute_axis())
            if abs(abs(axis[1]) - 1.0) > 1e-12:
                return None
            path.append((joint.position_start(), float(np.sign(axis[1]))))
        elif joint.num_positions() != 0:
            return None
        body = joint.parent_body()
    path.reverse()
    # phi = A q: each link's absolute angle.
    A = np.zeros((len(path), plant.num_positions()))
    for k in range(len(path)):
        for index, sign in path[:k + 1]:
            A[k, index] = sign
    # Over whole turns, not the joint limits: the form holds at any angle, the continuous plant
    # does not stop at its limits, and narrow limits would leave the fit ill-conditioned.
    rng = np.random.default_rng(0)
    configurations = rng.uniform(-np.pi, np.pi, size=(2 * samples, plant.num_positions()))
    basis, values = [], []
    for configuration in configurations:
        plant.SetPositions(context, configuration)
        phi = A @ configuration
        basis.append(np.concatenate([[1.0], np.cos(phi), np.sin(phi)]))
        values.append(task.normal @ (task.tool_position(context) - origin))
    basis, values = np.array(basis), np.array(values)
    coefficients = np.linalg.lstsq(basis[:samples], values[:samples], rcond=None)[0]
    # Terms at the level of rounding (a link along the normal has no sine term, say) are dropped.
    coefficients[np.abs(coefficients) < 1e-12] = 0.0
    if np.max(np.abs(basis[samples:] @ coefficients - values[samples:])) > tolerance:
        return None
    m = len(path)
    constant = float(coefficients[0])
    cosine, sine = coefficients[1:m + 1].tolist(), coefficients[m + 1:].tolist()
    phi = [sum(A[k, j] * q[j] for j in range(q.size) if A[k, j]) for k in range(m)]
    cos_phi = [symbolic_cos(angle) for angle in phi]
    sin_phi = [symbolic_sin(angle) for angle in phi]
    def combination(weights, terms):
        return sum(w * term for w, term in zip(weights, terms) if w != 0.0)

    z3 = constant + combination(cosine, cos_phi) + combination(sine, sin_phi)
    # dz3/dphi_k, then g_j = dz3/dq_j = sum_k A[k, j] dz3/dphi_k.
    slope = [combination((s, -c), (cp, sp))
             for c, s, cp, sp in zip(cosine, sine, cos_phi, sin_phi)]
    g = [sum(A[k, j] * slope[k] for k in range(m) if A[k, j]) for j in range(q.size)]
    return z3, [0.0 * q[j] if isinstance(gj, int) else gj for j, gj in enumerate(g)]


class ToolNormalState(PartDiagram):
    """``tool_state`` = [z3, z4] of :class:`active_damping.systems.arm.feedback_linearization.ToolKinematics` and the normal Jacobian row
    ``normal_jacobian`` = g(q) = Jv(q)^T n, evaluated in C++: the kinematics taken once as
    symbolic expressions of the arm state (see :func:`normal_expressions`) and evaluated by
    Drake's ``SymbolicVectorSystem``, so the continuous-time loop (evaluated at every integrator
    stage) runs no Python. z3 = n . (p_WT - surface_origin), z4 = n . v_WT = g . v.
    :meth:`add_to` adds its systems to a builder (given the expressions, if made already).

    .. pydrake_system::

        name: ToolNormalState
        input_ports:
        - arm_state
        output_ports:
        - tool_state
        - normal_jacobian

    Args: as :class:`active_damping.systems.arm.feedback_linearization.ToolKinematics`.
    """

    def __init__(self, plant, contact_normal, surface_origin, tool_frame_name="tool"):
        super().__init__(plant, contact_normal, surface_origin, tool_frame_name)

    @staticmethod
    def add_to(builder, plant, contact_normal, surface_origin, tool_frame_name="tool",
               expressions=None, prefix=""):
        x, z3, normal_velocity, normal_jacobian = expressions or normal_expressions(
            plant, contact_normal, surface_origin, tool_frame_name)
        # One system for all five: the expressions share their terms only within one evaluation.
        kinematics = builder.AddNamedSystem(named(prefix, "normal_kinematics"), symbolic_function(
            x, [z3, normal_velocity] + list(normal_jacobian)))
        split = builder.AddNamedSystem(named(prefix, "split"),
                                       Demultiplexer([2, len(normal_jacobian)]))
        builder.Connect(kinematics.get_output_port(), split.get_input_port())
        return Ports({"arm_state": [kinematics.get_input_port()]},
                     {"tool_state": split.get_output_port(0),
                      "normal_jacobian": split.get_output_port(1)})

    def get_arm_state_input_port(self):
        return self.GetInputPort("arm_state")

    def get_tool_state_output_port(self):
        return self.GetOutputPort("tool_state")

    def get_normal_jacobian_output_port(self):
        return self.GetOutputPort("normal_jacobian")


class ToolContactGeneralizedForce(PartDiagram):
    """The scalar contact force f_c as the generalized force it applies to the arm,
    tau = Jv(q)^T (-n f_c) = -f_c g, with g = Jv^T n the ``normal_jacobian`` of
    :class:`ToolNormalState`: the same force as :class:`active_damping.systems.arm.feedback_linearization.ToolContactSpatialForce`
    (-n f_c at the tool tip), for the MultibodyPlant's ``applied_generalized_force`` input,
    evaluated in C++. :meth:`add_to` adds its systems to a builder.

    .. pydrake_system::

        name: ToolContactGeneralizedForce
        input_ports:
        - normal_jacobian
        - contact_force
        output_ports:
        - generalized_force

    Args:
        num_velocities: the arm's number of generalized velocities (the size of g and tau).
    """

    def __init__(self, num_velocities=3):
        super().__init__(num_velocities)

    @staticmethod
    def add_to(builder, num_velocities=3, prefix=""):
        if int(num_velocities) != num_velocities or num_velocities < 1:
            raise ValueError(f"num_velocities must be a positive integer, got {num_velocities!r}")
        g = MakeVectorVariable(int(num_velocities), "g")
        (contact_force,) = MakeVectorVariable(1, "f_c")
        inputs = builder.AddNamedSystem(named(prefix, "inputs"), Multiplexer([g.size, 1]))
        generalized = []
        for gj in g:
            generalized.append(-contact_force * gj)
        force = builder.AddNamedSystem(named(prefix, "generalized_force"), symbolic_function(
            np.append(g, contact_force), generalized))
        builder.Connect(inputs.get_output_port(), force.get_input_port())
        return Ports({"normal_jacobian": [inputs.get_input_port(0)],
                      "contact_force": [inputs.get_input_port(1)]},
                     {"generalized_force": force.get_output_port()})

    def get_normal_jacobian_input_port(self):
        return self.GetInputPort("normal_jacobian")

    def get_contact_force_input_port(self):
        return self.GetInputPort("contact_force")

    def get_generalized_force_output_port(self):
        return self.GetOutputPort("generalized_force")
