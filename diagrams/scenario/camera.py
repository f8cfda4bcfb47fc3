"""The camera of the paper scenario: a VTK-rendered RGB camera sampled at capture times, with noise.

``add_camera`` adds to a DiagramBuilder one of two arrangements (``CameraConfig.rendering``)::

    background:  SceneGraph ─► BackgroundColorCamera (render + GaussianImageNoise) ─► color_image
    inline:      SceneGraph ─► RgbdSensor (colour only) ─► ImageNoise ─► ZeroOrderHold ─► color_image

Both capture every ``period`` seconds (at ``offset + k * period``), hold the
frame until the next capture, and give the same pixels, clean and noisy (the
noise is seeded by the capture time in both). ``inline`` renders in the main
thread when the hold samples, so the simulation waits for every frame;
``background`` stores the scene's poses at the capture and renders them, and
adds the noise, on a worker thread while the simulation goes on (see
:mod:`active_damping.systems.sensing.background_camera`), so a consumer that reads the frame later in
the period (the paper's edge tracker, just before the next capture) overlaps
rendering with simulation. The depth and label images are never rendered.

``make_tracker`` builds the :class:`active_damping.systems.sensing.vision.tracker_system.BoxEdgeTracker` whose camera
model (intrinsics, X_WC) is exactly the rendering camera's.
"""

