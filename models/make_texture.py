"""Regenerates models/workpiece_texture.png, the texture of the 0.4 m workpiece cube.

Every face of the cube shows the whole image. The texture is a genuine one (a
mottled pattern with sharp-edged patches and strokes, so an edge tracker meets
texture edges inside the faces), framed by a plain band along the border so the
face borders stay clear. The output is a pure function of SEED.

Run: python models/make_texture.py [output.png]
"""

import pathlib
import sys

import cv2
import numpy as np

SEED = 20260513
SIZE = 256
# Width of the plain band along each face border, as a fraction of the face.
BORDER_FRACTION = 0.06
BASE_RGB = np.array([196.0, 132.0, 72.0])


def make_texture(size=SIZE, seed=SEED):
    """Returns the texture as a size x size x 3 uint8 RGB array."""
    rng = np.random.default_rng(seed)
    # Mottling: a smooth random field at two scales, ~ +-12 grey levels.
    field = np.zeros((size, size))
    for cells, amplitude in ((8, 10.0), (32, 5.0)):
        coarse = rng.standard_normal((cells, cells))
        field += amplitude * cv2.resize(coarse, (size, size),
                                        interpolation=cv2.INTER_CUBIC)
    image = BASE_RGB[None, None, :] + field[:, :, None] * np.array([1.0, 0.8, 0.6])
    # Sharp-edged patches: thresholded smooth noise, a darker and a lighter set.
    blobs = cv2.resize(rng.standard_normal((6, 6)), (size, size),
                       interpolation=cv2.INTER_CUBIC)
    image[blobs > 0.9] -= np.array([45.0, 35.0, 20.0])
    image[blobs < -1.0] += np.array([30.0, 30.0, 25.0])
    # Strokes: short straight dark lines at random angles (texture edges that
    # look like model edges locally).
    canvas = np.zeros((size, size), np.float32)
    for _ in range(14):
        x0, y0 = rng.uniform(0.15, 0.85, 2) * size
        angle = rng.uniform(0.0, np.pi)
        length = rng.uniform(0.08, 0.25) * size
        x1 = x0 + length * np.cos(angle)
        y1 = y0 + length * np.sin(angle)
        cv2.line(canvas, (int(x0), int(y0)), (int(x1), int(y1)), 1.0,
                 thickness=int(rng.integers(1, 4)), lineType=cv2.LINE_AA)
    image -= canvas[:, :, None] * np.array([70.0, 55.0, 35.0])
    # Plain band along the border of the face.
    band = int(round(BORDER_FRACTION * size))
    mask = np.zeros((size, size), bool)
    mask[:band, :] = mask[-band:, :] = True
    mask[:, :band] = mask[:, -band:] = True
    image[mask] = BASE_RGB
    return np.clip(np.rint(image), 0, 255).astype(np.uint8)


def main(argv):
    output = (pathlib.Path(argv[1]) if len(argv) > 1 else
              pathlib.Path(__file__).with_name("workpiece_texture.png"))
    rgb = make_texture()
    if not cv2.imwrite(str(output), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)):
        raise RuntimeError(f"could not write {output}")
    print(f"wrote {output} ({rgb.shape[1]}x{rgb.shape[0]})")


if __name__ == "__main__":
    main(sys.argv)
