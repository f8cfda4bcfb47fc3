"""Builder for a spatial arm (a Panda, a UR5, any URDF or SDF arm): the simulated arm in a
continuous MultibodyPlant of its own, the controller's model of it in another (the two differ by
``inertia_errors``), the operational-space loop between them, the tool's kinematics and the
contact law's force at the probe's tip; or, with Drake's contact, the arm's links in the
workpiece's plant (:func:`add_spatial_arm_to_workpiece`, :func:`connect_spatial_arm`).

The planar three-link arm keeps its own loop (:mod:`active_damping.diagrams.scenario.arm`); an
arm whose ``tool_orientation`` is set is a spatial one.
"""

import logging
from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import SpatialInertia
from pydrake.solvers import Solve
from pydrake.systems.primitives import Adder, MatrixGain, PassThrough

from active_damping.systems.arm.feedback_linearization import ToolContactSpatialForce
from active_damping.systems.arm.model import TASK_FRAME, ModelError, add_arm_model
from active_damping.systems.arm.operational_space import (JointFriction,
                                                          OperationalSpaceController,
                                                          OperationalSpaceGains,
                                                          SpatialToolKinematics)
from active_damping.systems.arm.task import OutOfReach
from active_damping.systems.parameters import ParameterError

LOGGER = logging.getLogger("active_damping")


def _parameter_error(error: ModelError):
    return ParameterError(error.field, error.message)


def _load(plant, config, auto_rename=False):
    path, packages = config.resolved_model()
    try:
        return add_arm_model(
            plant, path, packages, config.base_frame, config.base_transform(), config.tool_frame,
            config.probe_offset, locked_joints=config.locked_joints,
            lower=config.lower_limits, upper=config.upper_limits,
            velocity=config.velocity_limits, torque=config.torque_limits,
            damping=config.joint_damping, auto_rename=auto_rename)
    except ModelError as error:
        raise _parameter_error(error) from None


def _check_inertia_errors(plant, instance, errors):
    for name in errors or {}:
        if not plant.HasBodyNamed(name, instance):
            raise ParameterError("inertia_errors", f"no body {name!r} in the arm's model")


def scale_inertias(plant, instance, errors, plant_context):
    """The simulated arm's links off the controller's model, in ``plant_context``: each named
    body's mass and rotational inertia scaled by its factor (its centre of mass kept)."""
    for name, scale in (errors or {}).items():
        body = plant.GetBodyByName(name, instance)
        M = body.default_spatial_inertia()
        body.SetSpatialInertiaInBodyFrame(plant_context, SpatialInertia(
            M.get_mass() * float(scale), M.get_com(), M.get_unit_inertia()))


def control_plant(config, tip_mass=0.0, tip_pose=None):
    """The controller's model: the arm alone (no geometry), finalised, with a tip's load
    (``tip_mass`` at ``tip_pose`` in the tool frame) when given. Returns (plant, ArmModel)."""
    plant = MultibodyPlant(time_step=0.0)
    model = _load(plant, config)
    if tip_mass > 0.0:
        load = plant.AddRigidBody("tool_load", model.instance,
                                  SpatialInertia.SolidSphereWithMass(tip_mass, 0.01))
        plant.WeldFrames(model.tool_frame, load.body_frame(), tip_pose)
    plant.Finalize()
    return plant, model


def _by_velocity(plant, model, values):
    """Per-joint values (the model's moving joints' order) in the plant's velocity order."""
    out = np.zeros(plant.num_velocities())
    for joint, value in zip(model.joints, values):
        out[plant.GetJointByName(joint.name(), model.instance).velocity_start()] = value
    return out


