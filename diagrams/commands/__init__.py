"""The command line: ``active-damping run``, ``compare``, ``sweep`` and ``bench``."""
