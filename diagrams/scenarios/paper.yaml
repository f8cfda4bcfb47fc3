# Section V of the paper, as written: the three-link arm, feedback-linearised along the contact
# normal, presses on a textured 0.4 m cube on a poorly damped spring mount. The switched damping
# controller (Eqs. 55-56) starts at t = 2 s; before that the tool hovers short of the resting surface.
# The environment's state comes from the multi-rate Kalman observer, fed by a 4 ms force sensor and by
# 640x480 camera frames (Gaussian pixel noise) tracked by the model-based edge tracker every 40 ms,
# 40 ms late. Every error source of the paper is on: the controller's contact model is smoothed and
# 100 % too stiff, its environment damping 100 % too high, the stiffness k known.
#
# Nothing here is a mechanism the paper does not describe (paper_improved.yaml adds ours, each a
# named option). Where the paper leaves a choice open, the comment beside it says how it was made.
description: The paper's Section V experiment as written (arm, vision, force, model errors)
# A run prints the paper's figures beside its own (the scenarios built on this one too).
compare_with_paper: true
seed: 0
contact_normal: [0.0, 0.0, -1.0]
environment:
  # "a poorly damped mass-spring-damper system with mass 10 kg, stiffness 2000 N/m, and linear
  # damping of 3 N/(m/s)"; the oscillation is excited by a 20 mm initial displacement.
  masses: [10.0]
  stiffnesses: [2000.0]
  dampings: [3.0]
  initial_state: [0.02, 0.0]
  nominal_position: [1.0, 0.0, 0.2]
  box_size: 0.4
contact:
  # "The real contact stiffness K(delta) was set to 10000 N/m for delta > 0".
  type: linear
  stiffness: 10000.0
model:
  # k known, d 100 % higher than the true value.
  mass: 10.0
  stiffness: 2000.0
  damping: 6.0
  # "The estimated value of parameter d in the controller was 100 % higher": in the law, and, in
  # this reading, in the observer too (it shares the controller's model). The other reading, the
  # error in the law only, is observer_damping: 3.0; docs/paper.md gives both side by side. This
  # one is kept: the paper's observer is the controller's, and nothing says it had its own d.
  observer_damping: null
  contact:
    # "a smoothed version of the true stiffness function ... 100 % higher than the true value".
    # The smoothing spans the first 1 mm of penetration: the model's K rises over two thirds of
    # the 1.5 mm the true contact needs for the stationary 15 N, so the model is smooth (K twice
    # differentiable, as the law's K' needs) over the region it works in, with K' bounded by
    # 1.9 K / 1 mm.
    type: smooth_linear
    stiffness: 20000.0
    transition: 0.001
damping:
  # About 200 N s/m of added damping for small speeds, from piecewise second-order polynomials;
  # one-sided (h = 0 while the box moves away: property 15).
  active_damping: 200.0
  # "h saturates at high velocities for a maximum desired contact force of 35 N", the stationary
  # term included (Fig. 4: the contact force limited just below 35 N): Psi(Psi^-1(15) + h) <= 35.
  max_force: 35.0
  limit: desired_force
  # The quadratic piece near 0 makes h' continuous there (alpha1'' needs h'): up to 10 mm/s, small
  # beside the box's 0.28 m/s peak speed; at the top the slope falls to 0 over 40 mm/s.
  smoothing_velocity: 0.01
  saturation_blend: 0.04
controller:
  type: switched
  # "k3 = k4 = 20, p3 = 40000".
  k3: 20.0
  k4: 20.0
  p3: 40000.0
  # "at time t = 2 s the damping controller was started". Before it the tool hovers 50 mm short of
  # the resting surface: clear of the box, whose top swings up to 20 mm towards the tool, by 30 mm.
  start_time: 2.0
  hover_z3: -0.05
  # "An additional constant term ... to obtain a contact force f_c = 15 N in stationarity".
  stationary_force: 15.0
  # "the force signal sampling and the damping control law were executed at ... 4 ms".
  control_period: 0.004
tool:
  type: arm
  initial_z3: -0.05
  initial_z4: 0.0
  arm:
    # The computed-torque loop runs on the damping law's 4 ms clock (the paper gives no rate of
    # its own for it), so it adds no sample instants of its own.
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
      # "Additional spatial noise was added to the synthetic images".
      noise_sigma: 8.0
  observer:
    # The Kalman filter predicts at the force rate and fuses each frame 40 ms late, "modelled in
    # the Kalman filter".
    prediction_period: 0.004
    measurement_delay: 0.04
    # The process noise, from the known error sources. The model's d is 100 % high: an unmodelled
    # force (d_model - d) z2 = 3 N s/m times the box's speed, up to 0.28 m/s on the 20 mm,
    # 14.1 rad/s oscillation: sigma_e = 0.60 N rms. Held over one camera period T = 40 ms it gives
    # the velocity error of a white force noise of density sigma_e^2 T = 0.0144 N^2 s. The force
    # sensor adds sigma_f^2 h = 0 (noise-free here). The camera's noise is its own covariance
    # (Eq. 54), given with every frame.
    force_noise_density: 0.0144
    velocity_noise_density: 0.0
    # "static states x_s with dx_s/dt = 0".
    position_random_walk_density: 0.0
    # The paper's filter fuses every frame: no gate.
    gate_probability: null
simulation:
  duration: 6.0
  # Logged on the 4 ms grid of the controller: logging adds no integration-step boundaries.
  log_period: 0.004
  integrator: runge_kutta3
  accuracy: 1.0e-5
  # Above the 4 ms event spacing, which bounds the steps anyway: a largest step equal to it leaves
  # the integrator an ulp short of some events, each reached by an extra ~1e-15 s step (248 extra
  # steps, 14 % of the run, from 4 s on; drake#15021). benchmarks/convergence_study.py: the
  # figures do not move.
  max_step: 0.005
