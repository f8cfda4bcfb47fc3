# A camera calibration error: the tracker believes the camera this far (m) off along world z; on
# the rendered camera.
scenario: paper_improved
overrides:
  criteria.peak_force: 45.0
  criteria.estimation_rms: 0.0005
grid:
  faults.calibration_translation: [[0.0, 0.0, 0.0], [0.0, 0.0, 0.004], [0.0, 0.0, 0.016], [0.0, 0.0, 0.032], [0.0, 0.0, 0.048]]
seeds: 2
