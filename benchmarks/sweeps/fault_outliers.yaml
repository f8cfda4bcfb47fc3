# Tracker outliers: a fraction of frames displaced by 20 mm in a random direction.
scenario: paper_improved
overrides:
  sensing.measurement: synthetic
  faults.outlier_magnitude: 0.02
grid:
  faults.outlier_rate: [0.0, 0.02, 0.05, 0.1, 0.2, 0.3]
seeds: 3
