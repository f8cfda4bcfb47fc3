"""The workpiece and the tool as bodies of Drake's MultibodyPlant: the truth that is not the
controller's own equations.

- :func:`add_workpiece_plant`: a continuous (or discrete) MultibodyPlant with its SceneGraph, the
  textured box on a mount: a chain of bodies on prismatic joints along the mount axis, each with
  Drake's ``PrismaticSpring`` and joint damping, gravity acting, the springs' free lengths set so
  that the loaded box rests at its nominal position; optionally the box on a ball joint at the
  centre of its far face with a ``LinearBushingRollPitchYaw`` (it tilts when pressed off centre).
- :meth:`WorkpiecePlant.add_tool_body`: the ideal tool as a body of the same plant, a carriage on
  a prismatic joint along the contact normal, driven by a force, with a tip welded to it through
  the force sensor's joint; the tip carries the collision geometry (a sphere or a flat probe).
- :meth:`WorkpiecePlant.finalize`: finalises the plant and adds the systems that give the
  project's signals from it (``environment_state`` [z1, z2] of the pressed point along the
  normal, the box centre's world position, the chain's state along the mount axis, the tool's
  [z3, z4]) and take its inputs (a scalar contact law's force on the pressed point, the tool's
  drive).
- :class:`ContactMaterial`: Drake's contact properties of the tip and the box.

Where nothing tilts, the maps between the plant's state and the project's signals are linear and
built from Drake's C++ primitives; the others are the LeafSystems of
:mod:`active_damping.systems.plant.multibody_signals`.
"""

from dataclasses import dataclass, field

import numpy as np
from pydrake.geometry import (AddCompliantHydroelasticProperties, AddContactMaterial,
                              AddRigidHydroelasticProperties, Box, Cylinder, GeometryInstance,
                              IllustrationProperties, PerceptionProperties, ProximityProperties,
                              RenderLabel, Rgba, Sphere)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import AddMultibodyPlant, CoulombFriction, MultibodyPlantConfig
from pydrake.multibody.tree import (BallRpyJoint, FixedOffsetFrame, LinearBushingRollPitchYaw,
                                    default_model_instance,
                                    PrismaticJoint, PrismaticSpring, SpatialInertia, WeldJoint)
from pydrake.systems.primitives import AffineSystem, MatrixGain, Multiplexer

from active_damping.systems.parameters import (ParameterError, require_non_negative,
                                               require_positive)
from active_damping.systems.parts import Ports, named
from active_damping.systems.plant.multibody_signals import (BoxKinematics, DrakeContactForce,
                                                            PointForce, WeldForceSensor,
                                                            WorkpieceEnergy)
from active_damping.systems.plant.workpiece import DEFAULT_TEXTURE_PATH, unit_vector

GRAVITY = (0.0, 0.0, -9.81)
_ILLUSTRATION_RGBA = Rgba(0.77, 0.52, 0.28, 1.0)


def _stateless_affine(D, y0):
    """y = D u + y0 as a Drake AffineSystem without state (C++)."""
    D = np.atleast_2d(np.asarray(D, dtype=float))
    rows, columns = D.shape
    return AffineSystem(np.zeros((0, 0)), np.zeros((0, columns)), np.zeros(0),
                        np.zeros((rows, 0)), D, np.asarray(y0, dtype=float).reshape(rows))


CONTACT_MODELS = ("point", "hydroelastic")


