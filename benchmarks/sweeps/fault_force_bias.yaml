# A bias on the force sensor (N, added to the measured force).
scenario: paper_improved
overrides:
  sensing.measurement: synthetic
grid:
  faults.force_bias: [-2.0, -1.0, -0.5, -0.2, 0.0, 0.2, 0.5, 1.0, 2.0]
seeds: 3