import dataclasses
import os
import re
import typing
from dataclasses import dataclass, field
from functools import partial

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import (
    ClippingRange,
    ColorRenderCamera,
    DepthRange,
    DepthRenderCamera,
    RenderCameraCore,
    RenderEngineGlParams,
    RenderEngineVtkParams,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.primitives import ZeroOrderHold
from pydrake.systems.sensors import CameraInfo, ImageRgba8U, RgbdSensor

from active_damping.systems.sensing.background_camera import BackgroundColorCamera, make_render_engine
from active_damping.systems.parameters import ParameterError
from active_damping.systems.sensing.vision.tracker_system import BoxEdgeTracker, GaussianImageNoise, ImageNoise


RENDERINGS = ("background", "inline")
RENDERERS = ("vtk", "gl")
TEXTURE_FILTERINGS = ("linear", "nearest")


@dataclass
class CameraConfig:
    """The camera: image size, field of view, pose, sampling and image noise.

    The camera sits at ``distance`` from ``target`` in the direction given by
    ``azimuth`` (from the world +x axis, about +z) and ``elevation`` (above
    the horizontal plane), looking at ``target`` with the image's "up" along
    world +z. The default sees the top face and two side faces of the box at
    [1, 0, 0.2] and the region above it where the tool works, from the
    (+x, -y) side of the arm's x-z plane.
    """

    width: int = 640
    height: int = 480
    # Vertical field of view (rad); fx = fy = height / 2 / tan(fov_y / 2).
    fov_y: float = float(np.deg2rad(45.0))
    target: list[float] = field(default_factory=partial(list, (1.0, 0.0, 0.3)))
    distance: float = 1.5
    azimuth: float = float(np.deg2rad(-60.0))
    elevation: float = float(np.deg2rad(35.0))
    # Capture period and time of the first capture (s).
    period: float = 0.04
    offset: float = 0.0
    # Standard deviation of the Gaussian pixel noise, in grey levels (0-255).
    noise_sigma: float = 8.0
    # The image noise's seed; None: derived from the scenario's seed (the usual case).
    seed: typing.Optional[int] = None
    near: float = 0.05
    far: float = 20.0
    renderer_name: str = "camera_vtk"
    # "background" (render on a worker thread) or "inline" (an RgbdSensor in the diagram).
    rendering: str = "background"
    # How Mesa's software rasteriser (llvmpipe, the headless default) filters textures: "nearest"
    # (nearest texel: aliased edges and texture, about 35% less CPU per frame: 33 against 52 ms
    # for the paper's 640x480 scene on one core) or "linear" (bilinear, what VTK asks for; its
    # FXAA pass then smooths the edges). One setting per process, read when the first renderer
    # starts; GPU drivers ignore it. See ``configure_texture_filtering``.
    texture_filtering: str = "nearest"
    # Drake's render engine: "vtk" (RenderEngineVtk, headless through EGL: the default, needs
    # nothing) or "gl" (RenderEngineGl, an option where an X display exists, e.g. under
    # xvfb-run; measured there: 7.0-7.5 against 9.0-10.5 ms a frame for the paper's scene).
    # Both put the principal point where tracker_intrinsics says. One kind per process.
    renderer: str = "vtk"

    def validate(self):
        """Raises ParameterError naming the first invalid field."""
        if int(self.width) != self.width or self.width < 16:
            raise ParameterError("width", "must be an integer >= 16")
        if int(self.height) != self.height or self.height < 16:
            raise ParameterError("height", "must be an integer >= 16")
        if not 0.0 < self.fov_y < np.pi:
            raise ParameterError("fov_y", "must be in (0, pi)")
        if np.asarray(self.target, dtype=float).shape != (3,):
            raise ParameterError("target", "must be a 3-vector")
        if not self.distance > 0.0:
            raise ParameterError("distance", "must be positive")
        if not abs(self.elevation) < 0.5 * np.pi - 1e-3:
            raise ParameterError("elevation", "must be in (-pi/2, pi/2)")
        if not self.period > 0.0:
            raise ParameterError("period", "must be positive")
        if not self.offset >= 0.0:
            raise ParameterError("offset", "must be >= 0")
        if not self.noise_sigma >= 0.0:
            raise ParameterError("noise_sigma", "must be >= 0")
        if not 0.0 < self.near < self.far:
            raise ParameterError("near", "must be positive and less than far")
        if self.rendering not in RENDERINGS:
            raise ParameterError("rendering", f"must be one of {', '.join(RENDERINGS)}, got "
                             f"{self.rendering!r}")
        if self.renderer not in RENDERERS:
            raise ParameterError("renderer", f"must be one of {', '.join(RENDERERS)}, got "
                                 f"{self.renderer!r}")
        if self.renderer == "gl" and not os.environ.get("DISPLAY"):
            raise ParameterError("renderer", "'gl' (Drake's RenderEngineGl) needs an X display "
                                 "and DISPLAY is not set: run under xvfb-run, or use 'vtk'")
        if self.texture_filtering not in TEXTURE_FILTERINGS:
            raise ParameterError("texture_filtering", f"must be one of {', '.join(TEXTURE_FILTERINGS)}, "
                             f"got {self.texture_filtering!r}")
        return self

    def renderer_params(self):
        """The render engine's parameters: RenderEngineVtkParams or RenderEngineGlParams
        (Drake's defaults) for ``renderer``."""
        return RenderEngineGlParams() if self.renderer == "gl" else RenderEngineVtkParams()

    def position(self):
        """World position of the camera (m)."""
        direction = np.array([
            np.cos(self.elevation) * np.cos(self.azimuth),
            np.cos(self.elevation) * np.sin(self.azimuth),
            np.sin(self.elevation)])
        return np.asarray(self.target, dtype=float) + self.distance * direction

    def X_WC(self):
        """Pose of the camera frame in the world (Drake convention: +z forward,
        +x right, +y down in the image)."""
        return look_at(self.position(), self.target)

    def camera_info(self):
        """Intrinsics (pixel centres at integer coordinates)."""
        return CameraInfo(int(self.width), int(self.height), float(self.fov_y))

    def replace(self, **changes):
        return dataclasses.replace(self, **changes)


def look_at(position, target, up=(0.0, 0.0, 1.0)):
    """Camera pose X_WC at ``position`` looking at ``target`` with image-up
    along ``up`` (Drake camera frame: +z forward, +y down)."""
    position = np.asarray(position, dtype=float)
    z_axis = np.asarray(target, dtype=float) - position
    z_axis /= np.linalg.norm(z_axis)
    up = np.asarray(up, dtype=float)
    y_axis = -(up - np.dot(up, z_axis) * z_axis)
    norm = np.linalg.norm(y_axis)
    if norm < 1e-9:
        raise ValueError("up must not be parallel to the viewing direction")
    y_axis /= norm
    x_axis = np.cross(y_axis, z_axis)
    R_WC = RotationMatrix(np.column_stack([x_axis, y_axis, z_axis]))
    return RigidTransform(R_WC, position)


_texture_filtering_in_use = None


def lp_perf_for(lp_perf, texture_filtering):
    """The value of Mesa's ``LP_PERF`` (None: unset) that gives ``texture_filtering`` on top of
    the current value ``lp_perf``: ``no_linear`` added for "nearest", taken away for "linear",
    the other flags kept (Mesa splits its flag lists at any character that cannot be part of a
    flag name); ValueError for "linear" under ``all``, which forces nearest filtering."""
    flags = [flag for flag in re.split(r"[^A-Za-z0-9_]+", lp_perf or "") if flag]
    if texture_filtering == "linear" and "all" in flags:
        raise ValueError("texture_filtering: 'linear' asked for, but LP_PERF=all in the "
                         "environment forces nearest filtering")
    flags = [flag for flag in flags if flag != "no_linear"]
    if texture_filtering == "nearest" and "all" not in flags:
        flags.append("no_linear")
    return ",".join(flags) if flags else None


def configure_texture_filtering(texture_filtering):
    """Sets how Mesa's llvmpipe filters textures: ``LP_PERF`` gets ``no_linear`` for "nearest"
    and loses it for "linear" (other flags are kept).

    Mesa reads ``LP_PERF`` when it starts its screen, that is when a renderer starts while no
    other renderer of the process is alive. So this must run before the process's first renderer:
    ``add_camera`` calls it before making its camera, and the first call decides for the process
    (a later call with the other setting raises ValueError), so that every camera this toolkit
    makes in a process renders alike. A renderer that other code started before keeps the
    environment of its time. GPU drivers ignore ``LP_PERF``.
    """
    global _texture_filtering_in_use
    if texture_filtering not in TEXTURE_FILTERINGS:
        raise ValueError(f"texture_filtering must be one of {', '.join(TEXTURE_FILTERINGS)}, got "
                         f"{texture_filtering!r}")
    if _texture_filtering_in_use is not None:
        if texture_filtering != _texture_filtering_in_use:
            raise ValueError(
                f"texture_filtering: this process already renders with "
                f"{_texture_filtering_in_use!r} (the software rasteriser reads it once); run "
                f"{texture_filtering!r} in a new process")
        return
    value = lp_perf_for(os.environ.get("LP_PERF"), texture_filtering)
    if value is None:
        os.environ.pop("LP_PERF", None)
    else:
        os.environ["LP_PERF"] = value
    _texture_filtering_in_use = texture_filtering


@dataclass
class Camera:
    """What ``add_camera`` returns: the systems it added and the camera model.

    ``sensor`` is the BackgroundColorCamera or the RgbdSensor. ``noise`` is the ImageNoise system
    and ``hold`` the capture hold of the inline arrangement; in the background one ``noise`` is
    the camera's GaussianImageNoise model and ``hold`` is None (the camera holds its frame).
    """

    config: CameraConfig
    sensor: object
    noise: object
    hold: object
    X_WC: RigidTransform
    camera_info: CameraInfo

    def get_color_image_output_port(self):
        """The noisy colour image of the last capture (ImageRgba8U)."""
        if self.hold is None:
            return self.sensor.GetOutputPort("color_image")
        return self.hold.get_output_port()

    def get_clean_color_image_output_port(self):
        """The noise-free image: in the background arrangement, the frame of the last capture; in
        the inline one, a render of the current scene."""
        if self.hold is None:
            return self.sensor.get_clean_color_image_output_port()
        return self.sensor.color_image_output_port()

    def close(self):
        """Releases what the camera holds outside the Context (see
        :mod:`active_damping.systems.sensing.background_camera`: its worker and renderer); the
        inline arrangement holds nothing."""
        if isinstance(self.sensor, BackgroundColorCamera):
            self.sensor.close()


def add_camera(builder, scene_graph, config=None, name="camera", seed=0):
    """Adds the camera with its image noise (inline: and the capture hold) to ``builder``; returns
    a :class:`Camera`.

    The camera is fixed in the world. In the background arrangement it sees the perception
    geometry registered in ``scene_graph`` so far (add it after the scene) and renders with a
    renderer of its own (``config.renderer``), with Drake's default parameters; the inline one
    adds such a renderer to
    ``scene_graph`` unless one named ``config.renderer_name`` is there already (then that one,
    with its parameters, renders) and renders only when the hold samples.

    Headless VTK renders through EGL on Mesa's llvmpipe, which rasterises on
    one thread unless ``LP_NUM_THREADS`` says otherwise; unless it is set
    already, it is set here to one more than the number of CPUs before the
    first renderer is made (measured on 2 cores: a 640x480 colour frame takes
    35 ms on one thread, 20 ms on two; with the background camera sharing the
    cores with the simulation, three threads finish the paper scenario about
    2% sooner than two).
    ``config.texture_filtering`` goes through :func:`configure_texture_filtering`.
    """
    config = (config or CameraConfig()).validate()
    noise_seed = seed if config.seed is None else config.seed
    os.environ.setdefault("LP_NUM_THREADS", str((os.cpu_count() or 1) + 1))
    configure_texture_filtering(config.texture_filtering)
    info = config.camera_info()
    core = RenderCameraCore(config.renderer_name, info,
                            ClippingRange(config.near, config.far), RigidTransform())
    color_camera = ColorRenderCamera(core, False)
    X_WC = config.X_WC()
    if config.rendering == "background":
        noise = GaussianImageNoise(config.noise_sigma, noise_seed)
        sensor = builder.AddNamedSystem(f"{name}_sensor", BackgroundColorCamera(
            scene_graph, X_WC, color_camera, config.period, config.offset, noise=noise,
            renderer_params=config.renderer_params()))
        builder.Connect(scene_graph.get_query_output_port(), sensor.GetInputPort("query_object"))
        return Camera(config=config, sensor=sensor, noise=noise, hold=None, X_WC=X_WC,
                      camera_info=info)
    noise = builder.AddNamedSystem(
        f"{name}_noise", ImageNoise(config.noise_sigma, noise_seed))
    if not scene_graph.HasRenderer(config.renderer_name):
        scene_graph.AddRenderer(config.renderer_name,
                                make_render_engine(config.renderer_params()))
    depth_camera = DepthRenderCamera(core, DepthRange(config.near * 1.01, config.far * 0.99))
    sensor = builder.AddNamedSystem(
        f"{name}_sensor",
        RgbdSensor(scene_graph.world_frame_id(), X_WC, color_camera, depth_camera))
    builder.Connect(scene_graph.get_query_output_port(), sensor.query_object_input_port())
    builder.Connect(sensor.color_image_output_port(), noise.GetInputPort("color_image"))
    hold = builder.AddNamedSystem(
        f"{name}_hold",
        ZeroOrderHold(config.period,
                      AbstractValue.Make(ImageRgba8U(int(config.width), int(config.height))),
                      config.offset))
    builder.Connect(noise.GetOutputPort("color_image"), hold.get_input_port())
    return Camera(config=config, sensor=sensor, noise=noise, hold=hold, X_WC=X_WC,
                  camera_info=info)


# Where Drake 1.51's RenderEngineVtk actually puts the principal point, in
# pixel-centre coordinates, relative to CameraInfo's (center_x, center_y):
# half a pixel up and to the left (measured: tracking clean renders with the
# CameraInfo values is biased by ~1.5 mm at 1.5 m, with this offset by
# < 0.1 mm; tests/test_camera.py checks it). RenderEngineGl renders the same
# (measured under xvfb-run: 0.08-0.12 mm with this offset, 1.8 mm without).
RENDER_PRINCIPAL_POINT_OFFSET = (-0.5, -0.5)


def tracker_intrinsics(config=None):
    """(fx, fy, cx, cy) of the rendered images, pixel centres at integers."""
    config = (config or CameraConfig()).validate()
    info = config.camera_info()
    return (info.focal_x(), info.focal_y(),
            info.center_x() + RENDER_PRINCIPAL_POINT_OFFSET[0],
            info.center_y() + RENDER_PRINCIPAL_POINT_OFFSET[1])


def make_tracker(config=None, box_size=0.4, R_WB=None, X_WC=None, **tracker_options):
    """The BoxEdgeTracker for images of this camera (same intrinsics, as
    rendered, and X_WC unless ``X_WC`` gives the pose the tracker is to believe)."""
    config = (config or CameraConfig()).validate()
    fx, fy, cx, cy = tracker_intrinsics(config)
    return BoxEdgeTracker(
        width=int(config.width), height=int(config.height),
        fx=fx, fy=fy, cx=cx, cy=cy,
        X_WC=(config.X_WC() if X_WC is None else X_WC).GetAsMatrix4(),
        box_size=box_size,
        R_WB=None if R_WB is None else np.asarray(
            R_WB.matrix() if isinstance(R_WB, RotationMatrix) else R_WB, dtype=float),
        **tracker_options)
