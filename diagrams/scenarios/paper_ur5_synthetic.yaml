# paper_ur5.yaml without rendering, as paper_panda_synthetic.yaml is paper_panda.yaml.
base: paper_ur5
description: paper_ur5 with a sampled noisy position instead of camera and tracker
sensing:
  measurement:
    type: synthetic
    noise_std: [0.000075, 0.000098, 0.000101]
    axis_correlation: [-0.90, 0.88, -0.92]
