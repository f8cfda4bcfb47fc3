"""The workpiece: a textured cube registered in a SceneGraph, moved by the environment state."""

import pathlib
from functools import partial

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import (
    Box,
    Cylinder,
    FramePoseVector,
    GeometryFrame,
    GeometryInstance,
    IllustrationProperties,
    PerceptionProperties,
    RenderLabel,
    Rgba,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import LeafSystem

from active_damping.models import MODELS

DEFAULT_TEXTURE_PATH = MODELS / "workpiece_texture.png"

# The paper's workpiece: a 0.4 m cube whose centre rests at [1, 0, 0.2] m (the default scenes).
DEFAULT_NOMINAL_POSITION = (1.0, 0.0, 0.2)
DEFAULT_BOX_SIZE = 0.4

# Mean colour of the texture, used where a texture cannot be shown (meshcat).
_ILLUSTRATION_RGBA = Rgba(0.77, 0.52, 0.28, 1.0)
_MOUNT_RGBA = Rgba(0.35, 0.35, 0.38, 1.0)


def unit_vector(vector, name):
    """``vector`` normalised; a ValueError naming ``name`` if it is not a finite nonzero
    3-vector."""
    vector = np.asarray(vector, dtype=float).reshape(-1)
    if vector.shape != (3,) or not np.all(np.isfinite(vector)):
        raise ValueError(f"{name} must be a finite 3-vector")
    norm = float(np.linalg.norm(vector))
    if norm < 1e-9:
        raise ValueError(f"{name} must not have zero length")
    return vector / norm


class WorkpieceGeometry(LeafSystem):
    """The workpiece cube as SceneGraph geometry, placed by the environment state.

    The box centre is at ``x_s + contact_normal * z1`` with the fixed
    orientation ``R_WB``, where ``z = [z1, z2]`` is the environment state
    (z1 is the displacement of the contact point along the contact normal). The cube has illustration properties (a plain colour, for meshcat)
    and perception properties with the texture as ``("phong", "diffuse_map")``
    (for the camera). With ``mount=True`` a fixed base plate and a spring
    column below the box are added for illustration only (the camera does not
    see them).

    .. pydrake_system::

        name: WorkpieceGeometry
        input_ports:
        - environment_state
        output_ports:
        - geometry_pose

    Connect ``geometry_pose`` to ``scene_graph.get_source_pose_port(
    workpiece.source_id())``.
    """

    def __init__(self, scene_graph, nominal_position=DEFAULT_NOMINAL_POSITION,
                 contact_normal=(0.0, 0.0, -1.0), box_size=DEFAULT_BOX_SIZE,
                 texture_path=None, R_WB=None, mount=True,
                 name="workpiece"):
        super().__init__()
        nominal_position = np.asarray(nominal_position, dtype=float).reshape(-1)
        if nominal_position.shape != (3,) or not np.all(np.isfinite(nominal_position)):
            raise ValueError("nominal_position must be a finite 3-vector")
        contact_normal = unit_vector(contact_normal, "contact_normal")
        if not (np.isfinite(box_size) and box_size > 0.0):
            raise ValueError("box_size must be positive")
        texture_path = pathlib.Path(texture_path or DEFAULT_TEXTURE_PATH)
        if not texture_path.is_file():
            raise ValueError(f"texture_path does not name a file: {texture_path}")
        if R_WB is None:
            R_WB = RotationMatrix()
        else:
            matrix = np.asarray(
                R_WB.matrix() if isinstance(R_WB, RotationMatrix) else R_WB, dtype=float)
            if (matrix.shape != (3, 3) or not np.allclose(matrix.T @ matrix, np.eye(3), atol=1e-9)
                    or np.linalg.det(matrix) <= 0.0):
                raise ValueError("R_WB must be a 3x3 rotation matrix")
            R_WB = RotationMatrix(matrix)
        self._nominal_position = nominal_position
        self._contact_normal = contact_normal
        self._R_WB = R_WB
        self._box_size = float(box_size)

        self._source_id = scene_graph.RegisterSource(name)
        self._frame_id = scene_graph.RegisterFrame(
            self._source_id, GeometryFrame(f"{name}_box"))
        box = GeometryInstance(RigidTransform(), Box(box_size, box_size, box_size),
                               f"{name}_box")
        illustration = IllustrationProperties()
        illustration.AddProperty("phong", "diffuse", _ILLUSTRATION_RGBA)
        box.set_illustration_properties(illustration)
        perception = PerceptionProperties()
        perception.AddProperty("phong", "diffuse", Rgba(1.0, 1.0, 1.0, 1.0))
        perception.AddProperty("phong", "diffuse_map", str(texture_path))
        perception.AddProperty("label", "id", RenderLabel(1))
        box.set_perception_properties(perception)
        self._geometry_id = scene_graph.RegisterGeometry(
            self._source_id, self._frame_id, box)
        if mount:
            self._register_mount(scene_graph, name)

        self._state_port = self.DeclareVectorInputPort("environment_state", 2)
        self._pose_port = self.DeclareAbstractOutputPort(
            "geometry_pose", partial(AbstractValue.Make, FramePoseVector()),
            self._calc_pose,
            prerequisites_of_calc={self._state_port.ticket()})

    def _register_mount(self, scene_graph, name):
        # A base plate one box-size below the resting bottom face and a
        # column joining it to the box, both fixed in the world (z1 ~ 25 mm).
        half = 0.5 * self._box_size
        down = self._contact_normal
        bottom = self._nominal_position + down * half
        gap = 0.5 * self._box_size
        plate_thickness = 0.02
        R_WM = RotationMatrix.MakeFromOneVector(down, 2)
        parts = [
            (Box(1.2 * self._box_size, 1.2 * self._box_size, plate_thickness),
             bottom + down * (gap + 0.5 * plate_thickness), "mount_plate"),
            (Cylinder(0.15 * self._box_size, gap - 0.03),
             bottom + down * (0.5 * (gap - 0.03) + 0.03), "mount_spring"),
        ]
        for shape, position, part in parts:
            instance = GeometryInstance(RigidTransform(R_WM, position), shape,
                                        f"{name}_{part}")
            illustration = IllustrationProperties()
            illustration.AddProperty("phong", "diffuse", _MOUNT_RGBA)
            instance.set_illustration_properties(illustration)
            scene_graph.RegisterAnchoredGeometry(self._source_id, instance)

    def source_id(self):
        return self._source_id

    def frame_id(self):
        return self._frame_id

    def geometry_id(self):
        return self._geometry_id

    def box_size(self):
        return self._box_size

    def R_WB(self):
        return self._R_WB

    def box_position(self, z1):
        """World position of the box centre for the displacement z1 (m)."""
        return self._nominal_position + self._contact_normal * float(z1)

    def get_environment_state_input_port(self):
        return self._state_port

    def get_geometry_pose_output_port(self):
        return self._pose_port

    def _calc_pose(self, context, output):
        z = self._state_port.Eval(context)
        poses = FramePoseVector()
        poses.set_value(self._frame_id,
                        RigidTransform(self._R_WB, self.box_position(z[0])))
        output.set_value(poses)
