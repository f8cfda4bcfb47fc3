# paper_drake_offset.yaml without rendering (the plant's true box centre sampled every 40 ms with the
# tracker's noise as measured in `paper`, as paper_drake_synthetic.yaml).
base: paper_drake_offset
description: paper_drake_offset with a sampled noisy position instead of camera and tracker
sensing:
  measurement:
    type: synthetic
    noise_std: [0.000075, 0.000098, 0.000101]
    axis_correlation: [-0.90, 0.88, -0.92]
