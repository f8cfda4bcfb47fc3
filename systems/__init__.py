"""The systems of a contact-transition diagram and the plain-Python models they wrap."""

import os

# The simulations multiply small matrices (at most 16 x 16), where BLAS threads only fight for the
# cores: with two threads a run that solves a small matrix exponential every step (the parameter
# estimator) took 25 % longer, and two simulations side by side four times as long. So one BLAS
# thread, unless the environment says otherwise; read when numpy is first imported.
for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")
