# A push on the workpiece along the contact normal, 0.1 s from t = 4 s.
scenario: paper_improved
overrides:
  sensing.measurement: synthetic
  faults.push_time: 4.0
  faults.push_duration: 0.1
grid:
  faults.push_force: [-80.0, -40.0, -20.0, -10.0, 0.0, 10.0, 20.0, 40.0, 80.0, 160.0]
seeds: 3