@dataclass
class SpatialArmHandles:
    """What a spatial arm's builder added, and its ports (as ArmHandles' for the planar arm):
    inputs ``tool_acceleration``, ``measured_force``, ``surface_target`` and, on its own plant,
    ``contact_force``; outputs ``tool_state``, ``tool_position``, ``arm_state``,
    ``joint_torque`` and the logged ``signals`` (the saturation, the task's errors, the
    manipulability)."""

    config: object
    plant: object            # the controller's model
    model: object            # its ArmModel
    simulation_plant: object
    simulation_instance: object
    scene_graph: object
    contact_normal: np.ndarray
    surface_origin: np.ndarray
    orientation_target: object
    kinematics: object
    controller: object
    tool_acceleration: object
    measured_force: object
    surface_target: object
    contact_force: object
    tool_state: object
    tool_position: object
    arm_state: object
    joint_torque: object
    signals: dict

    def task(self):
        return self.kinematics.task()

    def configuration_for(self, z3, tangential_offset=0.0):
        """Joint positions with the probe's tip at z3 along n from the surface origin (moved by
        ``tangential_offset`` across n, along the world x axis's part across n), at the
        orientation target, nearest the posture; raises OutOfReach."""
        return solve_configuration(self.plant, self.config, self.contact_normal,
                                   self.surface_origin, z3, self.orientation_target,
                                   tangential_offset)

    def set_state(self, root_context, z3, z4=0.0):
        q = self.configuration_for(z3)
        context = self.plant.CreateDefaultContext()
        self.plant.SetPositions(context, q)
        J = self.task().jacobian(context)
        # The least-norm joint velocity giving the tip z4 along n and nothing else.
        v = np.linalg.pinv(J) @ np.concatenate([np.zeros(3), self.contact_normal * float(z4)])
        plant = self.simulation_plant
        plant_context = plant.GetMyMutableContextFromRoot(root_context)
        scale_inertias(plant, self.simulation_instance, self.config.inertia_errors,
                       plant_context)
        plant.SetPositions(plant_context, self.simulation_instance, q)
        plant.SetVelocities(plant_context, self.simulation_instance, v)
        return q


def solve_configuration(plant, config, normal, origin, z3, R_ref, tangential_offset=0.0):
    """The inverse kinematics of :meth:`SpatialArmHandles.configuration_for` on the
    controller's plant: the probe's tip at its place and the tool at its orientation target,
    within the joint limits, nearest ``config``'s posture (also the seed)."""
    across = np.array([1.0, 0.0, 0.0]) - normal * normal[0]
    across = across / np.linalg.norm(across) if np.linalg.norm(across) > 1e-9 else across
    target = origin + normal * float(z3) + across * float(tangential_offset)
    ik = InverseKinematics(plant, with_joint_limits=True)
    frame = plant.GetFrameByName(TASK_FRAME)
    ik.AddPositionConstraint(frame, np.zeros(3), plant.world_frame(), target - 1e-7,
                             target + 1e-7)
    ik.AddOrientationConstraint(frame, RollPitchYaw(0, 0, 0).ToRotationMatrix(),
                                plant.world_frame(), R_ref, 1e-7)
    posture = config.posture_for(plant.num_positions())
    ik.prog().AddQuadraticErrorCost(np.eye(plant.num_positions()), posture, ik.q())
    ik.prog().SetInitialGuess(ik.q(), posture)
    result = Solve(ik.prog())
    if not result.is_success():
        raise OutOfReach(f"z3={z3} (tangential_offset={tangential_offset}): the probe's tip at "
                         f"{np.round(target, 4).tolist()} with the tool's orientation is outside "
                         f"the arm's reach within its joint limits")
    return result.GetSolution(ik.q())


def _start_configuration(plant, config, normal, origin, z3, R_ref):
    """The start's configuration; a probe that points back into the tool, or limits the
    scenario tightened past the start, are bad input naming the field."""
    direction = R_ref.inverse().multiply(normal)
    along = float(np.asarray(config.probe_offset, dtype=float) @ direction)
    if along < 0.0:
        raise ParameterError("probe_offset", f"points back into the tool: its tip {-along * 1e3:.0f} "
                                             f"mm behind the tool frame along the tool's axis")
    try:
        q = solve_configuration(plant, config, normal, origin, z3, R_ref)
        _check_tip_outside_links(config, q)
        return q
    except OutOfReach:
        tightened = [name for name in ("lower_limits", "upper_limits")
                     if getattr(config, name) is not None]
        if not tightened:
            raise
        loose = type(config)(**{**vars(config), "lower_limits": None, "upper_limits": None})
        try:
            q = solve_configuration(control_plant(loose)[0], loose, normal, origin, z3, R_ref)
        except OutOfReach:
            raise OutOfReach(f"z3={z3}: outside the arm's reach even within its model's "
                             f"limits") from None
        raise ParameterError(tightened[0], f"tighter than the start pose, which needs q = "
                                           f"{np.round(q, 3).tolist()}") from None


