# Lost camera frames.
scenario: paper_improved_synthetic
overrides:
  # Off-nominal runs are judged with the peak allowed to 45 N and the estimate to 0.5 mm.
  criteria.peak_force: 45.0
  criteria.estimation_rms: 0.0005
grid:
  faults.frame_drop_rate: [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0]
seeds: 3
