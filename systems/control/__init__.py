"""Control: the damping function (Eqs. 12-16), the backstepping laws (Secs. III and IV-B), the
controllers as LeafSystems, the impedance baseline and the safety supervisor."""
