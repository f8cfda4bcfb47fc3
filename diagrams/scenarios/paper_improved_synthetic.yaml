# paper_improved.yaml without rendering, as paper_synthetic.yaml is paper.yaml without it: the
# camera and edge tracker replaced by the true workpiece position sampled every 40 ms with the
# tracker's noise as measured in `paper` (the same figures as paper_synthetic.yaml, which says how
# they were measured). The sweeps and maps of docs/ run on it.
base: paper_improved
description: The improved scenario with a sampled noisy position instead of camera and tracker
sensing:
  measurement:
    type: synthetic
    noise_std: [0.000075, 0.000098, 0.000101]
    axis_correlation: [-0.90, 0.88, -0.92]
