"""Scenarios, the diagram builder, simulation, studies and the command line."""

import systems  # noqa: F401  (sets the BLAS thread count before numpy is imported)
