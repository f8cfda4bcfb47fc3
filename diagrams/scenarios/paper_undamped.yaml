# The paper scenario (paper.yaml) with the damping controller off: the tool keeps hovering 50 mm short
# of the resting surface and the environment oscillates with its own 3 N s/m of damping.
base: paper
description: The paper scenario with the damping controller off (the tool keeps hovering)
controller:
  type: hover
