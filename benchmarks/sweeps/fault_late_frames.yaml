# Jitter: a fraction of frames handed to the observer one camera period late.
scenario: paper_improved
overrides:
  sensing.measurement: synthetic
grid:
  faults.late_frame_rate: [0.0, 0.05, 0.1, 0.2, 0.3, 0.5]
seeds: 3
