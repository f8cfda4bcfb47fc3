# The full-state backstepping controller of Section III-A (Eq. 30) on the three-link arm: the same
# setup as ideal.yaml, with the tool tip made a double integrator by task-space feedback
# linearisation of a continuous MultibodyPlant (continuous inner loop, force feed-forward from a
# 4 ms force sensor), the other task directions held by computed torque.
description: Full-state backstepping damping on the feedback-linearised three-link arm
environment:
  masses: [10.0]
  stiffnesses: [2000.0]
  dampings: [3.0]
  initial_state: [0.02, 0.0]
contact:
  model: smooth_linear
  stiffness: 10000.0
  transition: 0.0005
model:
  mass: 10.0
  stiffness: 2000.0
  damping: 3.0
  contact:
    model: smooth_linear
    stiffness: 10000.0
    transition: 0.0005
damping:
  active_damping: 200.0
  max_force: 35.0
controller:
  kind: full_state
  start_time: 0.0
  stationary_force: 0.0
tool:
  robot: arm
  initial_z3: -0.05
  arm:
    control_period: null
sensing:
  estimate: truth
  force_period: 0.004
simulation:
  duration: 4.0
  log_period: 0.001
  integrator: runge_kutta3
  accuracy: 1.0e-7
  max_step: 0.002