def _check_tip_outside_links(config, q):
    """The probe's tip at the start must not lie inside one of the arm's links (its collision
    shapes; the tool's own link aside): a probe offset or a base pose that puts it there is bad
    input."""
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.framework import DiagramBuilder
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    model = _load(plant, config)
    plant.Finalize()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    plant.SetPositions(plant_context, q)
    tip = model.task_frame.CalcPoseInWorld(plant_context).translation()
    query = scene_graph.get_query_output_port().Eval(
        scene_graph.GetMyContextFromRoot(context))
    inspector = query.inspector()
    tool_body = model.tool_frame.body().index()
    try:
        distances = query.ComputeSignedDistanceToPoint(tip, 0.0)
    except RuntimeError:       # a shape Drake cannot measure the distance to
        return
    for distance in distances:
        body = plant.GetBodyFromFrameId(inspector.GetFrameId(distance.id_G))
        if distance.distance < 0.0 and body is not None and body.index() != tool_body:
            raise ParameterError("probe_offset", (
                f"puts the probe's tip inside the arm's {body.name()} at the start "
                f"({-distance.distance * 1e3:.0f} mm deep); check probe_offset and base_pose"))


def _check_manipulability(handles, initial_z3):
    """The arm's distance from a singularity along its path (the approach and 20 mm in): below
    ``manipulability_threshold`` at the start is bad input, on the way a named warning."""
    threshold = handles.config.manipulability_threshold
    if not threshold > 0.0:
        return
    context = handles.plant.CreateDefaultContext()
    for index, z3 in enumerate(np.linspace(initial_z3, 0.02, 5)):
        handles.plant.SetPositions(context, handles.configuration_for(z3))
        value = handles.task().manipulability(context)
        if value < threshold:
            message = (f"the arm's manipulability is {value:.3g} at z3 = {z3 * 1e3:.1f} mm, "
                       f"below {threshold:g}: near a singularity")
            if index == 0:
                raise ParameterError("manipulability_threshold", message)
            LOGGER.warning("tool.arm.manipulability_threshold: %s", message)


def _wire(builder, config, control, model, normal, origin, arm_state, actuation_port,
          faults_torque_limits, initial_z3):
    """The loop, the kinematics and the torque's way to the simulated arm's actuators. The null
    space holds the start's configuration (the posture's nearest with the probe's tip at
    ``initial_z3``): the posture task starts at rest."""
    R_ref = RollPitchYaw(config.tool_orientation).ToRotationMatrix()
    start = _start_configuration(control, config, normal, origin, initial_z3, R_ref)
    limits = _by_velocity(control, model, model.torque)
    if faults_torque_limits:
        faults = np.asarray(faults_torque_limits, dtype=float)
        if faults.size != limits.size:
            from active_damping.diagrams.scenario.documents import ScenarioError
            raise ScenarioError(f"faults.torque_limits: must have one entry per joint of the "
                                f"arm ({limits.size}), got {faults.size}")
        limits = np.minimum(limits, _by_velocity(control, model, faults))
    gains = OperationalSpaceGains(config.tangent_stiffness, config.tangent_damping,
                                  config.orientation_stiffness, config.orientation_damping,
                                  config.posture_stiffness, config.posture_damping)
    controller = builder.AddNamedSystem("operational_space_controller", OperationalSpaceController(
        control, TASK_FRAME, normal, R_ref, start, limits, config.control_period, gains,
        disturbance_time_constant=config.disturbance_time_constant))
    kinematics = builder.AddNamedSystem("tool_kinematics", SpatialToolKinematics(
        control, TASK_FRAME, normal, origin, R_ref))
    builder.Connect(arm_state, controller.GetInputPort("arm_state"))
    builder.Connect(arm_state, kinematics.GetInputPort("arm_state"))
    # Torques in the plant's velocity order to the arm's actuators, u = B^T tau (the simulated
    # arm's actuators are the controller's model's, in the same order).
    to_actuators = builder.AddNamedSystem("joint_torques_to_actuators", MatrixGain(
        control.MakeActuationMatrix().T))
    applied = controller.GetOutputPort("actuation")
    if config.joint_friction is not None and len(config.joint_friction) != len(model.joints):
        raise ParameterError("joint_friction", f"must have one entry per moving joint "
                                               f"({len(model.joints)}), got "
                                               f"{len(config.joint_friction)}")
    if config.joint_friction is not None:
        # The joints' friction acts where the motors' torque does (the controller's model has
        # none of it).
        friction = builder.AddNamedSystem("joint_friction", JointFriction(
            control.num_positions(), _by_velocity(control, model, config.joint_friction)))
        total = builder.AddNamedSystem("joint_torques_with_friction",
                                       Adder(2, control.num_velocities()))
        builder.Connect(arm_state, friction.get_input_port())
        builder.Connect(applied, total.get_input_port(0))
        builder.Connect(friction.get_output_port(), total.get_input_port(1))
        applied = total.get_output_port()
    builder.Connect(applied, to_actuators.get_input_port())
    builder.Connect(to_actuators.get_output_port(), actuation_port)
    target = builder.AddNamedSystem("surface_target", PassThrough(3))
    builder.Connect(target.get_output_port(), controller.GetInputPort("surface_target"))
    builder.Connect(target.get_output_port(), kinematics.GetInputPort("surface_target"))
    return controller, kinematics, target, R_ref


