# Every frame's stamp wrong by a constant (s; negative: stamped earlier than captured): the one
# fault a stamp cannot fix.
scenario: paper_improved_synthetic
overrides:
  # Off-nominal runs are judged with the peak allowed to 45 N and the estimate to 0.5 mm.
  criteria.peak_force: 45.0
  criteria.estimation_rms: 0.0005
grid:
  faults.timestamp_offset: [-0.04, -0.02, -0.01, 0.0, 0.01, 0.02, 0.04]
seeds: 3
