"""Tests of systems/visualization.py: the contact-force arrow, live and in a Meshcat recording of
the arm (headless Meshcat on a free localhost port)."""

import base64
import re

import msgpack
import numpy as np
import pytest
from pydrake.geometry import Meshcat, MeshcatParams
from pydrake.systems.analysis import Simulator
from pydrake.geometry import MeshcatVisualizer
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput, Sine

from active_damping.diagrams.scenario.arm import ArmConfig, add_arm, set_arm_initial_state
from active_damping.systems.visualization import ContactForceArrow, ToolMarker

NORMAL = np.array([0.0, 0.0, -1.0])
ORIGIN = np.array([1.0, 0.0, 0.4])


@pytest.fixture(scope="module")
def meshcat():
    return Meshcat(MeshcatParams(host="localhost", port=0))


def static_html_commands(html):
    """The Meshcat commands embedded in StaticHtml() (base64 MessagePack data URLs)."""
    blobs = re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", html)
    # Extension values (typed arrays) are kept as their raw payload.
    return [msgpack.unpackb(base64.b64decode(blob), strict_map_key=False,
                            ext_hook=lambda code, data: data) for blob in blobs]


def animation_tracks(html):
    """{path: {track name: [(frame, value), ...]}} from the set_animation command."""
    (command,) = [c for c in static_html_commands(html) if c.get("type") == "set_animation"]
    tracks = {}
    for animation in command["animations"]:
        for track in animation["clip"]["tracks"]:
            keys = [(key["time"], key["value"]) for key in track["keys"]]
            tracks.setdefault(animation["path"], {})[track["name"]] = keys
    return tracks


