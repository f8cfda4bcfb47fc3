"""Diagrams: :mod:`.scenario` (the scenario and its typed parts), :mod:`.builder` (one builder
for every contact-transition scenario), :mod:`.running` (simulation, monitor, results, metrics,
plots, run folders) and :mod:`.commands` (``run``, ``compare``, ``sweep``, ``bench``)."""
