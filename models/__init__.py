"""The model files: the arm's SDF and the workpiece's texture (``make_texture.py`` draws it)."""

from pathlib import Path

# The folder of the model files, in a checkout and in an installed package alike.
MODELS = Path(__file__).resolve().parent
