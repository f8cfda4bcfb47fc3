# The paper scenario (paper.yaml) without rendering: the camera and edge tracker are replaced by the
# true workpiece position sampled every 40 ms with white Gaussian noise, seen by the observer 40 ms
# late. For quick experiments and parameter studies.
#
# The noise is the tracker's as measured in `paper` over seeds 0-9 before first contact, where the
# camera alone informs the estimate (benchmarks/proxy_benchmark.py --noise; docs/performance.md),
# medians: standard deviations of 0.075 mm (x), 0.098 mm (y) and 0.101 mm (z, the normal), white
# from frame to frame (lag-1 correlation 0.03 along the normal), and strongly correlated across
# the axes (r_xy -0.90, r_xz +0.88, r_yz -0.92: a pose error along the camera's line of sight moves
# all three), so that the three axes together pin the normal to 0.038 mm; the sensor reports that
# full covariance, as the tracker does. In contact the tracker's error grows to 0.19 mm along the
# normal with a slow part (lag-1 correlation 0.73) that repeats from seed to seed (a bias that
# depends on the pose, not noise); the proxy leaves it out.
base: paper
description: The paper scenario with a sampled noisy position instead of camera and tracker
sensing:
  measurement:
    type: synthetic
    noise_std: [0.000075, 0.000098, 0.000101]
    axis_correlation: [-0.90, 0.88, -0.92]
