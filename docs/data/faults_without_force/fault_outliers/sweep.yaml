# Tracker outliers: a fraction of frames displaced by 20 mm in a random direction.
# The same sweep with the observer's real-cell options off (the observer before them).
scenario: paper_improved_synthetic
overrides:
  criteria.peak_force: 45.0
  criteria.estimation_rms: 0.0005
  faults.outlier_magnitude: 0.02
  sensing.observer.force_measurement: false
  sensing.observer.estimate_clock_offset: false
  sensing.observer.disturbance_std: null
grid:
  faults.outlier_rate:
  - 0.0
  - 0.02
  - 0.05
  - 0.1
  - 0.2
  - 0.3
  - 0.4
  - 0.6
seeds: 3
