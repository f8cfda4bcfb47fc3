# paper_drake.yaml with the paper's three-link arm as the tool, its links bodies of the same
# multibody plant as the box: anything of the arm that touches the box is Drake's contact. The tip
# (a 10 mm sphere) is welded to the arm's tool frame through the force sensor's joint; the inner
# loop (the task-space feedback linearisation) runs on a plant of its own, the arm and its tip's
# load, fed the simulated arm's joint state, as a robot's controller is.
base: paper_drake
description: paper_drake with the paper's arm as the tool, its links bodies of the same multibody plant as the box
tool:
  type: arm
  initial_z3: -0.05
  initial_z4: 0.0
  arm:
    # As in paper.yaml: the computed-torque loop on the damping law's 4 ms clock.
    control_period: 0.004
