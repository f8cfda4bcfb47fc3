# The paper scenario (paper.yaml) without rendering: the camera and edge tracker are replaced by the
# true workpiece position sampled every 40 ms with Gaussian noise (0.2 mm along the contact normal,
# 0.5 mm across), seen by the observer 40 ms late. For quick experiments and parameter studies.
base: paper
description: The paper scenario with a sampled noisy position instead of camera and tracker
sensing:
  measurement:
    type: synthetic
    noise_std: [0.0005, 0.0005, 0.0002]
