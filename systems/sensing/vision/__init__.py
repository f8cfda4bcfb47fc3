"""Vision: the box model, the edge search, the model-based edge tracker, its LeafSystem and its
drawing."""