@dataclass
class ContactMaterial:
    """Drake's contact properties of the tip and the box: ``model`` ``point`` (compliant point
    contact, Hunt-Crossley; ``point_stiffness`` N/m of the pair) or ``hydroelastic`` (a compliant
    tip of ``hydroelastic_modulus`` Pa, its mesh ``hydroelastic_resolution`` m, on a rigid box),
    the Hunt-Crossley ``dissipation`` (s/m) and Coulomb friction, for both models."""

    model: str = "point"
    point_stiffness: float = 10000.0
    hydroelastic_modulus: float = 1.0e6
    hydroelastic_resolution: float = 0.002
    dissipation: float = 0.0
    static_friction: float = 0.0
    dynamic_friction: float = 0.0

    def validate(self):
        if self.model not in CONTACT_MODELS:
            raise ParameterError("model", f"must be one of {', '.join(CONTACT_MODELS)}, got "
                                 f"{self.model!r}")
        require_positive("point_stiffness", self.point_stiffness)
        require_positive("hydroelastic_modulus", self.hydroelastic_modulus)
        require_positive("hydroelastic_resolution", self.hydroelastic_resolution)
        require_non_negative("dissipation", self.dissipation)
        require_non_negative("static_friction", self.static_friction)
        require_non_negative("dynamic_friction", self.dynamic_friction)
        if self.dynamic_friction > self.static_friction:
            raise ParameterError("dynamic_friction", (
                f"must not exceed static_friction ({self.static_friction:g}), got "
                f"{self.dynamic_friction:g}"))
        return self

    def properties(self, rigid=False):
        props = ProximityProperties()
        # The pair's point stiffness is the series of the two geometries' (k1 k2 / (k1 + k2)):
        # each gets twice the pair's.
        AddContactMaterial(dissipation=self.dissipation, point_stiffness=2.0 * self.point_stiffness,
                           friction=CoulombFriction(self.static_friction, self.dynamic_friction),
                           properties=props)
        if self.model == "hydroelastic":
            if rigid:
                AddRigidHydroelasticProperties(self.hydroelastic_resolution, props)
            else:
                AddCompliantHydroelasticProperties(self.hydroelastic_resolution,
                                                   self.hydroelastic_modulus, props)
        return props


