# The pushes of fault_push.yaml, with the run going on to 8 s: whether the method recovers, judged
# 3.9 s after the push instead of 1.9 s.
# The same sweep with the observer's real-cell options off (the observer before them).
scenario: paper_improved_synthetic
overrides:
  criteria.peak_force: 45.0
  criteria.estimation_rms: 0.0005
  faults.push_time: 4.0
  faults.push_duration: 0.1
  simulation.duration: 8.0
  sensing.observer.force_measurement: false
  sensing.observer.estimate_clock_offset: false
  sensing.observer.disturbance_std: null
grid:
  faults.push_force:
  - -40.0
  - -20.0
  - 20.0
  - 40.0
seeds: 3
