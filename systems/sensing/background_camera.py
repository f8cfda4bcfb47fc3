"""A colour camera that renders on a background thread while the simulation goes on.

:class:`BackgroundColorCamera` is sampled like a camera behind a zero-order hold: at every capture
instant ``offset + k * period`` a discrete update stores the world pose of every geometry with a
perception role (read from the SceneGraph's query object), and ``color_image`` is the image of the
scene at those stored poses, held until the next capture. The image is therefore a function of the
Context alone, like any Drake output. What is different is when the pixels are made: the update
hands the poses to a worker thread, which renders them with Drake's VTK engine in a private copy of
the scene (its own SceneGraph, RgbdSensor and renderer), while the main thread simulates on. A
consumer that reads ``color_image`` later in the frame period (an edge tracker that runs just before
the next capture, say) finds the frame ready, or waits for it; a consumer that reads it at once just
waits. Either way it gets the same pixels an RgbdSensor in the main diagram would have rendered at
the capture instant.

Two facts make the overlap real: pydrake releases the GIL inside ``Simulator.AdvanceTo``, both in
the main simulation and in the worker's render step, and all of a camera's rendering (its OpenGL
context included) lives on its one worker thread, which an EGL context requires.

The camera can also add the pixel noise of a real sensor (a
:class:`active_damping.systems.sensing.vision.tracker_system.GaussianImageNoise` seeded by the capture time: the same noisy pixels an
ImageNoise behind a capture hold gives). The noise is added by the thread that first reads
``color_image`` of a capture, which leaves the worker to render; as it does not depend on the
pixels, that thread draws it before waiting for a frame that is not ready yet, so that the draw
fills the wait.

Lifetime. Everything the camera holds outside the Context lives here, in the camera: the worker
thread (a one-thread executor) and its renderer are made by the first capture that needs a render
and released by :meth:`BackgroundColorCamera.close`, which lets the frames asked for finish,
releases the renderer on the worker (its OpenGL context belongs to that thread) and ends the
thread; the frames rendered stay readable, and a later capture starts a new worker. A run calls
``close`` when it ends, also when it fails (the built diagram's ``close``, through the scenario's
:class:`Camera`); a camera that is never closed keeps its one idle thread until the process ends.
The last few frames (keyed by their capture) are cached for a Context that is evaluated again,
and :meth:`record_captures` keeps every capture's poses for a bench that renders them again.

The scene copy is made from the perception geometry registered when the camera is constructed;
a capture raises if the scene's set of perception geometries has changed since (geometry added
or removed, or given or stripped of its perception role); changed properties of a geometry that
keeps its role are not seen. Only the rendered colour image is produced (no depth or
labels). One thread evaluates the camera (the simulation's); the worker is its only other user.
"""

import collections
import copy
import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import (
    DepthRange,
    DepthRenderCamera,
    FramePoseVector,
    GeometryFrame,
    GeometryInstance,
    MakeRenderEngineGl,
    MakeRenderEngineVtk,
    PerceptionProperties,
    RenderEngineGlParams,
    RenderEngineVtkParams,
    Role,
    SceneGraph,
)
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ZeroOrderHold
from pydrake.systems.sensors import ImageRgba8U, RgbdSensor

# Frames kept per camera, keyed by the stored capture (the frame being captured, the one being
# read, and a few a re-evaluated Context may still ask for).
_CACHED_FRAMES = 4


class _SceneCopy:
    """The perception geometry of a SceneGraph, as data: one (name, shape, properties) per
    geometry, in the SceneGraph's stable order."""

    def __init__(self, scene_graph):
        inspector = scene_graph.model_inspector()
        self.version = inspector.geometry_version()
        self.geometry_ids = list(inspector.GetAllGeometryIds(Role.kPerception))
        self.entries = [
            (f"{inspector.GetName(geometry_id)}#{index}",
             inspector.GetShape(geometry_id).Clone(),
             PerceptionProperties(inspector.GetPerceptionProperties(geometry_id)))
            for index, geometry_id in enumerate(self.geometry_ids)]


def make_render_engine(params):
    """Drake's render engine for ``params``: RenderEngineVtkParams gives a VTK engine (headless
    through EGL), RenderEngineGlParams a RenderEngineGl (needs an X display; one process cannot
    hold both kinds)."""
    if isinstance(params, RenderEngineGlParams):
        return MakeRenderEngineGl(params)
    if isinstance(params, RenderEngineVtkParams):
        return MakeRenderEngineVtk(params)
    raise ValueError(f"renderer_params must be RenderEngineVtkParams or RenderEngineGlParams, "
                     f"got {type(params).__name__}")


