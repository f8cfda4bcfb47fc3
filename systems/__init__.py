"""The systems of a contact-transition diagram and the plain-Python models they wrap, by the
paper's blocks: :mod:`.plant` (the environment, the contact, the workpiece, the ideal tool),
:mod:`.arm` (the three-link arm's kinematics and inner loop), :mod:`.sensing` (the force sensor,
the camera, the tracker and the faults of a real cell), :mod:`.estimation` (the observer and its
filter) and :mod:`.control` (the damping laws, the controllers, the baselines and the safety
supervisor); beside them the parameter checks, the C++ function helpers and the meshcat drawing.
Importing any of them changes nothing in the process."""
