# The robustness map: the true mass and stiffness of the environment off, the controller's and
# observer's model (10 kg, 2000 N/m) unchanged; judged with the off-nominal limits (peak 45 N,
# estimate 0.5 mm). Run with --set-free overrides below; swap the scenario for another method.
scenario: paper_improved_synthetic
overrides:
  criteria.peak_force: 45.0
  criteria.estimation_rms: 0.0005
grid:
  environment.masses: [[6.0], [7.0], [8.0], [9.0], [10.0], [11.0], [12.0], [13.0], [14.0], [15.0]]
  environment.stiffnesses: [[1000.0], [1200.0], [1400.0], [1600.0], [1800.0], [2000.0], [2200.0], [2400.0], [2600.0], [2800.0], [3000.0]]
seeds: 1
