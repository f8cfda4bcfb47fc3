"""Tool variants of a scenario (the ``tool`` block), by ``type``: the ideal double integrator of
Section III or the feedback-linearised three-link arm of Section V.

To add a tool: one config dataclass derived from :class:`ToolConfig` with a ``type_name``, whose
``add_to`` adds the systems and returns their :class:`active_damping.diagrams.scenario.parts.ToolParts`,
listed in ``Scenario.tool``'s ``typing.Union`` in :mod:`active_damping.diagrams.scenario.schema`.
"""

from dataclasses import dataclass, field

import numpy as np

from active_damping.diagrams.scenario.arm import ArmConfig, add_arm, set_arm_initial_state
from active_damping.diagrams.scenario.parts import ToolParts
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


@dataclass
class ArmToolConfig(ToolConfig):
    """The three-link arm of Section V (``arm``: its model, placement and inner loop), its tip
    made a double integrator along the normal by task-space feedback linearisation."""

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
        try:
            arm = add_arm(builder, self.arm, normal, surface_origin, self.initial_z3,
                          scene_graph=scene_graph, torque_limits=scenario.faults.torque_limits)
        except ParameterError as error:
            raise error.within("arm") from None
        except OutOfReach as error:
            raise ParameterError("initial_z3", f"the arm cannot reach z3 = {self.initial_z3:g} m "
                                 f"({' '.join(str(error).split())})") from None

        def set_initial_state(context, z3, z4):
            set_arm_initial_state(arm, context, z3, z4)

        return ToolParts(arm.tool_state, arm.tool_acceleration, set_initial_state, handles=arm,
                         scene_graph=arm.scene_graph, contact_force=arm.contact_force,
                         measured_force=arm.measured_force, surface_target=arm.surface_target,
                         tool_position=arm.tool_position, joint_state=arm.arm_state,
                         joint_torque=arm.joint_torque)
