# Section III-A: the full-state backstepping controller (Eq. 30) on the ideal double-integrator tool.
# The paper's environment, oscillating from z1(0) = 20 mm; a smooth contact model known exactly to the
# controller; the tool starts 50 mm short of the resting surface and the law runs from t = 0.
description: Full-state backstepping damping on an ideal double-integrator tool
environment:
  masses: [10.0]
  stiffnesses: [2000.0]
  dampings: [3.0]
  initial_state: [0.02, 0.0]
contact:
  type: smooth_linear
  stiffness: 10000.0
  transition: 0.0005
model:
  mass: 10.0
  stiffness: 2000.0
  damping: 3.0
  contact:
    type: smooth_linear
    stiffness: 10000.0
    transition: 0.0005
damping:
  active_damping: 200.0
  max_force: 35.0
controller:
  type: full_state
  k3: 20.0
  k4: 20.0
  p3: 40000.0
  start_time: 0.0
tool:
  type: ideal
  initial_z3: -0.05
  initial_z4: 0.0
sensing:
  estimate: truth
simulation:
  duration: 4.0
  # From benchmarks/convergence_study.py: against accuracy 1e-9 with a 1 ms log, accuracy 1e-6 with
  # a 4 ms log moves the peak force by 1.4 mN, the first contact by 0.04 ms and the residual not at
  # all, at a third of the integration steps. (Accuracy 1e-5 counts spurious losses of contact in
  # the force-free rest state the full-state law ends in.)
  log_period: 0.004
  integrator: runge_kutta3
  accuracy: 1.0e-6
  max_step: 0.004
