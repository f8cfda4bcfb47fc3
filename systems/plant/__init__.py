"""The plant: the passive environment (paper Eqs. 2-3), the contact models (Eqs. 6-11), the
workpiece's geometry and the ideal tool of Section III."""
