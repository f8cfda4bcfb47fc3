"""The LeafSystems between the multibody plant of :mod:`active_damping.systems.plant.multibody`
and the project's signals, where they are not linear maps (those are Drake's C++ primitives):

- :class:`BoxKinematics`: the pressed point's [z1, z2] along the normal and the box centre, for a
  box that tilts;
- :class:`PointForce`: a scalar force along the normal on the box's pressed point, as the plant's
  applied spatial force (a box that tilts);
- :class:`WeldForceSensor`: the force sensor as a real one is, the reaction wrench of the weld
  between the tool (the carriage, or the arm's last link) and its tip (the plant's
  reaction-forces port);
- :class:`DrakeContactForce`: the normal force of Drake's contact on the box, from the plant's
  contact results (what the log and the run monitor call ``contact_force``);
- :class:`WorkpieceEnergy`: the workpiece's energy from the plant's bodies and force elements, and
  the power of its joint damping, of the contact's normal force and of its friction, each apart
  (the run monitor's energy account).
"""

from functools import partial

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.math import SpatialAcceleration, SpatialForce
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
    """The force sensor between the tool and its tip: the reaction wrench of their weld joint
    (the plant's ``reaction_forces``), the force on the tip at the sensor's frame (the tip's body
    frame) expressed in it, ``wrench`` = [torque, force]. ``force`` (N) is what the tip presses
    along the world's n with: the reaction turned into the world (the tip's pose), along n, with
    the tip's own load (its weight and its inertia, from its body's acceleration) taken out, as a
    robot's controller compensates a sensor for its tool's load. The tip's body origin is its
    centre of mass.

    .. pydrake_system::

        name: WeldForceSensor
        input_ports:
        - reaction_forces
        - body_poses
        - body_spatial_accelerations
        output_ports:
        - force
        - wrench
    """

    def __init__(self, joint_index, tip_index, normal, tip_mass, gravity):
        super().__init__()
        self._index, self._tip = int(joint_index), int(tip_index)
        self._normal = np.asarray(normal, dtype=float)
        self._tip_mass = float(tip_mass)
        self._weight = self._tip_mass * float(np.asarray(gravity) @ self._normal)
        self._reactions = self.DeclareAbstractInputPort(
            "reaction_forces", AbstractValue.Make([SpatialForce()]))
        self._poses = self.DeclareAbstractInputPort(
            "body_poses", AbstractValue.Make([RigidTransform()]))
        self._accelerations = self.DeclareAbstractInputPort(
            "body_spatial_accelerations", AbstractValue.Make([SpatialAcceleration()]))
        self.DeclareVectorOutputPort("force", 1, self._calc_force)
        self.DeclareVectorOutputPort("wrench", 6, self._calc_wrench)

    def _reaction(self, context):
        return self._reactions.Eval(context)[self._index]

    def _calc_force(self, context, output):
        R = self._poses.Eval(context)[self._tip].rotation()
        force = R.multiply(self._reaction(context).translational())
        acceleration = self._accelerations.Eval(context)[self._tip].translational()
        output.SetAtIndex(0, float(force @ self._normal) + self._weight
                          - self._tip_mass * float(acceleration @ self._normal))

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