class SceneRenderer:
    """A private diagram that renders a _SceneCopy: SceneGraph (with its renderer) -> RgbdSensor
    -> ZeroOrderHold, advanced by its own Simulator one sample per frame, so that the render happens
    inside ``AdvanceTo`` (C++, without the GIL). Built and used on the worker thread only."""

    def __init__(self, scene, X_WC, color_camera, renderer_params):
        builder = DiagramBuilder()
        scene_graph = builder.AddSystem(SceneGraph())
        scene_graph.AddRenderer(color_camera.core().renderer_name(),
                                make_render_engine(renderer_params))
        source = scene_graph.RegisterSource("background_camera_scene")
        self._geometry_frames = []
        for name, shape, properties in scene.entries:
            frame = scene_graph.RegisterFrame(source, GeometryFrame(name))
            instance = GeometryInstance(RigidTransform(), shape.Clone(), name)
            instance.set_perception_properties(PerceptionProperties(properties))
            scene_graph.RegisterGeometry(source, frame, instance)
            self._geometry_frames.append(frame)
        core = color_camera.core()
        clipping = core.clipping()
        depth_camera = DepthRenderCamera(core, DepthRange(clipping.near() * 1.01,
                                                          clipping.far() * 0.99))
        sensor = builder.AddSystem(RgbdSensor(scene_graph.world_frame_id(), X_WC, color_camera,
                                              depth_camera))
        builder.Connect(scene_graph.get_query_output_port(), sensor.query_object_input_port())
        intrinsics = core.intrinsics()
        self._hold = builder.AddSystem(ZeroOrderHold(
            1.0, AbstractValue.Make(ImageRgba8U(intrinsics.width(), intrinsics.height()))))
        builder.Connect(sensor.color_image_output_port(), self._hold.get_input_port())
        builder.ExportInput(scene_graph.get_source_pose_port(source), "poses")
        self._diagram = builder.Build()
        self._simulator = Simulator(self._diagram)
        self._context = self._simulator.get_mutable_context()
        self._hold_context = self._hold.GetMyContextFromRoot(self._context)
        self._simulator.Initialize()
        self._samples = 0

    def render(self, poses):
        """The colour image of the scene with geometry i at ``poses[i]`` (3x4 [R | p], world)."""
        pose_vector = FramePoseVector()
        for frame, pose in zip(self._geometry_frames, poses):
            pose_vector.set_value(frame, RigidTransform(pose))
        self._diagram.get_input_port(0).FixValue(self._context, pose_vector)
        # The hold samples at integer times; advancing half a period past the next one renders
        # exactly one frame.
        self._simulator.AdvanceTo(self._samples + 0.5, interruptible=False)
        self._samples += 1
        # The hold's state, read without its output port's copy, then copied once into a value
        # of its own (the next frame overwrites the state), with no zero-filled image between.
        return self._hold_context.get_abstract_state(0).Clone().get_value()


class _Frame:
    """One capture: its time, the clean image the worker rendered (a future), and the noisy image,
    made from the clean one when first asked for."""

    def __init__(self, time, clean):
        self.time = time
        self.clean = clean
        self.noisy = None