def add_spatial_arm(builder, config, contact_normal, surface_origin, initial_z3, scene_graph,
                    torque_limits=None):
    """The spatial arm on its own plant, the contact law's force at the probe's tip; returns
    its :class:`SpatialArmHandles` with the default positions at z3 = ``initial_z3``."""
    from active_damping.diagrams.scenario.arm_visuals import register_visual_geometry
    normal = np.asarray(contact_normal, dtype=float)
    normal = normal / np.linalg.norm(normal)
    origin = np.asarray(surface_origin, dtype=float)
    if scene_graph is None:
        from pydrake.geometry import SceneGraph
        scene_graph = builder.AddNamedSystem("scene_graph", SceneGraph())
    plant = builder.AddNamedSystem("arm_plant", MultibodyPlant(time_step=0.0))
    # Parsed before the plant is a geometry source (no collision shapes: the contact is the law
    # at the tip), its visual geometry registered after.
    model = _load(plant, config)
    _check_inertia_errors(plant, model.instance, config.inertia_errors)
    plant.RegisterAsSourceForSceneGraph(scene_graph)
    register_visual_geometry(plant, model.instance, config)
    _register_probe(plant, model, config)
    plant.Finalize()
    control, control_model = control_plant(config)
    controller, kinematics, target, R_ref = _wire(
        builder, config, control, control_model, normal, origin,
        plant.get_state_output_port(), plant.get_actuation_input_port(), torque_limits,
        initial_z3)
    adapter = builder.AddNamedSystem("tool_contact_force", ToolContactSpatialForce(
        plant, normal, TASK_FRAME))
    builder.Connect(adapter.get_spatial_forces_output_port(),
                    plant.get_applied_spatial_force_input_port())
    builder.Connect(plant.get_geometry_pose_output_port(),
                    scene_graph.get_source_pose_port(plant.get_source_id()))
    handles = _handles(config, control, control_model, plant, model.instance, scene_graph,
                       normal, origin, R_ref, kinematics, controller, target,
                       adapter.get_contact_force_input_port(), plant.get_state_output_port())
    _check_manipulability(handles, initial_z3)
    plant.SetDefaultPositions(model.instance, handles.configuration_for(initial_z3))
    return handles


def _register_probe(plant, model, config):
    """The probe as it looks (meshcat and the camera): a 5 mm rod from the tool frame to its
    tip and a 10 mm ball whose front is the tip."""
    offset = np.asarray(config.probe_offset, dtype=float)
    length = float(np.linalg.norm(offset))
    if length == 0.0:
        return
    from pydrake.geometry import Cylinder, Sphere
    from pydrake.math import RotationMatrix
    body = model.tool_frame.body()
    X_BT = model.tool_frame.GetFixedPoseInBodyFrame()
    rod = RigidTransform(RotationMatrix.MakeFromOneVector(offset / length, 2), 0.5 * offset)
    colour = np.array([0.6, 0.6, 0.62, 1.0])
    plant.RegisterVisualGeometry(body, X_BT.multiply(rod), Cylinder(0.005, length), "probe_rod",
                                 colour)
    # The ball's front at the tip (the point z3 is measured at).
    ball = RigidTransform(offset * (1.0 - 0.01 / length))
    plant.RegisterVisualGeometry(body, X_BT.multiply(ball), Sphere(0.01), "probe_ball",
                                 np.array([0.2, 0.2, 0.25, 1.0]))


