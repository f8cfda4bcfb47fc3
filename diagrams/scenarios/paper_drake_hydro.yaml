# paper_drake.yaml with Drake's hydroelastic contact: a compliant sphere of 10 mm (modulus 2 MPa)
# on the rigid box, a pressure patch instead of a point. Its force grows about as the square of the
# penetration (11.7 N at 1.5 mm, 20.5 N at 2 mm: benchmarks/multibody_benchmark.py --press), where
# the controller and the observer keep the paper's smooth linear law of 20000 N/m.
base: paper_drake
description: paper_drake with hydroelastic contact (a compliant 10 mm sphere of 2 MPa on the rigid box)
contact:
  model: hydroelastic
  hydroelastic_modulus: 2.0e6
