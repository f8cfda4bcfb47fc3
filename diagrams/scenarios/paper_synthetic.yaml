# The paper scenario (paper.yaml) without rendering: the camera and edge tracker are replaced by the
# true workpiece position sampled every 40 ms with white Gaussian noise, seen by the observer 40 ms
# late. For quick experiments and parameter studies.
#
# The noise is the tracker's as measured in `paper` over seeds 0-9 before first contact, where the
# camera alone informs the estimate (benchmarks/proxy_benchmark.py --noise; docs/performance.md):
# in the median 0.075 mm (x), 0.098 mm (y) and 0.101 mm along the normal (z), white (lag-1
# correlation 0.03 along the normal). In contact the tracker's error grows to 0.19 mm with a slow
# part (lag-1 correlation 0.73) that repeats from seed to seed (a bias that depends on the pose,
# not noise); the proxy leaves it out: modelled as a correlated noise of that size
# (noise_correlation: 0.64, 0.16 mm) it makes the residual 1.56-1.96 mm on seeds 0-2, against the
# paper's 0.34-0.77 mm over ten seeds.
base: paper
description: The paper scenario with a sampled noisy position instead of camera and tracker
sensing:
  measurement:
    type: synthetic
    noise_std: [0.000075, 0.000098, 0.000101]