def _handles(config, control, control_model, plant, instance, scene_graph, normal, origin,
             R_ref, kinematics, controller, target, contact_force, arm_state):
    return SpatialArmHandles(
        config=config, plant=control, model=control_model, simulation_plant=plant,
        simulation_instance=instance, scene_graph=scene_graph, contact_normal=normal,
        surface_origin=origin, orientation_target=R_ref, kinematics=kinematics,
        controller=controller, tool_acceleration=controller.GetInputPort("tool_acceleration"),
        measured_force=controller.GetInputPort("measured_force"),
        surface_target=target.get_input_port(), contact_force=contact_force,
        tool_state=kinematics.GetOutputPort("tool_state"),
        tool_position=kinematics.GetOutputPort("tool_position"), arm_state=arm_state,
        joint_torque=controller.GetOutputPort("actuation"),
        signals={"arm_saturation": controller.GetOutputPort("saturation"),
                 "tool_task_error": kinematics.GetOutputPort("task_error"),
                 "manipulability": kinematics.GetOutputPort("manipulability"),
                 "joint_torque": controller.GetOutputPort("actuation")})


def add_spatial_arm_to_workpiece(workpiece, config, material, tip, tip_radius, tip_mass,
                                 probe_length):
    """The spatial arm's links in the workpiece's plant (not yet finalised): its collision
    shapes in the contact's material, the tip welded at the probe's tip through the force
    sensor's joint. Returns the ArmModel; :func:`connect_spatial_arm` wires it."""
    from pydrake.geometry import RoleAssign
    plant, scene_graph = workpiece.plant, workpiece.scene_graph
    model = _load(plant, config, auto_rename=True)
    _check_inertia_errors(plant, model.instance, config.inertia_errors)
    for index in plant.GetBodyIndices(model.instance):
        for geometry in plant.GetCollisionGeometriesForBody(plant.get_body(index)):
            scene_graph.AssignRole(plant.get_source_id(), geometry, material.properties(),
                                   RoleAssign.kReplace)
    R_ref = RollPitchYaw(config.tool_orientation).ToRotationMatrix()
    # The tip points along the normal as the tool is at its orientation target: in the task
    # frame (oriented as the tool frame), R_WT^T n.
    workpiece.add_tip(model.task_frame, R_ref.inverse().multiply(workpiece.normal), material,
                      tip, tip_radius, tip_mass, probe_length)
    exclude_self_collisions(plant, scene_graph, model.instance, workpiece.tip)
    return model


def exclude_self_collisions(plant, scene_graph, instance, tip):
    """The arm's links and its tip do not collide with each other (a robot's description is
    conservative: Franka's spheres overlap between links that are not neighbours); they collide
    with everything else."""
    from pydrake.geometry import CollisionFilterDeclaration
    bodies = [plant.get_body(index) for index in plant.GetBodyIndices(instance)] + [tip]
    geometries = plant.CollectRegisteredGeometries(bodies)
    scene_graph.collision_filter_manager().Apply(
        CollisionFilterDeclaration().ExcludeWithin(geometries))


def connect_spatial_arm(builder, workpiece, model, config, initial_z3, torque_limits=None,
                        contact_offset=(0.0, 0.0, 0.0)):
    """Wires the arm of :func:`add_spatial_arm_to_workpiece` once the plant is finalised."""
    plant, normal = workpiece.plant, workpiece.normal
    origin = workpiece.rest_contact_point
    R_ref = RollPitchYaw(config.tool_orientation).ToRotationMatrix()
    tip_pose = RigidTransform(-R_ref.inverse().multiply(normal) * workpiece.probe_length)
    # The tip's load sits on the task frame: its pose in the tool frame.
    tip_pose = RigidTransform(np.asarray(config.probe_offset, dtype=float)).multiply(tip_pose)
    control, control_model = control_plant(config, workpiece.tip_mass, tip_pose)
    arm_state = plant.get_state_output_port(model.instance)
    controller, kinematics, target, R_ref = _wire(
        builder, config, control, control_model, normal, origin,
        arm_state, plant.get_actuation_input_port(model.instance), torque_limits, initial_z3)
    handles = _handles(config, control, control_model, plant, model.instance,
                       workpiece.scene_graph, normal, origin, R_ref, kinematics, controller,
                       target, None, arm_state)
    offset = np.asarray(contact_offset, dtype=float)
    if np.any(offset != 0.0):
        # The target across n is the pressed point: the workpiece's position moved by it.
        from pydrake.systems.primitives import Adder, ConstantVectorSource
        moved = builder.AddNamedSystem("surface_target_offset", Adder(2, 3))
        constant = builder.AddNamedSystem("contact_offset", ConstantVectorSource(offset))
        builder.Connect(constant.get_output_port(), moved.get_input_port(1))
        builder.Connect(moved.get_output_port(), handles.surface_target)
        handles.surface_target = moved.get_input_port(0)
    _check_manipulability(handles, initial_z3)
    plant.SetDefaultPositions(model.instance, handles.configuration_for(initial_z3))
    return handles
