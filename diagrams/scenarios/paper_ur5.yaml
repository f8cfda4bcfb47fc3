# paper_panda.yaml with a Universal Robots UR5 (example-robot-data's description) instead of the
# Panda: its model, its frames and its base changed, and nothing else. The UR5's URDF welds its base
# link to the world itself; that weld gives way to the base pose below. Its six joints leave the
# probe's pose no null space; the posture is the inverse kinematics' seed (elbow up, wrist down).
base: paper_panda
description: paper_panda with a UR5 instead of the Panda
tool:
  arm:
    model: package://example-robot-data/robots/ur_description/urdf/ur5_robot.urdf
    base_frame: base_link
    tool_frame: tool0
    base_pose: [0.45, 0.0, 0.4, 0.0, 0.0, 0.0]
    locked_joints: {}
    posture: [0.0, -1.2, 1.6, -1.97, -1.57, 0.0]
