# The pushes of fault_push.yaml, with the run going on to 8 s: whether the method recovers, judged
# 3.9 s after the push instead of 1.9 s.
scenario: paper_improved_synthetic
overrides:
  # Off-nominal runs are judged with the peak allowed to 45 N and the estimate to 0.5 mm.
  criteria.peak_force: 45.0
  criteria.estimation_rms: 0.0005
  faults.push_time: 4.0
  faults.push_duration: 0.1
  simulation.duration: 8.0
grid:
  faults.push_force: [-40.0, -20.0, 20.0, 40.0]
seeds: 3
