# The true capture-to-observer latency, stamped truly (the observer expects 40 ms); 88 and 132 ms
# are two and three times the 44 ms at which the unstamped observer first failed.
# The same sweep with the observer's real-cell options off (the observer before them).
scenario: paper_improved_synthetic
overrides:
  criteria.peak_force: 45.0
  criteria.estimation_rms: 0.0005
  sensing.observer.force_measurement: false
  sensing.observer.estimate_clock_offset: false
  sensing.observer.disturbance_std: null
grid:
  faults.camera_delay:
  - 0.04
  - 0.06
  - 0.08
  - 0.088
  - 0.12
  - 0.132
  - 0.16
  - 0.2
seeds: 3
