# Tracker outliers: a fraction of frames displaced by 20 mm in a random direction.
scenario: paper_improved_synthetic
overrides:
  # Off-nominal runs are judged with the peak allowed to 45 N and the estimate to 0.5 mm.
  criteria.peak_force: 45.0
  criteria.estimation_rms: 0.0005
  faults.outlier_magnitude: 0.02
grid:
  faults.outlier_rate: [0.0, 0.02, 0.05, 0.1, 0.2, 0.3, 0.4, 0.6]
seeds: 3
