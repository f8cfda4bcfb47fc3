# paper_drake.yaml off the model: the tool presses 30 mm off the centre of the box's face, the box
# sits on a mount that tilts (a ball joint at the centre of its far face held by a bushing of
# 200 N m/rad; gravity's own lever on the box takes 20 N m/rad of it), and the tip rubs on the face
# with Coulomb friction 0.5. The rocking mode (about 2.6 Hz) sits beside the bounce (2.25 Hz); the
# tracker still assumes a box that does not turn.
base: paper_drake
description: paper_drake pressed 30 mm off centre on a tilting mount, with friction 0.5
environment:
  contact_offset: [0.03, 0.0, 0.0]
  tilt_stiffness: 200.0
  tilt_damping: 2.0
contact:
  static_friction: 0.5
  dynamic_friction: 0.5
