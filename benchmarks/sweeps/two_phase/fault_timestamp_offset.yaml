# Every frame's stamp wrong by a constant (s; negative: stamped earlier than captured): the one
# fault a stamp cannot fix.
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
  faults.timestamp_offset:
  - -0.04
  - -0.02
  - -0.01
  - 0.0
  - 0.01
  - 0.02
  - 0.04
seeds: 3
