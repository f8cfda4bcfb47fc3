# Frames overtaken by the next one: one camera period (and a step) late, stamped truly.
# The same sweep with the observer's real-cell options off (the observer before them).
scenario: paper_improved_synthetic
overrides:
  criteria.peak_force: 45.0
  criteria.estimation_rms: 0.0005
  sensing.observer.force_measurement: false
  sensing.observer.estimate_clock_offset: false
  sensing.observer.disturbance_std: null
grid:
  faults.out_of_order_rate:
  - 0.0
  - 0.05
  - 0.1
  - 0.2
  - 0.3
  - 0.5
seeds: 3
