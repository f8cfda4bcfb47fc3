# paper_panda_drake.yaml without rendering.
base: paper_panda_drake
description: paper_panda_drake with a sampled noisy position instead of camera and tracker
sensing:
  measurement:
    type: synthetic
    noise_std: [0.000075, 0.000098, 0.000101]
    axis_correlation: [-0.90, 0.88, -0.92]
