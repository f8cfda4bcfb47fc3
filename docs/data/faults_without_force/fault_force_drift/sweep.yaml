# A force sensor that drifts (N/s from t = 0, on top of a 2 N bias); the tare fits the offset and
# its rate in free space.
# The same sweep with the observer's real-cell options off (the observer before them).
scenario: paper_improved_synthetic
overrides:
  criteria.peak_force: 45.0
  criteria.estimation_rms: 0.0005
  faults.force_bias: 2.0
  sensing.observer.force_measurement: false
  sensing.observer.estimate_clock_offset: false
  sensing.observer.disturbance_std: null
grid:
  faults.force_drift:
  - -0.3
  - -0.2
  - -0.1
  - -0.05
  - 0.0
  - 0.05
  - 0.1
  - 0.2
  - 0.3
seeds: 3
