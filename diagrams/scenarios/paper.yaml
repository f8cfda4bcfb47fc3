# Section V of the paper: the three-link arm, feedback-linearised along the contact normal, presses on
# a textured 0.4 m cube on a poorly damped spring mount. The switched damping controller (Eqs. 55-56)
# starts at t = 2 s; before that the tool hovers 50 mm short of the resting surface. The environment's
# state comes from the multi-rate Kalman observer, fed by a 4 ms force sensor and by 640x480 camera
# frames (Gaussian pixel noise) tracked by the model-based edge tracker every 40 ms, 40 ms late.
# Every error source of the paper is on: the controller's contact model is smoothed and 100% too stiff,
# its environment damping 100% too high.
description: The paper's Section V experiment (arm, vision, force, model errors)
seed: 0
contact_normal: [0.0, 0.0, -1.0]
environment:
  masses: [10.0]
  stiffnesses: [2000.0]
  dampings: [3.0]
  initial_state: [0.02, 0.0]
  nominal_position: [1.0, 0.0, 0.2]
  box_size: 0.4
contact:
  type: linear
  stiffness: 10000.0
model:
  mass: 10.0
  stiffness: 2000.0
  damping: 6.0
  contact:
    type: smooth_linear
    stiffness: 20000.0
    transition: 0.001
damping:
  active_damping: 200.0
  max_force: 35.0
  saturation_blend: 0.04
  # max_force limits the damping term K h alone; the stationary force comes on top.
  limit: damping_force
  # Damping in both directions around the 15 N preload (the paper's Section VI suggestion), with at
  # most 7 N of release so contact is kept.
  two_sided: true
  release_force: 7.0
controller:
  type: switched
  k3: 20.0
  k4: 20.0
  p3: 40000.0
  start_time: 2.0
  hover_z3: -0.05
  stationary_force: 15.0
  control_period: 0.004
  approach_speed: 0.05
tool:
  type: arm
  initial_z3: -0.05
  initial_z4: 0.0
  arm:
    # The torque loop runs at the damping controller's 4 ms.
    control_period: 0.004
sensing:
  estimate: observer
  force_period: 0.004
  force_noise: 0.0
  measurement_period: 0.04
  measurement:
    type: rendered
    # The tracker runs 38 ms after each capture, just before the observer reads its result at the
    # next capture: the camera renders in the background meanwhile.
    tracking_offset: 0.038
    camera:
      width: 640
      height: 480
      period: 0.04
      noise_sigma: 8.0
  observer:
    prediction_period: 0.004
    measurement_delay: 0.04
    force_noise_density: 0.003
    velocity_noise_density: 0.3
    # The nominal position may drift slowly: lets the camera's small pose-dependent biases go into
    # x_s instead of z1, whose error the controller's acceleration feed-forward amplifies.
    position_random_walk_density: 3.0e-7
    gate_probability: 0.999
simulation:
  duration: 6.0
  # Logged on the 4 ms grid of the controller: logging adds no integration-step boundaries.
  log_period: 0.004
  integrator: runge_kutta3
  accuracy: 1.0e-5
  max_step: 0.004
