"""The scenario: everything that differs between runs, as a tree of typed dataclasses read from
YAML (:mod:`.schema` the tree and its checks, :mod:`.documents` the files, inheritance and
overrides), with its typed parts chosen by ``type`` (:mod:`.variants`): contacts, controllers,
position measurements and tools, and the arm, the camera, the faults and the criteria."""
