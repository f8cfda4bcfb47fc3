"""Estimation (paper Sec. IV-A): the Kalman numerics, the observer's models (fixed and adaptive),
the filter with time-stamped measurements and the observer LeafSystem."""
