"""Tests of systems/plant/workpiece.py (and of the texture in models/)."""

import importlib.util
import pathlib

import cv2
import numpy as np
import pytest
from pydrake.geometry import Role, SceneGraph
from pydrake.systems.framework import DiagramBuilder

from active_damping.systems.plant.workpiece import DEFAULT_TEXTURE_PATH, WorkpieceGeometry

MODELS = pathlib.Path(__file__).resolve().parent.parent / "models"


def _build(**kwargs):
    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    workpiece = builder.AddSystem(WorkpieceGeometry(scene_graph, **kwargs))
    builder.Connect(workpiece.get_geometry_pose_output_port(),
                    scene_graph.get_source_pose_port(workpiece.source_id()))
    builder.ExportInput(workpiece.get_environment_state_input_port(), "environment_state")
    diagram = builder.Build()
    return diagram, scene_graph, workpiece


def _box_pose(diagram, workpiece, z):
    context = diagram.CreateDefaultContext()
    diagram.get_input_port(0).FixValue(context, z)
    poses = workpiece.get_geometry_pose_output_port().Eval(
        workpiece.GetMyContextFromRoot(context))
    return poses.value(workpiece.frame_id())


def test_pose_follows_z1_along_the_contact_normal():
    diagram, _, workpiece = _build()
    pose = _box_pose(diagram, workpiece, [0.015, -0.3])
    np.testing.assert_allclose(pose.translation(), [1.0, 0.0, 0.2 - 0.015], atol=1e-12)
    np.testing.assert_allclose(pose.rotation().matrix(), np.eye(3))
    np.testing.assert_allclose(workpiece.box_position(0.015), pose.translation())


def test_other_normal_and_nominal_position():
    diagram, _, workpiece = _build(nominal_position=(0.5, 0.1, 0.3),
                                   contact_normal=(2.0, 0.0, 0.0), mount=False)
    pose = _box_pose(diagram, workpiece, [-0.01, 0.0])
    np.testing.assert_allclose(pose.translation(), [0.49, 0.1, 0.3], atol=1e-12)


def test_geometry_roles_and_texture():
    _, scene_graph, workpiece = _build(box_size=0.4)
    inspector = scene_graph.model_inspector()
    box = workpiece.geometry_id()
    np.testing.assert_allclose(inspector.GetShape(box).size(), [0.4, 0.4, 0.4])
    perception = inspector.GetPerceptionProperties(box)
    assert perception.GetProperty("phong", "diffuse_map") == str(DEFAULT_TEXTURE_PATH)
    assert inspector.GetIllustrationProperties(box) is not None
    # The mount is drawn for people only: the camera does not see it.
    anchored = [g for g in inspector.GetAllGeometryIds()
                if inspector.GetFrameId(g) == scene_graph.world_frame_id()]
    assert len(anchored) == 2
    for geometry in anchored:
        assert inspector.GetPerceptionProperties(geometry) is None
        assert inspector.GetIllustrationProperties(geometry) is not None
    assert scene_graph.model_inspector().NumGeometriesWithRole(Role.kPerception) == 1


@pytest.mark.parametrize("kwargs, name", [
    (dict(nominal_position=(1.0, 0.0)), "nominal_position"),
    (dict(contact_normal=(0.0, 0.0, 0.0)), "contact_normal"),
    (dict(box_size=0.0), "box_size"),
    (dict(texture_path="/no/such/texture.png"), "texture_path"),
    (dict(R_WB=np.ones((3, 3))), "R_WB"),
])
def test_rejects_bad_input(kwargs, name):
    with pytest.raises(ValueError, match=name):
        WorkpieceGeometry(SceneGraph(), **kwargs)


def test_texture_is_small_and_regenerates_exactly():
    spec = importlib.util.spec_from_file_location("make_texture", MODELS / "make_texture.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    stored = cv2.cvtColor(cv2.imread(str(DEFAULT_TEXTURE_PATH)), cv2.COLOR_BGR2RGB)
    np.testing.assert_array_equal(module.make_texture(), stored)
    assert DEFAULT_TEXTURE_PATH.stat().st_size < 100_000
    # A genuine texture inside, a plain band along the border.
    band = int(round(module.BORDER_FRACTION * module.SIZE))
    assert np.ptp(stored[:band].reshape(-1, 3), axis=0).max() == 0
    assert stored[band:-band, band:-band].std() > 10.0
