# A camera calibration error: the tracker believes the camera this far (m) off along world z,
# and rotated about its own axes; on the rendered camera.
scenario: paper_improved
grid:
  faults.calibration_translation: [[0.0, 0.0, 0.0], [0.0, 0.0, 0.001], [0.0, 0.0, 0.002], [0.0, 0.0, 0.004], [0.0, 0.0, 0.008], [0.0, 0.0, 0.016]]
seeds: 2