class BackgroundColorCamera(LeafSystem):
    """A world-fixed colour camera sampled every ``period`` seconds, rendered on a worker thread.

    At ``offset + k * period`` a periodic discrete update stores the capture time and the world
    pose of every perception geometry (12 numbers each, [R | p] row by row; NaN before the first
    capture) and asks the worker thread to render them. ``color_image`` is that frame with the
    noise of the capture time, ``clean_color_image`` the frame without noise (both empty, 0x0,
    before the first capture): evaluating either waits for the worker if the frame is not ready
    yet. The clean
    pixels equal those of an ``RgbdSensor`` with the same camera and renderer parameters rendering
    the main scene at the capture instant; the noisy ones are ``noise.add_noise(clean, t_k)``.
    A capture whose poses equal the previous capture's is not rendered again. A capture raises
    RuntimeError if the scene's perception geometries are no longer those copied at construction;
    reading the image of a capture whose render failed raises the render's error.

    .. pydrake_system::

        name: BackgroundColorCamera
        input_ports:
        - query_object
        output_ports:
        - color_image
        - clean_color_image

    Args:
        scene_graph: the SceneGraph whose perception geometry is seen (registered before this
            camera is constructed); connect its query output to ``query_object``.
        X_WC: camera pose in the world (Drake camera frame: +z forward, +y down).
        color_camera: the ColorRenderCamera (intrinsics, clipping, renderer name).
        period: time between captures [s]; offset: time of the first capture [s].
        noise: a GaussianImageNoise (anything with ``add_noise(image, time)``), or None.
        renderer_params: RenderEngineVtkParams (default: Drake's) or RenderEngineGlParams of the
            worker's renderer (see :func:`make_render_engine`).
    """

    def __init__(self, scene_graph, X_WC, color_camera, period, offset=0.0, noise=None,
                 renderer_params=None):
        super().__init__()
        if not (np.isfinite(period) and period > 0.0):
            raise ValueError(f"period must be positive, got {period!r}")
        if not (np.isfinite(offset) and offset >= 0.0):
            raise ValueError(f"offset must be >= 0, got {offset!r}")
        if noise is not None and not callable(getattr(noise, "add_noise", None)):
            raise ValueError("noise must have an add_noise(image, time) method, or be None")
        self._scene = _SceneCopy(scene_graph)
        if not self._scene.entries:
            raise ValueError("scene_graph has no geometry with a perception role to render")
        self._X_WC = RigidTransform(X_WC)
        self._color_camera = color_camera
        self._noise = noise
        # A noise whose field can be drawn before the pixels exist (GaussianImageNoise's).
        self._draws_field = callable(getattr(noise, "noise_field", None))
        self._renderer_params = renderer_params or RenderEngineVtkParams()
        if not isinstance(self._renderer_params, (RenderEngineVtkParams, RenderEngineGlParams)):
            raise ValueError(f"renderer_params must be RenderEngineVtkParams or "
                             f"RenderEngineGlParams, got {type(renderer_params).__name__}")
        intrinsics = color_camera.core().intrinsics()
        self._size = (intrinsics.width(), intrinsics.height())
        # Touched by the worker thread only.
        self._renderer = None
        self._last_render = (None, None)
        # Touched by the thread that evaluates the system only.
        self._executor = None
        self._frames = collections.OrderedDict()
        self._lock = threading.Lock()
        self._recorded = None

        self._query_object = self.DeclareAbstractInputPort(
            "query_object",
            AbstractValue.Make(scene_graph.get_query_output_port().Allocate().get_value()))
        count = len(self._scene.entries)
        # [capture time, poses].
        self._capture_index = self.DeclareDiscreteState(np.full(1 + 12 * count, np.nan))
        self.DeclarePeriodicDiscreteUpdateEvent(period, offset, self._capture)
        # Publish events run before the discrete updates of the same instant: the render of a
        # capture starts there, so that it goes on while the instant's other work (a deferred
        # tracking of the previous frame, the other updates) runs. The capture itself finds it.
        self.DeclarePeriodicPublishEvent(period, offset, self._start_render)
        state = {self.xd_ticket()}
        self._color_image = self.DeclareAbstractOutputPort(
            "color_image", lambda: AbstractValue.Make(ImageRgba8U()),
            lambda context, output: self._calc_image(context, output, noisy=True),
            prerequisites_of_calc=state)
        self._clean_color_image = self.DeclareAbstractOutputPort(
            "clean_color_image", lambda: AbstractValue.Make(ImageRgba8U()),
            lambda context, output: self._calc_image(context, output, noisy=False),
            prerequisites_of_calc=state)

    def get_query_object_input_port(self):
        return self._query_object

    def get_color_image_output_port(self):
        return self._color_image

    def get_clean_color_image_output_port(self):
        return self._clean_color_image

    def geometry_count(self):
        """How many perception geometries the camera sees (a capture row holds 12 numbers for
        each)."""
        return len(self._scene.entries)

    def frames_held(self):
        """How many frames the camera holds now (asked for or rendered, at most a few)."""
        return len(self._frames)

    def has_worker(self):
        """Whether the worker thread is alive: from the first capture until :meth:`close`."""
        return self._executor is not None

    def record_captures(self):
        """From now on, keeps every capture (time and poses) for :meth:`recorded_captures`: to
        render a run's frames again, one after the other (as ``active-damping bench`` does)."""
        self._recorded = []

    def recorded_captures(self):
        """The captures made since :meth:`record_captures`, in order, as an array of rows
        [time, poses of the perception geometries (12 numbers each)]; None if not recording."""
        if self._recorded is None:
            return None
        return np.array(self._recorded).reshape(-1, 1 + 12 * len(self._scene.entries))

    def make_renderer(self, empty=False):
        """A renderer of this camera's scene for the calling thread, apart from the worker's:
        ``make_renderer().render(poses)`` is the clean image with the perception geometries at
        ``poses`` (n x 3 x 4, [R | p] in the world; a capture row without its time, reshaped).
        With ``empty``, the same camera and renderer over a scene without geometry (``render``
        takes a 0 x 3 x 4 array): what a frame costs whatever it shows.
        Its OpenGL context belongs to the calling thread: use it and drop it there."""
        scene = self._scene
        if empty:
            scene = copy.copy(scene)
            scene.entries = []
        return SceneRenderer(scene, self._X_WC, self._color_camera, self._renderer_params)

    def close(self):
        """Releases the worker thread and its renderer (after the frames already asked for).
        Frames rendered so far stay readable; a later capture starts a new worker."""
        with self._lock:
            executor, self._executor = self._executor, None
        if executor is not None:
            # The renderer's OpenGL context is released on the thread that made it.
            executor.submit(self._release_renderer)
            executor.shutdown(wait=True)

    def _release_renderer(self):
        self._renderer = None
        self._last_render = (None, None)

    def _render(self, poses):
        # Runs on the worker thread, which owns the renderer (and its OpenGL context).
        key, image = self._last_render
        if key == poses.tobytes():
            return image
        try:
            if self._renderer is None:
                self._renderer = SceneRenderer(self._scene, self._X_WC, self._color_camera,
                                           self._renderer_params)
            image = self._renderer.render(poses.reshape(-1, 3, 4))
        except BaseException:
            # A failed step leaves the private simulator in an unknown state: start afresh.
            self._release_renderer()
            raise
        self._last_render = (poses.tobytes(), image)
        return image

    def _frame(self, capture):
        """The _Frame of a stored capture, asking the worker to render it if needed."""
        key = capture.tobytes()
        frame = self._frames.get(key)
        if frame is None:
            with self._lock:
                if self._executor is None:
                    self._executor = ThreadPoolExecutor(max_workers=1,
                                                        thread_name_prefix="background_camera")
                future = self._executor.submit(self._render, capture[1:].copy())
            frame = _Frame(float(capture[0]), future)
            self._frames[key] = frame
            while len(self._frames) > _CACHED_FRAMES:
                self._frames.popitem(last=False)
        return frame

    def _start_render(self, context):
        self._frame(self._capture_row(context))

    def _capture(self, context, discrete_state):
        capture = self._capture_row(context)
        discrete_state.get_mutable_vector(self._capture_index).SetFromVector(capture)
        if self._recorded is not None:
            self._recorded.append(capture)
        self._frame(capture)

    def _capture_row(self, context):
        """[time, poses] of the perception geometry at the context's instant."""
        query_object = self._query_object.Eval(context)
        inspector = query_object.inspector()
        if (not inspector.geometry_version().IsSameAs(self._scene.version, Role.kPerception)
                or inspector.GetAllGeometryIds(Role.kPerception) != self._scene.geometry_ids):
            raise RuntimeError(
                "BackgroundColorCamera: the scene's perception geometry changed after the camera "
                "was made (it renders a copy made then); make the camera after the scene")
        return np.concatenate([[context.get_time()]] + [
            query_object.GetPoseInWorld(geometry_id).GetAsMatrix34().reshape(-1)
            for geometry_id in self._scene.geometry_ids])

    def _calc_image(self, context, output, noisy):
        capture = context.get_discrete_state(self._capture_index).get_value()
        if np.isnan(capture[0]):
            output.set_value(ImageRgba8U())
            return
        frame = self._frame(np.array(capture))
        if not noisy or self._noise is None:
            output.set_value(frame.clean.result())
            return
        if frame.noisy is None:
            field = None
            if self._draws_field and not frame.clean.done():
                # The noise does not depend on the pixels: draw it while the worker renders.
                width, height = self._size
                field = self._noise.noise_field(height, width, frame.time)
            clean = frame.clean.result()
            image = ImageRgba8U(clean.width(), clean.height())
            if field is None:
                image.mutable_data[:] = self._noise.add_noise(clean.data, frame.time)
            else:
                image.mutable_data[:] = self._noise.add_noise(clean.data, frame.time, field=field)
            frame.noisy = image
        output.set_value(frame.noisy)
