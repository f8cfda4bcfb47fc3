# Breaking point of the method (paper_improved, synthetic measurement) under lost camera frames.
scenario: paper_improved
overrides:
  sensing.measurement: synthetic
grid:
  faults.frame_drop_rate: [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9]
seeds: 3
