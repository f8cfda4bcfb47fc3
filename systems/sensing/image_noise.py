"""Image noise: seeded Gaussian pixel noise on camera frames, and the LeafSystem that adds it.

``GaussianImageNoise`` is the model, shared by ``ImageNoise`` (a system
between a camera and its consumers) and the camera of
``active_damping.systems.sensing.background_camera``, which adds it to its frames itself; both seed
the noise of a frame by the frame's time.
"""

import cv2
import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageRgba8U


class GaussianImageNoise:
    """Seeded Gaussian noise on the red, green and blue channels of an image.

    Each colour channel of each pixel gets independent N(0, sigma^2) noise
    (grey levels); the sum is rounded and saturated to [0, 255]; alpha is
    copied. The noise of a frame is a function of ``seed`` and the frame's
    time only: the same (image, time) gives the same noisy image, and frames
    at different times get independent noise. (Drawn with OpenCV's generator,
    reseeded for every frame from (seed, time in microseconds), because it is
    several times faster than numpy's for a full frame.)
    """

    def __init__(self, sigma, seed=0):
        if not (np.isfinite(sigma) and sigma >= 0.0):
            raise ValueError("sigma must be finite and >= 0")
        if int(seed) != seed or seed < 0:
            raise ValueError("seed must be a nonnegative integer")
        self.sigma = float(sigma)
        self.seed = int(seed)

    def noise_seed(self, time):
        """The 32-bit generator seed of the frame at ``time`` (s)."""
        micros = int(round(float(time) * 1e6))
        return int(np.random.SeedSequence([self.seed, max(micros, 0)]).generate_state(1)[0]
                   & 0x7FFFFFFF)

    def noise_field(self, height, width, time):
        """The noise of the frame at ``time`` for an image of ``height`` x ``width`` pixels:
        float32, ``height`` x ``3 width`` (the interleaved RGB values), or None when sigma is 0.
        It does not depend on the image: it can be drawn before the image exists."""
        if self.sigma == 0.0:
            return None
        # One single-channel draw over the interleaved RGB values: several
        # times faster in OpenCV than a per-channel draw over RGBA.
        noise = np.empty((height, width * 3), np.float32)
        # OpenCV's generator is per thread: seeding and drawing here do not
        # disturb a draw on another thread.
        cv2.setRNGSeed(self.noise_seed(time))
        cv2.randn(noise, 0.0, self.sigma)
        return noise

    def add_noise(self, image, time, field=None):
        """The noisy copy of an HxWx3 or HxWx4 uint8 array, as at ``time``
        (a fourth channel, alpha, is copied). ``field``: the frame's
        :meth:`noise_field`, if it was drawn already."""
        image = np.ascontiguousarray(image, dtype=np.uint8)
        height, width, channels = image.shape
        if field is None:
            field = self.noise_field(height, width, time)
        if field is None:
            return image.copy()
        if field.shape != (height, width * 3):
            raise ValueError(f"noise field of shape {field.shape} for a {height}x{width} image")
        rgb = cv2.cvtColor(image, cv2.COLOR_RGBA2RGB) if channels == 4 else image
        # Rounds and saturates to uint8.
        noisy = cv2.add(rgb.reshape(height, width * 3), field, dtype=cv2.CV_8U)
        noisy = noisy.reshape(height, width, 3)
        if channels == 3:
            return noisy
        rgba = cv2.cvtColor(noisy, cv2.COLOR_RGB2RGBA)
        rgba[:, :, 3] = image[:, :, 3]
        return rgba


class ImageNoise(LeafSystem):
    """Adds :class:`GaussianImageNoise` to an image: the LeafSystem adapter.

    The noise of the output is that of the context time: re-evaluating a
    context gives the same image, and evaluations at different times get
    independent noise. Behind a sample-and-hold at the capture instants (as
    in ``active_damping.diagrams.scenario.camera``) the time is the capture's.

    .. pydrake_system::

        name: ImageNoise
        input_ports:
        - color_image
        output_ports:
        - color_image
    """

    def __init__(self, sigma, seed=0):
        super().__init__()
        self.model = GaussianImageNoise(sigma, seed)
        model = AbstractValue.Make(ImageRgba8U())
        self._input = self.DeclareAbstractInputPort("color_image", model)
        self._output = self.DeclareAbstractOutputPort(
            "color_image", lambda: AbstractValue.Make(ImageRgba8U()), self._calc,
            prerequisites_of_calc={self.time_ticket(), self._input.ticket()})

    def get_color_image_input_port(self):
        return self._input

    def get_color_image_output_port(self):
        return self._output

    def noise_seed(self, time):
        """The 32-bit generator seed of the frame at ``time`` (s)."""
        return self.model.noise_seed(time)

    def add_noise(self, image, time):
        """The noisy copy of an HxWx3 or HxWx4 uint8 array, as at ``time``."""
        return self.model.add_noise(image, time)

    def _calc(self, context, output):
        image = self._input.Eval(context)
        noisy = ImageRgba8U(image.width(), image.height())
        if image.width() > 0 and image.height() > 0:
            noisy.mutable_data[:] = self.add_noise(image.data, context.get_time())
        output.set_value(noisy)
