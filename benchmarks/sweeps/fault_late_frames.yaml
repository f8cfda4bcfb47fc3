# Frames that arrive one camera period late, in order, stamped truly (the frames behind a late one
# wait for it).
scenario: paper_improved_synthetic
overrides:
  # Off-nominal runs are judged with the peak allowed to 45 N and the estimate to 0.5 mm.
  criteria.peak_force: 45.0
  criteria.estimation_rms: 0.0005
grid:
  faults.late_frame_rate: [0.0, 0.05, 0.1, 0.15, 0.2, 0.3, 0.5]
seeds: 3
