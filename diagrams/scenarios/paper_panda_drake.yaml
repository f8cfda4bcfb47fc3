# paper_panda.yaml on Drake's multibody plant (as paper_drake.yaml is paper_improved.yaml): the box
# a rigid body on its spring mount under gravity, the Panda's links (their collision shapes: Franka's
# spheres and cylinders) bodies of the same plant, its probe's tip a 10 mm sphere welded through the
# force sensor's joint, touching the box through Drake's point contact.
base: paper_panda
description: paper_panda on Drake's multibody plant, the Panda's links and probe touching the box through Drake's contact
environment:
  type: multibody
  gravity: [0.0, 0.0, -9.81]
contact:
  type: drake
  model: point
  point_stiffness: 10000.0
  dissipation: 0.0
  static_friction: 0.0
  dynamic_friction: 0.0
  tip: sphere
  tip_radius: 0.01
