# paper_improved.yaml on Drake's MultibodyPlant: the truth is no longer the controller's own
# equations. The box is a rigid body on a prismatic spring mount under gravity (the spring's free
# length puts the loaded box at its nominal centre; it sags m g / k = 49 mm), the tool's tip touches
# it through Drake's compliant point contact, and the force sensor is the reaction of the weld
# between the tool's carriage and its tip. The controller and the observer keep the `model` block.
#
# On axis, frictionless, with the paper's contact stiffness and no dissipation: where the two plants
# should agree. The tool is the ideal one as a body of the plant (a 100 kg carriage driven along
# the normal with its weight and the measured force fed forward); the paper's arm is not yet a body
# of the same plant.
base: paper_improved
description: paper_improved on Drake's multibody plant (rigid box on a spring mount, Drake's point contact, the weld's reaction as the force sensor), the ideal tool a body of the plant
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
tool:
  type: ideal
