scenario: paper_improved
overrides:
  sensing.measurement: synthetic
  criteria.peak_force: 45.0
  criteria.estimation_rms: 0.0005
grid:
  faults.camera_delay: [0.04, 0.044, 0.048, 0.056, 0.06, 0.072]
seeds: 3