@dataclass
class WorkpiecePlant:
    """The plant being built and what :func:`add_workpiece_plant` put in it. The box's body
    frame is at its centre; ``contact_point_B`` is the pressed point of its face (the tool's
    axis through it), in that frame."""

    plant: object
    scene_graph: object
    box: object
    normal: np.ndarray
    axis: np.ndarray
    nominal_position: np.ndarray
    contact_point_B: np.ndarray
    # The chain's prismatic joints, from the box's to the ground's, and the masses on them.
    joints: list
    masses: np.ndarray
    tilt: object = None
    tilt_stiffness: float = 0.0
    tilt_damping: float = 0.0
    # The mount's PrismaticSprings, one per joint, and the chain's bodies (the box first).
    springs: list = field(default_factory=list)
    bodies: list = field(default_factory=list)
    tool_joint: object = None
    sensor_joint: object = None
    tip: object = None
    tool_mass: float = 0.0
    tip_mass: float = 0.0
    probe_length: float = 0.0
    # The tip's and the box's contact material (with a tip).
    material: object = None
    gravity: np.ndarray = field(default_factory=lambda: np.asarray(GRAVITY))
    box_size: float = 0.4
    ports: Ports = None

    @property
    def rest_contact_point(self):
        """The pressed point's world position with the box at rest."""
        return self.nominal_position + self.contact_point_B

    def add_tool_body(self, material: ContactMaterial, tip="sphere", tip_radius=0.01,
                      tool_mass=10.0, tip_mass=0.05, probe_length=0.05):
        """The ideal tool as a body of the plant: a carriage of ``tool_mass`` (kg) on a
        prismatic joint along the normal through the pressed point (its coordinate is z3: the
        tip's front at the resting face at 0), and the tip (:meth:`add_tip`) on it, its front
        at the carriage's origin."""
        plant, n = self.plant, self.normal
        self.tool_mass = float(tool_mass)
        carriage = plant.AddRigidBody("tool_carriage", SpatialInertia.SolidSphereWithMass(
            self.tool_mass, 0.02))
        # The carriage's frame sits on the tool's axis with the world's orientation.
        rest = RigidTransform(self.rest_contact_point)
        parent = plant.AddFrame(FixedOffsetFrame("tool_axis", plant.world_frame(), rest))
        self.tool_joint = plant.AddJoint(PrismaticJoint(
            "tool_axis", parent, carriage.body_frame(), n))
        plant.AddJointActuator("tool_drive", self.tool_joint)
        self.add_tip(carriage.body_frame(), n, material, tip, tip_radius, tip_mass, probe_length)

    def add_tip(self, tool_frame, direction, material: ContactMaterial, tip="sphere",
                tip_radius=0.01, tip_mass=0.05, probe_length=0.05):
        """The tool's tip, a body of ``tip_mass`` (kg) welded to ``tool_frame`` (a frame of the
        plant) by the force sensor's joint ``probe_length`` (m) behind the tip's front, which is
        at the frame's origin; the tool points along ``direction`` (in the tool frame). The
        tip's collision geometry is a sphere of ``tip_radius`` (m) or a flat probe (a cylinder
        of that radius, its face across the tool's axis); the box's is its cube, both with
        ``material``. The tip's body frame is the sensor's, oriented as ``tool_frame``."""
        plant, d = self.plant, unit_vector(direction, "direction")
        self.tip_mass, self.probe_length = float(tip_mass), float(probe_length)
        # The plant may hold an arm's model instance by now: the tip is the workpiece's.
        self.tip = plant.AddRigidBody("tool_tip", default_model_instance(),
                                      SpatialInertia.SolidSphereWithMass(self.tip_mass, tip_radius))
        self.sensor_joint = plant.AddJoint(WeldJoint(
            "force_sensor", tool_frame, self.tip.body_frame(), RigidTransform(-d * probe_length)))
        # The tip in its frame (the sensor's): its front probe_length ahead along d.
        front = d * probe_length
        R = RotationMatrix.MakeFromOneVector(d, 2)
        if tip == "sphere":
            shape, X = Sphere(tip_radius), RigidTransform(front - d * tip_radius)
        else:
            length = min(probe_length, 4.0 * tip_radius)
            shape = Cylinder(tip_radius, length)
            X = RigidTransform(R, front - d * (0.5 * length))
        plant.RegisterCollisionGeometry(self.tip, X, shape, "tip", material.properties())
        plant.RegisterVisualGeometry(self.tip, X, shape, "tip_visual",
                                     np.array([0.2, 0.2, 0.25, 1.0]))
        stem = Cylinder(0.3 * tip_radius, probe_length)
        plant.RegisterVisualGeometry(self.tip, RigidTransform(R, 0.5 * front), stem,
                                     "tip_stem", np.array([0.6, 0.6, 0.62, 1.0]))
        self.material = material
        # The box's collision geometry: its cube.
        plant.RegisterCollisionGeometry(self.box, RigidTransform(), Box(*[self.box_size] * 3),
                                        "box", material.properties(rigid=True))

    def _add_point_force(self, builder, prefix):
        """The input of a scalar force along +n on the box's pressed point (a contact law's, a
        push): where nothing tilts, the generalised force (a . n) f on each joint of the chain
        (a MatrixGain), else the plant's applied spatial force."""
        plant = self.plant
        if self.tilt is None:
            forces = np.zeros((plant.num_velocities(), 1))
            for joint in self.joints:
                forces[joint.velocity_start(), 0] = float(self.axis @ self.normal)
            applied = builder.AddNamedSystem(named(prefix, "point_force"), MatrixGain(forces))
            builder.Connect(applied.get_output_port(),
                            plant.get_applied_generalized_force_input_port())
        else:
            applied = builder.AddNamedSystem(named(prefix, "point_force"), PointForce(
                self.box, self.contact_point_B, self.normal))
            builder.Connect(applied.get_output_port(),
                            plant.get_applied_spatial_force_input_port())
        return applied.get_input_port()

    def finalize(self, builder, point_force=False, prefix="environment"):
        """Finalises the plant and adds the systems between it and the project's signals;
        returns their :class:`Ports` (also ``self.ports``): outputs ``environment_state``,
        ``state`` (the chain's [x1, v1, x2, v2, ...] along the mount axis), ``box_position``,
        ``energy`` (:class:`WorkpieceEnergy`'s) and, with a tool body, ``tool_state``, ``sensor_force``, ``sensor_wrench`` and
        ``contact_force`` (a tip without the carriage: the sensor's and the contact's alone);
        inputs ``point_force`` (with ``point_force``: a force along +n on the
        pressed point, a contact law's or a push) and, with a tool body, ``tool_acceleration``
        and ``measured_force`` (the drive's feed-forward)."""
        plant = self.plant
        plant.Finalize()
        nq, nv = plant.num_positions(), plant.num_velocities()
        state = plant.get_state_output_port()
        inputs, outputs, systems = {}, {}, {"plant": plant, "scene_graph": self.scene_graph}

        # The chain along the mount axis: x_i = the sum of the relative coordinates from i on.
        n_chain = len(self.joints)
        chain = np.zeros((2 * n_chain, nq + nv))
        for i in range(n_chain):
            for joint in self.joints[i:]:
                chain[2 * i, joint.position_start()] = 1.0
                chain[2 * i + 1, nq + joint.velocity_start()] = 1.0
        add = builder.AddNamedSystem
        gain = add(named(prefix, "chain_state"), MatrixGain(chain))
        builder.Connect(state, gain.get_input_port())
        outputs["state"] = gain.get_output_port()
        projection = float(self.axis @ self.normal)
        if self.tilt is None:
            # z1 = (a . n) x1, the box centre = nominal + a x1.
            z = add(named(prefix, "contact_point_state"), MatrixGain(projection * chain[:2]))
            builder.Connect(state, z.get_input_port())
            outputs["environment_state"] = z.get_output_port()
            centre = add(named(prefix, "box_position"), _stateless_affine(
                np.outer(self.axis, chain[0]), self.nominal_position))
            builder.Connect(state, centre.get_input_port())
            outputs["box_position"] = centre.get_output_port()
        else:
            kinematics = add(named(prefix, "box_kinematics"), BoxKinematics(
                plant, self.box, self.contact_point_B, self.rest_contact_point, self.normal))
            builder.Connect(state, kinematics.get_input_port())
            outputs["environment_state"] = kinematics.GetOutputPort("environment_state")
            outputs["box_position"] = kinematics.GetOutputPort("box_position")
        systems["chain_state"] = gain
        energy = add(named(prefix, "energy"), WorkpieceEnergy(
            plant, self.bodies, self.joints, self.springs, self.box, self.normal,
            tilt=self.tilt, tilt_stiffness=self.tilt_stiffness, tilt_damping=self.tilt_damping,
            gravity=self.gravity, contact=self.sensor_joint is not None))
        builder.Connect(state, energy.GetInputPort("plant_state"))
        if self.sensor_joint is not None:
            builder.Connect(plant.get_contact_results_output_port(),
                            energy.GetInputPort("contact_results"))
        outputs["energy"] = energy.get_output_port()
        systems["energy"] = energy

        if point_force:
            inputs["point_force"] = [self._add_point_force(builder, prefix)]
        if self.sensor_joint is not None:
            sensor = add(named(prefix, "force_sensor_joint"), WeldForceSensor(
                self.sensor_joint.index(), self.tip.index(), self.normal, self.tip_mass,
                self.gravity))
            builder.Connect(plant.get_reaction_forces_output_port(),
                            sensor.GetInputPort("reaction_forces"))
            builder.Connect(plant.get_body_poses_output_port(), sensor.GetInputPort("body_poses"))
            builder.Connect(plant.get_body_spatial_accelerations_output_port(),
                            sensor.GetInputPort("body_spatial_accelerations"))
            outputs["sensor_force"] = sensor.GetOutputPort("force")
            outputs["sensor_wrench"] = sensor.GetOutputPort("wrench")
            contact = add(named(prefix, "contact_force"), DrakeContactForce(
                plant, [self.box], self.normal))
            builder.Connect(plant.get_contact_results_output_port(), contact.get_input_port())
            outputs["contact_force"] = contact.get_output_port()
            systems.update(sensor=sensor, contact=contact)
        if self.tool_joint is None:
            self.ports = Ports(inputs, outputs, systems)
            return self.ports

        joint = self.tool_joint
        pick = np.zeros((2, nq + nv))
        pick[0, joint.position_start()] = pick[1, nq + joint.velocity_start()] = 1.0
        tool = add(named(prefix, "tool_state"), MatrixGain(pick))
        builder.Connect(state, tool.get_input_port())
        outputs["tool_state"] = tool.get_output_port()
        tip = add(named(prefix, "tool_position"), _stateless_affine(
            np.outer(self.normal, pick[0]), self.rest_contact_point))
        builder.Connect(state, tip.get_input_port())
        outputs["tool_position"] = tip.get_output_port()
        # The drive: (M + m_tip) (u - g . n) + the measured force, fed forward (the tool's inner
        # loop carries its weight and what it presses with).
        mass = self.tool_mass + self.tip_mass
        drive = add(named(prefix, "tool_drive"), _stateless_affine(
            [[mass, 1.0]], [-mass * float(self.gravity @ self.normal)]))
        drive_inputs = add(named(prefix, "tool_drive_inputs"), Multiplexer(2))
        builder.Connect(drive_inputs.get_output_port(), drive.get_input_port())
        builder.Connect(drive.get_output_port(), plant.get_actuation_input_port())
        inputs["tool_acceleration"] = [drive_inputs.get_input_port(0)]
        inputs["measured_force"] = [drive_inputs.get_input_port(1)]
        systems.update(tool_state=tool)
        self.ports = Ports(inputs, outputs, systems)
        return self.ports

    def set_chain_state(self, root_context, chain_state):
        """Puts the chain at [x1, v1, x2, v2, ...] (along the mount axis, from rest), the box
        untilted."""
        context = self.plant.GetMyMutableContextFromRoot(root_context)
        x = np.asarray(chain_state, dtype=float)[0::2]
        v = np.asarray(chain_state, dtype=float)[1::2]
        below_x, below_v = np.append(x[1:], 0.0), np.append(v[1:], 0.0)
        for i, joint in enumerate(self.joints):
            joint.set_translation(context, float(x[i] - below_x[i]))
            joint.set_translation_rate(context, float(v[i] - below_v[i]))

    def set_tool_state(self, root_context, z3, z4):
        context = self.plant.GetMyMutableContextFromRoot(root_context)
        self.tool_joint.set_translation(context, float(z3))
        self.tool_joint.set_translation_rate(context, float(z4))


