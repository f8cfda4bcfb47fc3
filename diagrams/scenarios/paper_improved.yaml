# The paper scenario (paper.yaml) with our improvements over the paper switched on. Each is a named
# option, off in paper.yaml; the README measures each alone and together, with the reason it exists.
base: paper
description: The paper scenario with our improvements (parameter estimation, adapted law, approach limit, gate, contact threshold, adaptation hold, force tare, force as a measurement, clock offset)
controller:
  # The law uses the observer's online estimate of the environment's (m, k, d): with the model's
  # stiffness 20 % off, even the true state leaves the stationary force 8-17 N off (the law's
  # feed-forward of the model's acceleration), which no observer can correct.
  use_estimated_parameters: true
  # The vision-based gap term of e_p limited to a relative approach speed of 75 mm/s: it halves
  # the closing speed at first contact and delays the contact (docs/improvements.md), and the
  # peak falls from 39 to 26 N on paper_synthetic.
  # The value comes from a sweep over the model-error matrix (docs: 0.05 m/s passes 26 of 33
  # runs, 0.075 and 0.1 m/s all 33, 0.15 m/s 18, 0.2 m/s 21); 0.075 m/s keeps every contact.
  approach_speed: 0.075
  # Measured forces up to 2 N count as no contact: the paper's step at 0 N takes any sensor bias
  # for contact and runs the in-contact law in free space (a +0.2 N bias then hits the box at
  # 200 N). 2 N is well above a sensor's noise and drift, well below the 15 N preload.
  contact_threshold: 2.0
sensing:
  observer:
    # The oscillation's k/m, d/m and 1/m learned online (an extended Kalman filter): a model 20 %
    # off in m or k drifts out of phase in the paper's filter, which no constant noise can cover
    # without letting the camera noise into the force loop. Prior deviations from the stated model
    # uncertainty: sqrt(0.2^2 + 0.2^2) for k/m, 100 % for d/m, 20 % for 1/m.
    estimate_parameters: true
    parameter_std: [0.3, 1.0, 0.2]
    # With the parameters learned, the process noise only covers the force sensor: sigma_f^2 h with
    # sigma_f = 0.1 N (a typical sensor's resolution) and h = 4 ms.
    force_noise_density: 4.0e-5
    # A chi-square gate on each frame, which re-acquires after three rejections in a row: tracker
    # outliers are kept out (2 % of frames 20 mm off break the filter without it) and an
    # unmodelled push cannot lock the camera out.
    gate_probability: 0.999
    reacquire_after: 3
    # A frame far from the estimate (NIS above 100) is re-acquired only if it points the way the
    # last gated one did (within 25 degrees): a push moves the box one way for several frames,
    # tracker outliers scatter. Without it 20 % of frames 20 mm off break a seed of three.
    reacquire_alignment: 0.9
    # Frames are fused at their capture times up to 240 ms after them: a camera pipeline 200 ms
    # slower than the 40 ms expected (a loaded vision computer, a network hop), or frames late by
    # five periods.
    history: 0.24
    # A re-acquired frame far from the estimate (NIS above 100) is a disturbance the model does
    # not know (a push): it and the next 10 frames (0.4 s, some three periods of the oscillation)
    # leave the learned (m, k, d) as they are, and after a steady track one along the contact
    # normal widens only the box's motion (z1, z2), not its rest position: without this, a 20 N
    # push of 0.1 s drags the learned damping 68-84 % off and nothing brings it back.
    adaptation_hold: 10
    # The force sensor as a measurement in contact, at every 4 ms step with no delay: its
    # reading measures the penetration z3 - z1 through the model's contact law, with a learned
    # compliance scale; a reading of no contact while the estimate presses says the box is
    # farther; a reading outside the gate (a push) widens the box's motion and lets the camera's
    # frames that agree with it in at once. Readings above the law's own 2 N contact threshold.
    # The model's law is smoothed over its first 1 mm: against any straight law its penetration
    # is off by up to half of that, 0.5 mm, the readings' noise.
    force_measurement: true
    contact_threshold: 2.0
    contact_noise: 0.0005
    contact_error: 0.0
    # A push on the box, unknown to the model, learned from the readings once one falls outside
    # the gate: as large as the forces the law works with (one sigma 40 N), as brief as a tap
    # (0.1 s).
    disturbance_std: 40.0
    disturbance_time: 0.1
    # The camera's clock offset (stamp less capture) as a state, learned in contact: prior 0,
    # one sigma 20 ms (a clock off by up to a frame period at two sigma), kept within 50 ms.
    estimate_clock_offset: true
    clock_offset_std: 0.02
    clock_offset_limit: 0.05
  # The force sensor's offset and its drift, fitted to the readings of the 2 s the tool hovers
  # in free space and subtracted from then on: a +0.2 N offset otherwise reads as contact to the
  # paper's law, and a +1 N one leaves the stationary force 0.5 N high.
  force_tare:
    enabled: true
    drift: true
# The safety supervisor hands the tool back to the law once its safe mode has been calm (the
# force at or below max_force, the estimator's health test passing) for one health window,
# 16 frames (0.64 s): a push that tripped it is over and the estimate follows the box again.
# Only after a trip that came once the task had settled (the measured force within a tenth of
# the stationary force as long: the law had held the contact, so the trip came from outside),
# and at most twice a run. Without it a trip ends the task.
supervisor:
  resume_after: 0.64
