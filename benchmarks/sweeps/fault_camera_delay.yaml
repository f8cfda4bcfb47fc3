# The true capture-to-observer delay longer than the 40 ms the observer models.
scenario: paper_improved
overrides:
  sensing.measurement: synthetic
grid:
  faults.camera_delay: [0.04, 0.044, 0.048, 0.052, 0.056, 0.06, 0.064, 0.068, 0.072]
seeds: 3
