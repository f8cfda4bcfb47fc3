"""Tests of systems/sensing/image_noise.py: ImageNoise on Drake images and on plain arrays."""

import numpy as np
import pytest
from pydrake.systems.sensors import ImageRgba8U

from active_damping.systems.sensing.image_noise import GaussianImageNoise, ImageNoise


def _grey_image(level=128):
    image = ImageRgba8U(64, 48)
    image.mutable_data[:] = level
    image.mutable_data[:, :, 3] = 255
    return image


def test_image_noise_is_deterministic_and_changes_between_frames():
    noise = ImageNoise(sigma=8.0, seed=3)
    context = noise.CreateDefaultContext()
    noise.get_color_image_input_port().FixValue(context, _grey_image())
    context.SetTime(0.04)
    first = noise.get_color_image_output_port().Eval(context).data.copy()
    context.SetTime(0.04)  # invalidates the cache: recomputed, not just re-read
    again = noise.get_color_image_output_port().Eval(context).data.copy()
    np.testing.assert_array_equal(first, again)
    other_context = noise.CreateDefaultContext()
    noise.get_color_image_input_port().FixValue(other_context, _grey_image())
    other_context.SetTime(0.04)
    np.testing.assert_array_equal(
        first, noise.get_color_image_output_port().Eval(other_context).data)
    context.SetTime(0.08)
    later = noise.get_color_image_output_port().Eval(context).data
    assert np.count_nonzero(later != first) > 0.5 * first.size
    rgb = first[:, :, :3].astype(float)
    assert abs(rgb.mean() - 128.0) < 1.0
    assert 7.0 < rgb.std() < 9.0
    np.testing.assert_array_equal(first[:, :, 3], 255)
    # Another seed gives another image.
    other = ImageNoise(sigma=8.0, seed=4)
    other_context = other.CreateDefaultContext()
    other.get_color_image_input_port().FixValue(other_context, _grey_image())
    other_context.SetTime(0.04)
    assert np.any(other.get_color_image_output_port().Eval(other_context).data != first)


def test_image_noise_zero_sigma_and_saturation():
    clean = ImageNoise(sigma=0.0, seed=1)
    context = clean.CreateDefaultContext()
    clean.get_color_image_input_port().FixValue(context, _grey_image(250))
    np.testing.assert_array_equal(clean.get_color_image_output_port().Eval(context).data,
                                  _grey_image(250).data)
    noisy = ImageNoise(sigma=20.0, seed=1)
    context = noisy.CreateDefaultContext()
    noisy.get_color_image_input_port().FixValue(context, _grey_image(250))
    data = noisy.get_color_image_output_port().Eval(context).data
    assert data.max() == 255 and data.dtype == np.uint8
    with pytest.raises(ValueError, match="sigma"):
        ImageNoise(sigma=-1.0)
    with pytest.raises(ValueError, match="seed"):
        ImageNoise(sigma=1.0, seed=-2)


def test_image_noise_on_plain_rgb_arrays():
    noise = ImageNoise(sigma=5.0, seed=0)
    rgb = np.full((40, 50, 3), 90, np.uint8)
    first = noise.add_noise(rgb, 0.12)
    np.testing.assert_array_equal(first, noise.add_noise(rgb, 0.12))
    assert first.shape == rgb.shape and 4.0 < first.astype(float).std() < 6.0


def test_noise_field_drawn_ahead_gives_the_same_noisy_image():
    """The field of a frame does not depend on the pixels: drawn before the image (as the
    background camera does while it waits for a render), it gives the same noisy image."""
    model = GaussianImageNoise(sigma=8.0, seed=3)
    image = np.random.default_rng(0).integers(0, 256, (48, 64, 4), dtype=np.uint8)
    field = model.noise_field(48, 64, 0.04)
    assert field.shape == (48, 64 * 3) and field.dtype == np.float32
    np.testing.assert_array_equal(model.add_noise(image, 0.04, field=field),
                                  model.add_noise(image, 0.04))
    # Another frame's field is another draw.
    assert not np.array_equal(field, model.noise_field(48, 64, 0.08))
    with pytest.raises(ValueError, match="noise field of shape"):
        model.add_noise(image, 0.04, field=model.noise_field(48, 32, 0.04))
    assert GaussianImageNoise(sigma=0.0).noise_field(48, 64, 0.04) is None
