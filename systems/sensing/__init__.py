"""Sensing: the force sensor and its tare, the position sensors, the background camera, image
noise, the model-based vision of :mod:`.vision`, and the faults of a real cell."""
