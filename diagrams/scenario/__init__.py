"""The scenario: everything that differs between runs, as a tree of typed dataclasses read from
YAML (:mod:`.schema` the tree, its checks and the rules that tie parts together,
:mod:`.documents` the files, inheritance and overrides), with its typed parts chosen by ``type``:
the contacts (:mod:`.contacts`), controllers (:mod:`.controllers`), position measurements
(:mod:`.measurements`) and tools (:mod:`.tools`), and the arm, the camera, the faults and the
criteria. (``scenario`` is this package, the schema; ``diagrams/scenarios`` holds the shipped
scenario files, the data: DESIGN.md fixes both names.)"""
