# Every frame's stamp wrong by a constant (s; negative: stamped earlier than captured): the one
# fault a stamp cannot fix.
# The same sweep with the observer's real-cell options off (the observer before them).
scenario: paper_improved_synthetic
overrides:
  criteria.peak_force: 45.0
  criteria.estimation_rms: 0.0005
  sensing.observer.force_measurement: false
  sensing.observer.estimate_clock_offset: false
  sensing.observer.disturbance_std: null
grid:
  faults.timestamp_offset:
  - -0.04
  - -0.02
  - -0.01
  - 0.0
  - 0.01
  - 0.02
  - 0.04
seeds: 3
