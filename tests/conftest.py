import os

from active_damping.process import configure_process

# The test process runs simulations as the command's does: one BLAS thread (see
# active_damping.process), set before numpy is first imported.
configure_process()
os.environ.setdefault("MPLBACKEND", "Agg")
