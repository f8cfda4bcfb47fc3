"""Meshcat drawing of the contact force as an arrow at the tool tip, recorded into Meshcat
animations like MeshcatVisualizer's frames."""

import numpy as np

from pydrake.geometry import Cylinder, MeshcatCone, Rgba
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem


def arrow_rotation(direction):
    """R_WA whose +z axis is the unit vector ``direction``."""
    d = np.asarray(direction, dtype=float)
    d = d / np.linalg.norm(d)
    # Any vector not parallel to d completes the frame; RotationMatrix.MakeFromOneVector keeps
    # the chosen axis exactly.
    return RotationMatrix.MakeFromOneVector(d, 2)


class ContactForceArrow(LeafSystem):
    """Draws the contact force the environment applies to the tool, -n f_c, as an arrow in Meshcat
    whose tail is at the tool tip and whose length is ``scale * f_c`` (m per N). The arrow is
    hidden while f_c <= ``min_force``.

    Every draw passes the context time to Meshcat's SetTransform/SetProperty, so between
    ``meshcat.StartRecording()`` (or ``MeshcatVisualizer.StartRecording()``) and
    ``PublishRecording()`` the arrow is part of the recorded animation: its pose and visibility
    on the arrow's path, the shaft length as the ``scale`` of ``<path>/shaft``, the head position
    on ``<path>/head``. Draws happen at initialisation, every ``publish_period`` and on forced
    publish.

    .. pydrake_system::

        name: ContactForceArrow
        input_ports:
        - contact_force
        - tool_position

    Args:
        meshcat: the Meshcat instance.
        contact_normal: n, world frame (the arrow points along -n).
        scale: arrow length per newton [m/N].
        publish_period: drawing period [s]; the default matches MeshcatVisualizer's 1/64 s.
        path: Meshcat path of the arrow.
        radius: shaft radius [m]; the head is 2.5 radii wide and 6 radii long.
        rgba: colour.
        min_force: forces at or below this [N] hide the arrow.
    """

    def __init__(self, meshcat, contact_normal=(0.0, 0.0, -1.0), scale=0.005, publish_period=1 / 64,
                 path="/contact_force", radius=0.008, rgba=Rgba(0.9, 0.1, 0.1, 1.0), min_force=1e-3):
        super().__init__()
        if meshcat is None:
            raise ValueError("meshcat must be a Meshcat instance")
        n = np.asarray(contact_normal, dtype=float).reshape(-1)
        if n.shape != (3,) or not np.all(np.isfinite(n)) or np.linalg.norm(n) < 1e-12:
            raise ValueError(f"contact_normal must be a finite nonzero 3-vector, got {contact_normal!r}")
        for name, value in (("scale", scale), ("publish_period", publish_period), ("radius", radius)):
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f"{name} must be positive and finite, got {value!r}")
        if not np.isfinite(min_force) or min_force < 0:
            raise ValueError(f"min_force must be nonnegative and finite, got {min_force!r}")
        self._meshcat = meshcat
        self._direction = -n / np.linalg.norm(n)
        self._R_WA = arrow_rotation(self._direction)
        self._scale = float(scale)
        self._path = path
        self._radius = float(radius)
        self._head_length = 6.0 * self._radius
        self._rgba = rgba
        self._min_force = float(min_force)
        self._contact_force = self.DeclareVectorInputPort("contact_force", 1)
        self._tool_position = self.DeclareVectorInputPort("tool_position", 3)
        self.DeclareInitializationPublishEvent(self._initialize)
        self.DeclarePeriodicPublishEvent(publish_period, 0.0, self._draw)
        self.DeclareForcedPublishEvent(self._draw)

    def get_contact_force_input_port(self):
        return self._contact_force

    def get_tool_position_input_port(self):
        return self._tool_position

    def path(self):
        return self._path

    def arrow_length(self, force):
        """Arrow length [m] for contact force ``force`` [N] (0 when hidden)."""
        return self._scale * force if force > self._min_force else 0.0

    def _initialize(self, context):
        # Unit-length shaft centred on its frame (scaled along z when drawn) and a cone whose apex
        # is the arrow's end: MeshcatCone has its apex at its origin and opens along +z.
        self._meshcat.SetObject(self._path + "/shaft", Cylinder(self._radius, 1.0), self._rgba)
        self._meshcat.SetObject(
            self._path + "/head/cone",
            MeshcatCone(self._head_length, 2.5 * self._radius, 2.5 * self._radius), self._rgba)
        self._meshcat.SetTransform(
            self._path + "/head/cone", RigidTransform(RotationMatrix.MakeXRotation(np.pi), [0, 0, 0]))
        return self._draw(context)

    def _draw(self, context):
        time = context.get_time()
        force = float(self._contact_force.Eval(context)[0])
        length = self.arrow_length(force)
        if length <= 0.0:
            self._meshcat.SetProperty(self._path, "visible", False, time)
            return
        p_WT = self._tool_position.Eval(context)
        shaft = max(length - self._head_length, 1e-6)
        self._meshcat.SetTransform(self._path, RigidTransform(self._R_WA, p_WT), time)
        self._meshcat.SetTransform(self._path + "/shaft", RigidTransform([0.0, 0.0, 0.5 * shaft]), time)
        self._meshcat.SetProperty(self._path + "/shaft", "scale", [1.0, 1.0, shaft], time)
        self._meshcat.SetTransform(self._path + "/head", RigidTransform([0.0, 0.0, max(length, self._head_length)]), time)
        self._meshcat.SetProperty(self._path, "visible", True, time)


