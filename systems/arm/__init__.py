"""The three-link arm: task-space kinematics of its tool tip, the feedback linearisation that
makes it a double integrator along the contact normal, and its part of the continuous loop in C++."""
