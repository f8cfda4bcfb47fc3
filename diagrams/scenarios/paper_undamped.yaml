# The paper scenario (paper.yaml) with the damping controller off: the tool keeps hovering 50 mm short
# of the resting surface and the environment oscillates with its own 3 N s/m of damping.
base: paper
description: The paper scenario with the damping controller off (the tool keeps hovering)
# No contact is made: the paper's figures do not apply.
compare_with_paper: false
controller:
  type: hover
