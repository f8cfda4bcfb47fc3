# paper_panda.yaml without rendering, as paper_improved_synthetic.yaml is paper_improved.yaml.
base: paper_panda
description: paper_panda with a sampled noisy position instead of camera and tracker
sensing:
  measurement:
    type: synthetic
    noise_std: [0.000075, 0.000098, 0.000101]
    axis_correlation: [-0.90, 0.88, -0.92]
