# paper_improved.yaml with a Franka Panda as the robot (example-robot-data's description, from
# Franka's own: install active-damping[robots]). The Panda stands on the table 0.55 m from the box's
# centre and presses down on it through a 0.1 m probe on its hand's TCP frame, the fingers locked
# shut under the probe. Its 7 joints are driven by the operational-space loop at 1 kHz (Franka's
# controller interface runs at that rate): the law's acceleration along the normal at the probe's
# tip, the other two translations and the orientation held by a PD, gravity and Coriolis
# compensated, a posture in the dynamically consistent null space, the torques saturated at the
# Panda's limits (87 and 12 N m). The force sensor and the law keep paper_improved's 4 ms.
base: paper_improved
description: paper_improved with a Franka Panda pressing through a 0.1 m probe, operational-space control at 1 kHz
tool:
  type: arm
  initial_z3: -0.05
  initial_z4: 0.0
  arm:
    model: package://example-robot-data/robots/panda_description/urdf/panda_collision.urdf
    base_frame: panda_link0
    tool_frame: panda_hand_tcp
    base_pose: [0.45, 0.0, 0.4, 0.0, 0.0, 0.0]
    # The TCP frame's z axis (the approach) pointing down.
    tool_orientation: [3.141592653589793, 0.0, 0.0]
    probe_offset: [0.0, 0.0, 0.1]
    locked_joints: {panda_finger_joint1: 0.0, panda_finger_joint2: 0.0}
    posture: [0.0, 0.3, 0.0, -2.0, 0.0, 2.3, 0.785]
    control_period: 0.001
    manipulability_threshold: 0.01
    # The loop's disturbance observer (20 loop periods), our addition: a real Panda's identified
    # masses are off its own by some percent, and the gravity error alone would press the probe by
    # tens of newtons; it also takes out the contact's push on the light tip between the force
    # sensor's 4 ms samples (docs/robots.md measures both, with and without it).
    disturbance_time_constant: 0.02