def test_constructor_rejects_bad_parameters(meshcat):
    with pytest.raises(ValueError, match="scale"):
        ContactForceArrow(meshcat, NORMAL, scale=0.0)
    with pytest.raises(ValueError, match="contact_normal"):
        ContactForceArrow(meshcat, [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="publish_period"):
        ContactForceArrow(meshcat, NORMAL, publish_period=-1.0)


def latest(commands, kind, path, prop=None):
    """The last command of ``kind`` on ``path`` (and ``prop`` for set_property)."""
    found = [c for c in commands if c.get("type") == kind and c.get("path") == path
             and (prop is None or c.get("property") == prop)]
    assert found, (kind, path, prop)
    return found[-1]


def test_arrow_is_drawn_at_the_tip_along_minus_n_and_hidden_at_zero_force(meshcat):
    arrow = ContactForceArrow(meshcat, NORMAL, scale=0.01, path="/test_arrow")
    context = arrow.CreateDefaultContext()
    arrow.get_tool_position_input_port().FixValue(context, [1.0, 0.0, 0.39])
    arrow.get_contact_force_input_port().FixValue(context, [20.0])
    Simulator(arrow, context).Initialize()
    assert meshcat.HasPath("/test_arrow/shaft") and meshcat.HasPath("/test_arrow/head/cone")
    assert arrow.arrow_length(20.0) == pytest.approx(0.2)
    assert arrow.arrow_length(0.0) == 0.0

    commands = static_html_commands(meshcat.StaticHtml())
    latest(commands, "set_object", "/test_arrow/shaft")
    latest(commands, "set_object", "/test_arrow/head/cone")
    # Column-major 4x4: the arrow frame at the tip, its z axis along -n (up, the force on the tool).
    X_WA = np.array(latest(commands, "set_transform", "/test_arrow")["matrix"]).reshape(4, 4).T
    np.testing.assert_allclose(X_WA[:3, 3], [1.0, 0.0, 0.39])
    np.testing.assert_allclose(X_WA[:3, 2], -NORMAL, atol=1e-12)
    head = np.array(latest(commands, "set_transform", "/test_arrow/head")["matrix"]).reshape(4, 4).T
    np.testing.assert_allclose(head[:3, 3], [0.0, 0.0, 0.2])
    shaft_scale = latest(commands, "set_property", "/test_arrow/shaft", "scale")["value"]
    assert shaft_scale[2] == pytest.approx(0.2 - 6 * 0.008)
    assert latest(commands, "set_property", "/test_arrow", "visible")["value"] is True

    arrow.get_contact_force_input_port().FixValue(context, [0.0])
    arrow.ForcedPublish(context)
    commands = static_html_commands(meshcat.StaticHtml())
    assert latest(commands, "set_property", "/test_arrow", "visible")["value"] is False


def test_recording_contains_the_arm_and_the_arrow_animation():
    """A 0.5 s run of the arm with a contact force that switches on and off (30 N half-sines,
    4 Hz): the published recording animates the arm's links and the arrow's pose, length and
    visibility, in step with the simulated tool position."""
    meshcat = Meshcat(MeshcatParams(host="localhost", port=0))
    builder = DiagramBuilder()
    arm = add_arm(builder, ArmConfig(), NORMAL, ORIGIN, -0.02)
    u = builder.AddSystem(Sine(1.0, 2 * np.pi, 0.0, 1))
    builder.Connect(u.get_output_port(0), arm.tool_acceleration)
    force = builder.AddSystem(Sine(30.0, 8 * np.pi, 0.0, 1))
    clipped = builder.AddSystem(Saturation1D())
    builder.Connect(force.get_output_port(0), clipped.get_input_port())
    builder.Connect(clipped.get_output_port(), arm.contact_force)
    builder.Connect(clipped.get_output_port(), arm.measured_force)
    target = builder.AddSystem(ConstantVectorSource(ORIGIN))
    builder.Connect(target.get_output_port(), arm.surface_target)
    visualizer = MeshcatVisualizer.AddToBuilder(builder, arm.scene_graph, meshcat)
    arrow = builder.AddSystem(ContactForceArrow(meshcat, NORMAL, scale=0.01))
    builder.Connect(clipped.get_output_port(), arrow.get_contact_force_input_port())
    builder.Connect(arm.tool_position, arrow.get_tool_position_input_port())
    position_log = LogVectorOutput(arm.tool_position, builder, 1 / 64)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    set_arm_initial_state(arm, context, -0.02)

    visualizer.StartRecording()
    Simulator(diagram, context).AdvanceTo(0.5)
    visualizer.StopRecording()
    visualizer.PublishRecording()
    html = meshcat.StaticHtml()
    tracks = animation_tracks(html)

    arm_paths = [p for p in tracks if p.startswith("/drake/visualizer/arm/")]
    assert {p.rsplit("/", 1)[-1] for p in arm_paths} >= {"link1", "link2", "link3"}
    for path in arm_paths:
        assert len(tracks[path][".position"]) >= 30

    visible = dict(tracks["/contact_force"][".visible"])
    assert True in visible.values() and False in visible.values()
    lengths = [value[2] for _, value in tracks["/contact_force/shaft"][".scale"]]
    assert max(lengths) == pytest.approx(0.3 - 6 * 0.008, rel=0.05)
    assert min(lengths) < 0.5 * max(lengths)
    # The arrow's keyframes follow the tool tip (frames at 64 fps).
    log = position_log.FindLog(context)
    times, positions = log.sample_times(), log.data()
    for frame, value in tracks["/contact_force"][".position"]:
        k = int(np.argmin(np.abs(times - frame / 64)))
        np.testing.assert_allclose(value, positions[:, k], atol=1e-3)
    # The force is off for t in (0.125, 0.25) and on just after 0.25 s.
    assert visible[int(0.19 * 64)] is False
    assert visible[int(0.30 * 64)] is True


class Saturation1D(LeafSystem):
    """max(input, 0), for a contact-force profile."""

    def __init__(self):
        super().__init__()
        self._input = self.DeclareVectorInputPort("input", 1)
        self.DeclareVectorOutputPort("output", 1, self._calc)

    def _calc(self, context, output):
        output.SetFromVector([max(self._input.Eval(context)[0], 0.0)])


def test_the_tool_marker_puts_its_sphere_on_the_tool_tip():
    """ToolMarker: tool_position = surface_origin + n z3, and the sphere's centre one radius back
    along n, so that its lowest point is the tip; its parameters are checked."""
    from pydrake.geometry import Role, SceneGraph
    scene_graph = SceneGraph()
    marker = ToolMarker(scene_graph, contact_normal=(0.0, 0.0, -1.0),
                        surface_origin=(1.0, 0.0, 0.4), radius=0.02)
    assert len(scene_graph.model_inspector().GetAllGeometryIds(Role.kIllustration)) == 1
    context = marker.CreateDefaultContext()
    for z3 in (-0.05, 0.0, 0.003):
        marker.get_tool_state_input_port().FixValue(context, [z3, 0.1])
        tip = marker.get_tool_position_output_port().Eval(context)
        np.testing.assert_allclose(tip, [1.0, 0.0, 0.4 - z3], atol=1e-15)
        poses = marker.get_geometry_pose_output_port().Eval(context)
        (frame,) = poses.ids()
        np.testing.assert_allclose(poses.value(frame).translation(), [1.0, 0.0, 0.42 - z3],
                                   atol=1e-15)
    with pytest.raises(ValueError, match="contact_normal"):
        ToolMarker(SceneGraph(), contact_normal=(0.0, 0.0, -2.0))
    with pytest.raises(ValueError, match="radius"):
        ToolMarker(SceneGraph(), radius=0.0)
