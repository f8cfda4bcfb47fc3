"""active-damping: force/vision active damping of contact transitions in dynamic environments,
as Drake diagrams.

The package is :mod:`active_damping.systems` (the LeafSystems and the plain models they wrap, by
the paper's blocks), :mod:`active_damping.diagrams` (scenarios, the builder, running and the
commands) and :mod:`active_damping.models` (the arm's model and the workpiece's texture). The
names a script needs most are here too, imported when first used::

    import active_damping as ad
    result = ad.simulate(ad.load_scenario("paper_synthetic"))

Importing the package, or any system, changes nothing in the process: the settings a run's process
wants (one BLAS thread) are applied by :func:`active_damping.process.configure_process`, which the
command line and the sweep workers call when they start.
"""

__version__ = "0.1.0"

# name -> module that defines it (imported on first use, so that `import active_damping` is cheap).
_PUBLIC = {
    "load_scenario": "active_damping.diagrams.scenario.schema",
    "Scenario": "active_damping.diagrams.scenario.schema",
    "ScenarioError": "active_damping.diagrams.scenario.documents",
    "build_diagram": "active_damping.diagrams.builder",
    "ContactTransitionDiagram": "active_damping.diagrams.builder",
    "simulate": "active_damping.diagrams.running.simulation",
    "SimulationResult": "active_damping.diagrams.running.results",
}

__all__ = sorted(_PUBLIC)


def __getattr__(name):
    if name in _PUBLIC:
        import importlib
        return getattr(importlib.import_module(_PUBLIC[name]), name)
    raise AttributeError(f"module 'active_damping' has no attribute {name!r}")
