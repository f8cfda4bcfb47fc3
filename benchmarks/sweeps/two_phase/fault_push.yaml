# A push on the workpiece along the contact normal (N; positive: away from the tool), 0.1 s from
# t = 4 s.
# The same sweep on the proxy with the tracker's noise in contact (benchmarks/proxy_benchmark.py IN_CONTACT).
scenario: paper_improved_synthetic
overrides:
  criteria.peak_force: 45.0
  criteria.estimation_rms: 0.0005
  faults.push_time: 4.0
  faults.push_duration: 0.1
  sensing.measurement.in_contact:
    noise_std:
    - 0.000133
    - 0.000183
    - 0.000186
    noise_correlation: 0.73
    axis_correlation:
    - -0.95
    - 0.9
    - -0.98
    mean:
    - -9.3e-05
    - 6.1e-05
    - -4.1e-05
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