class ToolMarker(LeafSystem):
    """The ideal tool of Section III as SceneGraph geometry: a sphere of ``radius`` whose lowest
    point is the tool tip, at ``surface_origin + contact_normal * z3``; for meshcat views of
    diagrams without the arm.

    .. pydrake_system::

        name: ToolMarker
        input_ports:
        - tool_state
        output_ports:
        - geometry_pose
        - tool_position
    """

    def __init__(self, scene_graph, contact_normal=(0.0, 0.0, -1.0),
                 surface_origin=(1.0, 0.0, 0.4), radius=0.02, name="tool_marker"):
        super().__init__()
        from pydrake.geometry import (FramePoseVector, GeometryFrame, GeometryInstance,
                                      IllustrationProperties, Sphere)
        n = np.asarray(contact_normal, dtype=float).reshape(-1)
        if n.shape != (3,) or not np.isclose(np.linalg.norm(n), 1.0):
            raise ValueError(f"contact_normal must be a unit 3-vector, got {contact_normal!r}")
        if not np.isfinite(radius) or radius <= 0:
            raise ValueError(f"radius must be positive, got {radius!r}")
        self._normal = n
        self._origin = np.asarray(surface_origin, dtype=float).reshape(3)
        self._radius = float(radius)
        self._source_id = scene_graph.RegisterSource(name)
        self._frame_id = scene_graph.RegisterFrame(self._source_id, GeometryFrame(name))
        sphere = GeometryInstance(RigidTransform(), Sphere(self._radius), name)
        illustration = IllustrationProperties()
        illustration.AddProperty("phong", "diffuse", Rgba(0.2, 0.2, 0.25, 1.0))
        sphere.set_illustration_properties(illustration)
        scene_graph.RegisterGeometry(self._source_id, self._frame_id, sphere)
        self._tool_state = self.DeclareVectorInputPort("tool_state", 2)
        self._geometry_pose = self.DeclareAbstractOutputPort(
            "geometry_pose", lambda: AbstractValue.Make(FramePoseVector()), self._calc_pose)
        self._tool_position = self.DeclareVectorOutputPort(
            "tool_position", 3, self._calc_tool_position)

    def source_id(self):
        return self._source_id

    def get_tool_state_input_port(self):
        return self._tool_state

    def get_geometry_pose_output_port(self):
        return self._geometry_pose

    def get_tool_position_output_port(self):
        return self._tool_position

    def _tip(self, context):
        return self._origin + self._normal * self._tool_state.Eval(context)[0]

    def _calc_pose(self, context, output):
        centre = self._tip(context) - self._normal * self._radius
        poses = output.get_mutable_value()
        poses.clear()
        poses.set_value(self._frame_id, RigidTransform(centre))

    def _calc_tool_position(self, context, output):
        output.SetFromVector(self._tip(context))
