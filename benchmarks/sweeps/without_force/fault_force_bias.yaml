# A bias on the force sensor (N, added to the measured force); the sensor is tared in free space.
# The same sweep with the observer's real-cell options off (the observer before them).
scenario: paper_improved_synthetic
overrides:
  criteria.peak_force: 45.0
  criteria.estimation_rms: 0.0005
  sensing.observer.force_measurement: false
  sensing.observer.estimate_clock_offset: false
  sensing.observer.disturbance_std: null
grid:
  faults.force_bias:
  - -3.0
  - -2.0
  - -1.0
  - -0.5
  - -0.2
  - 0.0
  - 0.2
  - 0.5
  - 1.0
  - 1.5
  - 2.0
  - 3.0
seeds: 3
