"""Tool variants of a scenario (the ``tool`` block), by ``type``: the ideal double integrator of
Section III or the feedback-linearised three-link arm of Section V.

To add a tool: one config dataclass derived from :class:`ToolConfig` with a ``type_name``, whose
``add_to`` adds the systems and returns their :class:`active_damping.diagrams.scenario.parts.ToolParts`,
listed in ``Scenario.tool``'s ``typing.Union`` in :mod:`active_damping.diagrams.scenario.schema`.
With Drake's contact the tool is bodies of the multibody plant: ``add_to_plant`` adds them.
"""

from dataclasses import dataclass, field

import numpy as np

from active_damping.diagrams.scenario.arm import (ArmConfig, add_arm, add_arm_to_workpiece,
                                                  connect_arm, set_arm_initial_state)
from active_damping.diagrams.scenario.documents import ScenarioError
from active_damping.diagrams.scenario.parts import ToolParts
from active_damping.diagrams.scenario.spatial_arm import (add_spatial_arm,
                                                          add_spatial_arm_to_workpiece,
                                                          connect_spatial_arm)
from active_damping.systems.arm.task import OutOfReach
from active_damping.systems.parameters import ParameterError, require_finite
from active_damping.systems.plant.tool import DoubleIntegratorTool, set_double_integrator_state


@dataclass
class ToolConfig:
    """A tool whose tip starts at z3 = ``initial_z3`` (m) moving at ``initial_z4`` (m/s) along the
    contact normal; outside the workpiece (z3 < z1) unless ``start_in_contact``."""

    # What one of these is called in messages; each variant's ``type_name`` is its ``type``.
    variant_kind = "tool"

    initial_z3: float = -0.05
    initial_z4: float = 0.0
    # A tool that starts pressed into the workpiece is refused unless this says it is meant.
    start_in_contact: bool = False

    def validate(self):
        require_finite("initial_z3", self.initial_z3)
        require_finite("initial_z4", self.initial_z4)
        return self

    def add_to(self, builder, scenario, scene_graph) -> ToolParts:
        raise NotImplementedError

    def add_to_plant(self, workpiece, contact, torque_limits=None):
        """Adds the tool's bodies to ``workpiece`` (a
        :class:`active_damping.systems.plant.multibody.WorkpiecePlant` not yet finalised), the
        tip with ``contact``'s material and geometry (a ``DrakeContactConfig``); returns the
        function ``connect(builder, ports) -> ToolParts`` that wires the tool's systems once the
        plant is finalised (``ports``: its :class:`Ports`)."""
        raise NotImplementedError


@dataclass
class IdealToolConfig(ToolConfig):
    """The ideal robot of Section III: z3'' = u (a double integrator)."""

    type_name = "ideal"

    def add_to(self, builder, scenario, scene_graph):
        tool = DoubleIntegratorTool.add_to(builder, prefix="tool")
        integrator = tool.systems["integrator"]

        def set_initial_state(context, z3, z4):
            set_double_integrator_state(integrator.GetMyMutableContextFromRoot(context), [z3, z4])

        return ToolParts(tool.outputs["state"], tool.inputs["acceleration"][0],
                         set_initial_state, handles=tool)

    def add_to_plant(self, workpiece, contact, torque_limits=None):
        """A carriage on a prismatic joint along the normal, driven by the commanded
        acceleration (its mass and the measured force fed forward)."""
        workpiece.add_tool_body(contact, contact.tip, contact.tip_radius, contact.tool_mass,
                                contact.tip_mass, contact.probe_length)

        def connect(builder, ports):
            return ToolParts(
                ports.outputs["tool_state"], ports.inputs["tool_acceleration"][0],
                lambda context, z3, z4: workpiece.set_tool_state(context, z3, z4),
                handles=workpiece, scene_graph=workpiece.scene_graph,
                measured_force=ports.inputs["measured_force"][0],
                tool_position=ports.outputs["tool_position"])

        return connect


@dataclass
class ArmToolConfig(ToolConfig):
    """The three-link arm of Section V (``arm``: its model, placement and inner loop), its tip
    made a double integrator along the normal by task-space feedback linearisation; or a
    spatial arm (``arm.tool_orientation`` set: a Panda, a UR5, any URDF or SDF arm), its probe's
    tip driven so by the operational-space loop."""

    type_name = "arm"

    arm: ArmConfig = field(default_factory=ArmConfig)

    def validate(self):
        ToolConfig.validate(self)
        try:
            self.arm.validate()
        except ParameterError as error:
            raise error.within("arm") from None
        return self

    def add_to(self, builder, scenario, scene_graph):
        normal = np.asarray(scenario.contact_normal, dtype=float)
        e = scenario.environment
        surface_origin = np.asarray(e.nominal_position) - normal * e.box_size / 2
        add = add_spatial_arm if self.arm.spatial else add_arm
        try:
            arm = add(builder, self.arm, normal, surface_origin, self.initial_z3,
                      scene_graph=scene_graph, torque_limits=scenario.faults.torque_limits)
        except ParameterError as error:
            raise error.within("arm") from None
        except OutOfReach as error:
            raise ParameterError("initial_z3", self._unreachable(error)) from None
        return self._parts(arm)

    def add_to_plant(self, workpiece, contact, torque_limits=None):
        """The arm's links in the workpiece's plant, the tip welded to its tool frame (see
        :func:`active_damping.diagrams.scenario.arm.add_arm_to_workpiece`)."""
        # Called within the environment's part: its errors are named from the scenario's top.
        add = add_spatial_arm_to_workpiece if self.arm.spatial else add_arm_to_workpiece
        try:
            instance = add(workpiece, self.arm, contact, contact.tip, contact.tip_radius,
                           contact.tip_mass, contact.probe_length)
        except ParameterError as error:
            raise ScenarioError(str(error.within("arm").within(self.variant_kind))) from None
        offset = workpiece.contact_point_B + workpiece.normal * 0.5 * workpiece.box_size

        def connect(builder, ports):
            try:
                if self.arm.spatial:
                    arm = connect_spatial_arm(builder, workpiece, instance, self.arm,
                                              self.initial_z3, torque_limits=torque_limits,
                                              contact_offset=offset)
                else:
                    arm = connect_arm(builder, workpiece, instance, self.arm, self.initial_z3,
                                      torque_limits=torque_limits, contact_offset=offset)
            except ParameterError as error:
                raise ScenarioError(str(error.within("arm").within(self.variant_kind))) from None
            except OutOfReach as error:
                raise ScenarioError(f"{self.variant_kind}.initial_z3: "
                                    f"{self._unreachable(error)}") from None
            return self._parts(arm)

        return connect

    def _unreachable(self, error):
        return (f"the arm cannot reach z3 = {self.initial_z3:g} m "
                f"({' '.join(str(error).split())})")

    def _parts(self, arm):
        def set_initial_state(context, z3, z4):
            if self.arm.spatial:
                arm.set_state(context, z3, z4)
            else:
                set_arm_initial_state(arm, context, z3, z4)

        return ToolParts(arm.tool_state, arm.tool_acceleration, set_initial_state, handles=arm,
                         scene_graph=arm.scene_graph, contact_force=arm.contact_force,
                         measured_force=arm.measured_force, surface_target=arm.surface_target,
                         tool_position=arm.tool_position, joint_state=arm.arm_state,
                         joint_torque=arm.joint_torque, signals=getattr(arm, "signals", {}))
