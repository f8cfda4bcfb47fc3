"""What a process that runs simulations sets when it starts, in one place.

The simulations multiply small matrices (at most 16 x 16), where BLAS threads only fight for the
cores: with two threads a run that solves a small matrix exponential every step (the parameter
estimator) took 25 % longer, and two simulations side by side four times as long. So a process
that runs them asks for one BLAS thread, unless its environment says otherwise. The variables are
read when numpy is first imported: the ``active-damping`` command (:mod:`active_damping.__main__`)
applies them before it imports anything else, and a local sweep pool applies them before it spawns its workers,
which start with its environment. A script or a
notebook that wants the same calls :func:`configure_process` before it imports numpy; a program
that only imports a system changes nothing.

The renderer's settings (Mesa's ``LP_NUM_THREADS`` and ``LP_PERF``) are the camera's, applied when
the first camera is built (:func:`active_damping.diagrams.scenario.camera.add_camera`).
"""

import os

BLAS_THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def configure_process():
    """One BLAS thread, unless the environment already says how many."""
    for name in BLAS_THREAD_VARIABLES:
        os.environ.setdefault(name, "1")