def add_workpiece_plant(builder, masses, stiffnesses, dampings, nominal_position, box_size,
                        contact_normal, mount_axis=None, gravity=GRAVITY, tilt_stiffness=None,
                        tilt_damping=0.0, contact_offset=(0.0, 0.0, 0.0), time_step=0.0,
                        discrete_contact_approximation="", contact_model="point",
                        scene_graph=None,
                        texture_path=None, prefix="environment") -> WorkpiecePlant:
    """Adds a MultibodyPlant (with a SceneGraph) holding the workpiece on its mount to
    ``builder``; returns the :class:`WorkpiecePlant`, not yet finalised (add the tool's body,
    then :meth:`WorkpiecePlant.finalize`).

    Mass i of the chain (``masses[0]`` the box, a cube of ``box_size`` m) hangs on mass i + 1
    (the last on the ground) by a prismatic joint along ``mount_axis`` (default: the contact
    normal) with a ``PrismaticSpring`` of ``stiffnesses[i]`` and the joint's damping
    ``dampings[i]``, as the lumped chain of :mod:`active_damping.systems.plant.environment`.
    The springs' free lengths put every mass at its rest under ``gravity`` (m/s^2, world) with the
    box centre at ``nominal_position``. With ``tilt_stiffness`` (N m/rad), the box sits on a ball
    joint at the centre of its face opposite the pressed one, held by a
    ``LinearBushingRollPitchYaw`` of that stiffness and ``tilt_damping`` (N m s/rad). The tool
    presses at the face's centre moved by ``contact_offset`` (m, world, across the normal)."""
    normal = unit_vector(contact_normal, "contact_normal")
    axis = normal if mount_axis is None else unit_vector(mount_axis, "mount_axis")
    if float(axis @ normal) < 0.2:
        raise ValueError(f"mount_axis must point along the contact normal within 78 deg, got "
                         f"{np.degrees(np.arccos(np.clip(axis @ normal, -1, 1))):.0f} deg")
    nominal = np.asarray(nominal_position, dtype=float)
    gravity = np.asarray(gravity, dtype=float)
    offset = np.asarray(contact_offset, dtype=float)
    offset = offset - normal * float(offset @ normal)
    config = MultibodyPlantConfig(
        time_step=float(time_step), contact_model=contact_model,
        discrete_contact_approximation=discrete_contact_approximation or "sap")
    plant, scene_graph = AddMultibodyPlant(config, builder)
    plant.set_name(named(prefix, "plant"))
    scene_graph.set_name("scene_graph")
    plant.mutable_gravity_field().set_gravity_vector(gravity)

    masses = np.asarray(masses, dtype=float)
    half = 0.5 * float(box_size)
    size = float(box_size)
    box = plant.AddRigidBody("box", SpatialInertia.SolidBoxWithMass(float(masses[0]), size,
                                                                    size, size))
    _register_box_visual(plant, box, float(box_size), texture_path)
    bodies = [box]
    tilt_mount = None
    if tilt_stiffness is not None:
        # The box tilts about the centre of its far face, on a massless mount.
        tilt_mount = plant.AddRigidBody("box_mount", SpatialInertia.Zero())
        bodies = [tilt_mount]
    for i in range(1, masses.size):
        bodies.append(plant.AddRigidBody(f"mass_{i + 1}", SpatialInertia.SolidSphereWithMass(
            float(masses[i]), 0.02)))
    # Every body's frame at the box centre at rest; joints from the ground up to the box.
    R = RotationMatrix()
    joints = [None] * masses.size
    g_axis = float(gravity @ axis)
    springs = []
    for i in reversed(range(masses.size)):
        parent = (plant.AddFrame(FixedOffsetFrame("mount_base", plant.world_frame(),
                                              RigidTransform(R, nominal)))
                  if i == masses.size - 1 else bodies[i + 1].body_frame())
        joints[i] = plant.AddJoint(PrismaticJoint(
            f"mount_{i + 1}", parent, bodies[i].body_frame(), axis,
            damping=float(dampings[i])))
        # At rest spring i carries the weight of masses 1..i along the axis.
        load = float(np.sum(masses[:i + 1])) * g_axis
        springs.append(plant.AddForceElement(PrismaticSpring(
            joints[i], -load / float(stiffnesses[i]), float(stiffnesses[i]))))
    tilt = None
    if tilt_mount is not None:
        pivot = normal * half
        X_pivot = RigidTransform(pivot)
        on_mount = plant.AddFrame(FixedOffsetFrame("tilt_pivot_mount", tilt_mount.body_frame(),
                                               X_pivot))
        on_box = plant.AddFrame(FixedOffsetFrame("tilt_pivot_box", box.body_frame(), X_pivot))
        tilt = plant.AddJoint(BallRpyJoint("tilt", on_mount, on_box))
        plant.AddForceElement(LinearBushingRollPitchYaw(
            on_mount, on_box, [float(tilt_stiffness)] * 3, [float(tilt_damping)] * 3,
            [0.0] * 3, [0.0] * 3))
    return WorkpiecePlant(plant, scene_graph, box, normal, axis, nominal,
                          -normal * half + offset, joints, masses, tilt=tilt,
                          tilt_stiffness=float(tilt_stiffness or 0.0),
                          tilt_damping=float(tilt_damping), springs=springs[::-1],
                          bodies=([box] if tilt_mount is not None else []) + bodies,
                          gravity=gravity, box_size=float(box_size))


def _register_box_visual(plant, box, size, texture_path):
    instance = GeometryInstance(RigidTransform(), Box(size, size, size), "box_visual")
    illustration = IllustrationProperties()
    illustration.AddProperty("phong", "diffuse", _ILLUSTRATION_RGBA)
    instance.set_illustration_properties(illustration)
    perception = PerceptionProperties()
    perception.AddProperty("phong", "diffuse", Rgba(1.0, 1.0, 1.0, 1.0))
    perception.AddProperty("phong", "diffuse_map", str(texture_path or DEFAULT_TEXTURE_PATH))
    perception.AddProperty("label", "id", RenderLabel(1))
    instance.set_perception_properties(perception)
    plant.RegisterVisualGeometry(box, instance)
