# The pushes of fault_push.yaml, with the run going on to 8 s: whether the method recovers, judged
# 3.9 s after the push instead of 1.9 s.
# The same sweep on the proxy with the tracker's noise in contact (benchmarks/proxy_benchmark.py IN_CONTACT).
scenario: paper_improved_synthetic
overrides:
  criteria.peak_force: 45.0
  criteria.estimation_rms: 0.0005
  faults.push_time: 4.0
  faults.push_duration: 0.1
  simulation.duration: 8.0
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
  - -40.0
  - -20.0
  - 20.0
  - 40.0
seeds: 3