class WorkpieceEnergy(LeafSystem):
    """The workpiece's mechanical energy about its rest and the powers that change it, from the
    multibody plant's state and contact results: ``energy`` = [E, damping power, contact power,
    friction power] (J, W).

    E is the kinetic energy of the workpiece's bodies (each body's spatial inertia and velocity),
    the potential of gravity on them, of the mount's ``PrismaticSpring``s and of the tilting
    mount's bushing (0.5 k theta^2 on its roll-pitch-yaw angles: Drake does not give a
    ``LinearBushingRollPitchYaw``'s energy), less its value at rest (the chain at its rest, the
    box untilted), so that E is the oscillation's energy as for the lumped chain. The damping
    power is what the mount's joint damping and the bushing's damping take out (>= 0). The contact
    power is that of Drake's contact forces on the box at their points (the point pairs' and the
    hydroelastic patches' centroids), split along the box's pressed face normal (``contact
    power``, the tool's normal push) and the rest (``friction power``, the tangential force and a
    patch's moment). Without Drake's contact (``contact`` False: no ``contact_results`` port) the
    last two are 0 (a scalar law's work is the law's force times the pressed point's velocity).

    .. pydrake_system::

        name: WorkpieceEnergy
        input_ports:
        - plant_state
        - contact_results
        output_ports:
        - energy
    """

    def __init__(self, plant, bodies, joints, springs, box, face_normal_B, tilt=None,
                 tilt_stiffness=0.0, tilt_damping=0.0, gravity=(0.0, 0.0, -9.81), contact=True):
        super().__init__()
        self._plant = plant
        self._context = plant.CreateDefaultContext()
        self._bodies = [body for body in bodies if body.default_mass() > 0.0]
        self._inertias = [body.default_spatial_inertia().CopyToFullMatrix6()
                          for body in self._bodies]
        self._masses = [body.default_mass() for body in self._bodies]
        self._coms = [body.default_spatial_inertia().get_com() for body in self._bodies]
        self._joints = [(joint, float(joint.default_damping())) for joint in joints]
        self._springs = [(spring.joint(), float(spring.nominal_position()),
                          float(spring.stiffness())) for spring in springs]
        self._box = box
        self._box_indices = {int(box.index())}
        self._box_geometries = set(plant.GetCollisionGeometriesForBody(box))
        self._face_normal = np.asarray(face_normal_B, dtype=float)
        self._tilt = tilt
        self._tilt_stiffness, self._tilt_damping = float(tilt_stiffness), float(tilt_damping)
        self._gravity = np.asarray(gravity, dtype=float)
        size = plant.num_positions() + plant.num_velocities()
        self._state = self.DeclareVectorInputPort("plant_state", size)
        self._results = self.DeclareAbstractInputPort(
            "contact_results", AbstractValue.Make(ContactResults())) if contact else None
        self.DeclareVectorOutputPort("energy", 4, self._calc)
        # The potential at rest (every mount joint at 0, the box untilted).
        plant.SetPositionsAndVelocities(self._context, np.zeros(size))
        self._rest = 0.0
        self._rest = self._potential()

    def _potential(self):
        context = self._context
        energy = 0.0
        for body, mass, com in zip(self._bodies, self._masses, self._coms):
            energy -= mass * float(self._gravity @ body.EvalPoseInWorld(context).multiply(com))
        for joint, free, stiffness in self._springs:
            energy += 0.5 * stiffness * (joint.get_translation(context) - free) ** 2
        if self._tilt is not None:
            angles = self._tilt.get_angles(context)
            energy += 0.5 * self._tilt_stiffness * float(angles @ angles)
        return energy - self._rest

    def _kinetic(self):
        context = self._context
        energy = 0.0
        for body, inertia in zip(self._bodies, self._inertias):
            R = body.EvalPoseInWorld(context).rotation().matrix()
            velocity = body.EvalSpatialVelocityInWorld(context)
            V = np.concatenate([R.T @ velocity.rotational(), R.T @ velocity.translational()])
            energy += 0.5 * float(V @ inertia @ V)
        return energy

    def _damping(self):
        context = self._context
        power = sum(d * joint.get_translation_rate(context) ** 2 for joint, d in self._joints)
        if self._tilt is not None and self._tilt_damping > 0.0:
            rates = RollPitchYaw(self._tilt.get_angles(context)).CalcRpyDtFromAngularVelocityInParent(
                self._tilt.get_angular_velocity(context))
            power += self._tilt_damping * float(rates @ rates)
        return power

    def _contact(self, context):
        """(normal power, friction power) of the contact forces on the box."""
        if self._results is None:
            return 0.0, 0.0
        results = self._results.Eval(context)
        if results.num_point_pair_contacts() == 0 and results.num_hydroelastic_contacts() == 0:
            return 0.0, 0.0
        X = self._box.EvalPoseInWorld(self._context)
        V = self._box.EvalSpatialVelocityInWorld(self._context)
        normal = X.rotation().multiply(self._face_normal)
        origin, w, v = X.translation(), V.rotational(), V.translational()
        normal_power = friction_power = 0.0

        def add(force, torque, point):
            nonlocal normal_power, friction_power
            velocity = v + np.cross(w, point - origin)
            along = float(force @ normal)
            normal_power += along * float(velocity @ normal)
            friction_power += float((force - along * normal) @ velocity) + float(torque @ w)

        for i in range(results.num_point_pair_contacts()):
            info = results.point_pair_contact_info(i)
            # contact_force(): the force on body B, in the world.
            sign = 1.0 if int(info.bodyB_index()) in self._box_indices else -1.0
            add(sign * info.contact_force(), np.zeros(3), info.contact_point())
        for i in range(results.num_hydroelastic_contacts()):
            info = results.hydroelastic_contact_info(i)
            # F_Ac_W: on the body of the surface's geometry M, at the surface's centroid.
            sign = 1.0 if info.contact_surface().id_M() in self._box_geometries else -1.0
            F = info.F_Ac_W()
            add(sign * F.translational(), sign * F.rotational(), info.contact_surface().centroid())
        return normal_power, friction_power

    def _calc(self, context, output):
        self._plant.SetPositionsAndVelocities(self._context, self._state.Eval(context))
        normal_power, friction_power = self._contact(context)
        output.SetFromVector([self._kinetic() + self._potential(), self._damping(),
                              normal_power, friction_power])
