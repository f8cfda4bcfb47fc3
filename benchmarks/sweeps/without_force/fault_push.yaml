# A push on the workpiece along the contact normal (N; positive: away from the tool), 0.1 s from
# t = 4 s.
# The same sweep with the observer's real-cell options off (the observer before them).
scenario: paper_improved_synthetic
overrides:
  criteria.peak_force: 45.0
  criteria.estimation_rms: 0.0005
  faults.push_time: 4.0
  faults.push_duration: 0.1
  sensing.observer.force_measurement: false
  sensing.observer.estimate_clock_offset: false
  sensing.observer.disturbance_std: null
grid:
  faults.push_force:
  - -80.0
  - -40.0
  - -30.0
  - -20.0
  - -10.0
  - 0.0
  - 10.0
  - 20.0
  - 30.0
  - 40.0
  - 80.0
  - 160.0
seeds: 3
