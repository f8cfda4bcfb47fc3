# paper_drake.yaml without rendering, as paper_improved_synthetic.yaml is paper_improved.yaml
# without it: the true box centre (the plant's) sampled every 40 ms with the tracker's noise as
# measured in `paper`.
base: paper_drake
description: paper_drake with a sampled noisy position instead of camera and tracker
sensing:
  measurement:
    type: synthetic
    noise_std: [0.000075, 0.000098, 0.000101]
    axis_correlation: [-0.90, 0.88, -0.92]
