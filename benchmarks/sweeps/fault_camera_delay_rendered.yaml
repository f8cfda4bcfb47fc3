# The true camera latency with the rendered camera and the edge tracker, stamped truly.
scenario: paper_improved
overrides:
  criteria.peak_force: 45.0
  criteria.estimation_rms: 0.0005
grid:
  faults.camera_delay: [0.06, 0.08, 0.12, 0.2]
seeds: 3
