"""The LeafSystems between the multibody plant of :mod:`active_damping.systems.plant.multibody`
and the project's signals, where they are not linear maps (those are Drake's C++ primitives):

- :class:`BoxKinematics`: the pressed point's [z1, z2] along the normal and the box centre, for a
  box that tilts;
- :class:`PointForce`: a scalar force along the normal on the box's pressed point, as the plant's
  applied spatial force (a box that tilts);
- :class:`WeldForceSensor`: the force sensor as a real one is, the reaction wrench of the weld
  between the tool's carriage and its tip (the plant's reaction-forces port);
- :class:`DrakeContactForce`: the normal force of Drake's contact on the box, from the plant's
  contact results (what the log and the run monitor call ``contact_force``).
"""

from functools import partial

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ContactResults, ExternallyAppliedSpatialForce
from pydrake.systems.framework import LeafSystem


class BoxKinematics(LeafSystem):
    """The pressed point's [z1, z2] along the normal (from its rest position) and the box
    centre's world position, from the plant's state (for a box that tilts).

    .. pydrake_system::

        name: BoxKinematics
        input_ports:
        - plant_state
        output_ports:
        - environment_state
        - box_position
    """

    def __init__(self, plant, box, point_B, rest_point_W, normal):
        super().__init__()
        self._plant, self._box = plant, box
        self._context = plant.CreateDefaultContext()
        self._point = np.asarray(point_B, dtype=float).reshape(3, 1)
        self._rest = np.asarray(rest_point_W, dtype=float)
        self._normal = np.asarray(normal, dtype=float)
        size = plant.num_positions() + plant.num_velocities()
        self._state = self.DeclareVectorInputPort("plant_state", size)
        self.DeclareVectorOutputPort("environment_state", 2, self._calc_state)
        self.DeclareVectorOutputPort("box_position", 3, self._calc_position)

    def _update(self, context):
        self._plant.SetPositionsAndVelocities(self._context, self._state.Eval(context))

    def _calc_state(self, context, output):
        self._update(context)
        plant, frame = self._plant, self._box.body_frame()
        X = plant.CalcRelativeTransform(self._context, plant.world_frame(), frame)
        point = X.multiply(self._point[:, 0])
        velocity = self._box.EvalSpatialVelocityInWorld(self._context)
        v_point = velocity.translational() + np.cross(velocity.rotational(),
                                                      point - X.translation())
        output.SetFromVector([float((point - self._rest) @ self._normal),
                              float(v_point @ self._normal)])

    def _calc_position(self, context, output):
        self._update(context)
        output.SetFromVector(self._box.EvalPoseInWorld(self._context).translation())


class PointForce(LeafSystem):
    """A scalar contact force f along +n on the box's pressed point, as the plant's
    ``applied_spatial_force`` (for a box that tilts).

    .. pydrake_system::

        name: PointForce
        input_ports:
        - contact_force
        output_ports:
        - spatial_force
    """

    def __init__(self, box, point_B, normal):
        super().__init__()
        self._box = box
        self._point = np.asarray(point_B, dtype=float)
        self._normal = np.asarray(normal, dtype=float)
        self._force = self.DeclareVectorInputPort("contact_force", 1)
        self.DeclareAbstractOutputPort(
            "spatial_force", partial(AbstractValue.Make, [ExternallyAppliedSpatialForce()]),
            self._calc)

    def _calc(self, context, output):
        applied = ExternallyAppliedSpatialForce()
        applied.body_index = self._box.index()
        applied.p_BoBq_B = self._point
        applied.F_Bq_W = SpatialForce(np.zeros(3), self._normal * float(
            self._force.Eval(context)[0]))
        output.set_value([applied])


class WeldForceSensor(LeafSystem):
    """The force sensor between the tool's carriage and its tip: the reaction wrench of their
    weld joint (the plant's ``reaction_forces``), the force on the tip at the sensor's frame
    expressed in it (its axes the world's), ``wrench`` = [torque, force]. ``force`` (N) is what
    the tip presses along n with: the reaction's component along n with the tip's own load
    (its weight and its inertia along n, from the tool joint's acceleration) taken out, as a
    robot's controller compensates a sensor for its tool's load.

    .. pydrake_system::

        name: WeldForceSensor
        input_ports:
        - reaction_forces
        - generalized_acceleration
        output_ports:
        - force
        - wrench
    """

    def __init__(self, joint_index, normal, tip_mass, gravity, num_velocities, velocity_index):
        super().__init__()
        self._index = int(joint_index)
        self._normal = np.asarray(normal, dtype=float)
        self._tip_mass = float(tip_mass)
        self._weight = self._tip_mass * float(np.asarray(gravity) @ self._normal)
        self._velocity = int(velocity_index)
        self._reactions = self.DeclareAbstractInputPort(
            "reaction_forces", AbstractValue.Make([SpatialForce()]))
        self._acceleration = self.DeclareVectorInputPort("generalized_acceleration",
                                                         num_velocities)
        self.DeclareVectorOutputPort("force", 1, self._calc_force)
        self.DeclareVectorOutputPort("wrench", 6, self._calc_wrench)

    def _reaction(self, context):
        return self._reactions.Eval(context)[self._index]

    def _calc_force(self, context, output):
        force = self._reaction(context).translational()
        acceleration = float(self._acceleration.Eval(context)[self._velocity])
        output.SetAtIndex(0, float(force @ self._normal) + self._weight
                          - self._tip_mass * acceleration)

    def _calc_wrench(self, context, output):
        output.SetFromVector(self._reaction(context).get_coeffs())


class DrakeContactForce(LeafSystem):
    """The normal force of Drake's contact on the workpiece (N, along +n), summed over the point
    pairs and the hydroelastic patches of the plant's contact results.

    .. pydrake_system::

        name: DrakeContactForce
        input_ports:
        - contact_results
        output_ports:
        - contact_force
    """

    def __init__(self, plant, bodies, normal):
        super().__init__()
        self._bodies = {int(body.index()) for body in bodies}
        self._geometries = {geometry for body in bodies
                            for geometry in plant.GetCollisionGeometriesForBody(body)}
        self._normal = np.asarray(normal, dtype=float)
        self._results = self.DeclareAbstractInputPort(
            "contact_results", AbstractValue.Make(ContactResults()))
        self.DeclareVectorOutputPort("contact_force", 1, self._calc)

    def _calc(self, context, output):
        results = self._results.Eval(context)
        total = 0.0
        for i in range(results.num_point_pair_contacts()):
            info = results.point_pair_contact_info(i)
            # contact_force(): the force on body B, in the world.
            force = float(info.contact_force() @ self._normal)
            if int(info.bodyB_index()) in self._bodies:
                total += force
            elif int(info.bodyA_index()) in self._bodies:
                total -= force
        for i in range(results.num_hydroelastic_contacts()):
            info = results.hydroelastic_contact_info(i)
            # F_Ac_W: the force on the body of the surface's geometry M, in the world.
            force = float(info.F_Ac_W().translational() @ self._normal)
            total += force if info.contact_surface().id_M() in self._geometries else -force
        output.SetAtIndex(0, total)
