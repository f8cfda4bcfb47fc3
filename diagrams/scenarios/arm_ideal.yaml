# The full-state backstepping controller of Section III-A (Eq. 30) on the three-link arm: the setup of
# ideal.yaml, with the tool tip made a double integrator by task-space feedback linearisation of a
# continuous MultibodyPlant (continuous inner loop, force feed-forward from a 4 ms force sensor), the
# other task directions held by computed torque.
base: ideal
description: Full-state backstepping damping on the feedback-linearised three-link arm
tool:
  type: arm
  arm:
    control_period: null
sensing:
  force_period: 0.004
