# The same map for the impedance baseline (controller.type: impedance), on the same scenario.
scenario: paper_improved_synthetic
overrides:
  controller.type: impedance
  criteria.peak_force: 45.0
  criteria.estimation_rms: 0.0005
grid:
  environment.masses: [[6.0], [7.0], [8.0], [9.0], [10.0], [11.0], [12.0], [13.0], [14.0], [15.0]]
  environment.stiffnesses: [[1000.0], [1200.0], [1400.0], [1600.0], [1800.0], [2000.0], [2200.0], [2400.0], [2600.0], [2800.0], [3000.0]]
seeds: 1
