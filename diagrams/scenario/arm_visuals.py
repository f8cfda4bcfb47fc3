"""An arm model's visual geometry, for a plant that takes the model's bodies without its
geometry (its collision shapes would be queried at every step where the contact is the scalar
law): read once per model file, then registered on the plant's bodies.
"""

from pathlib import Path

from pydrake.geometry import GeometryInstance, PerceptionProperties, Rgba, SceneGraph
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

from active_damping.systems.arm.model import parse_model

__all__ = ["register_visual_geometry"]


# The mesh files Drake's renderer (RenderEngineVtk) loads.
_RENDERED_MESHES = (".obj", ".gltf", ".glb", ".vtk")


def _renderable(shape):
    extension = getattr(shape, "extension", None)
    return extension is None or extension().lower() in _RENDERED_MESHES


# The visual geometry of each model file (by its path, modification time and packages): a
# sweep's thousand diagrams of one arm parse it once.
_VISUALS = {}


def _visual_geometry(config):
    """The model's visual geometry, read from a parse of the model into a plant of its own: for
    each body's name, (pose in the body, shape, name, illustration, perception) of each visual; a
    link whose visual meshes the camera's renderer cannot load (a URDF's COLLADA .dae) also
    gets its collision shapes, seen by the camera alone."""
    path, packages = config.resolved_model()
    key = (str(path), Path(path).stat().st_mtime_ns, tuple(sorted(
        (name, str(root)) for name, root in packages.items())))
    if key in _VISUALS:
        return _VISUALS[key]
    model = MultibodyPlant(time_step=0.0)
    scene_graph = SceneGraph()
    model.RegisterAsSourceForSceneGraph(scene_graph)
    parser = Parser(model)
    for name, root in packages.items():
        parser.package_map().Add(name, str(root))
    instance = parse_model(parser, path)
    inspector = scene_graph.model_inspector()
    visuals = {}
    for index in model.GetBodyIndices(instance):
        body = model.get_body(index)
        entries, unrendered = [], False
        for geometry in model.GetVisualGeometriesForBody(body):
            shape = inspector.GetShape(geometry)
            perception = inspector.GetPerceptionProperties(geometry)
            if perception is not None and not _renderable(shape):
                unrendered, perception = True, None
            entries.append((inspector.GetPoseInFrame(geometry), shape.Clone(),
                            inspector.GetName(geometry),
                            inspector.GetIllustrationProperties(geometry), perception))
        if unrendered:
            for geometry in model.GetCollisionGeometriesForBody(body):
                perception = PerceptionProperties()
                perception.AddProperty("phong", "diffuse", Rgba(0.85, 0.85, 0.85, 1.0))
                entries.append((inspector.GetPoseInFrame(geometry),
                                inspector.GetShape(geometry).Clone(),
                                f"{inspector.GetName(geometry)}_seen", None, perception))
        visuals[body.name()] = entries
    _VISUALS[key] = visuals
    return visuals


def register_visual_geometry(plant, model_instance, config):
    """Registers the model's visual geometry (its shapes, poses and illustration and perception
    properties, :func:`_visual_geometry`) on the bodies of ``model_instance``. A link whose
    visual meshes the camera's renderer cannot load (a URDF's COLLADA .dae) is seen by the camera
    as its collision shapes instead: meshcat shows its meshes."""
    for body_name, entries in _visual_geometry(config).items():
        target = plant.GetBodyByName(body_name, model_instance)
        for pose, shape, name, illustration, perception in entries:
            visual = GeometryInstance(pose, shape, name)
            if illustration is not None:
                visual.set_illustration_properties(illustration)
            if perception is not None:
                visual.set_perception_properties(perception)
            plant.RegisterVisualGeometry(target, visual)
