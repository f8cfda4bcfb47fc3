# paper_drake_arm.yaml without rendering, as paper_drake_synthetic.yaml is paper_drake.yaml.
base: paper_drake_arm
description: paper_drake_arm with a sampled noisy position instead of camera and tracker
sensing:
  measurement:
    type: synthetic
    noise_std: [0.000075, 0.000098, 0.000101]
    axis_correlation: [-0.90, 0.88, -0.92]
