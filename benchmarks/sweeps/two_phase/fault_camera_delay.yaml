# The true capture-to-observer latency, stamped truly (the observer expects 40 ms); 88 and 132 ms
# are two and three times the 44 ms at which the unstamped observer first failed.
# The same sweep on the proxy with the tracker's noise in contact (benchmarks/proxy_benchmark.py IN_CONTACT).
scenario: paper_improved_synthetic
overrides:
  criteria.peak_force: 45.0
  criteria.estimation_rms: 0.0005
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
  faults.camera_delay:
  - 0.04
  - 0.06
  - 0.08
  - 0.088
  - 0.12
  - 0.132
  - 0.16
  - 0.2
seeds: 3
