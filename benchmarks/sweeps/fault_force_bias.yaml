# A bias on the force sensor (N, added to the measured force); the sensor is tared in free space.
scenario: paper_improved_synthetic
overrides:
  # Off-nominal runs are judged with the peak allowed to 45 N and the estimate to 0.5 mm.
  criteria.peak_force: 45.0
  criteria.estimation_rms: 0.0005
grid:
  faults.force_bias: [-3.0, -2.0, -1.0, -0.5, -0.2, 0.0, 0.2, 0.5, 1.0, 1.5, 2.0, 3.0]
seeds: 3
