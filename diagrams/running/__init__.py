"""Running a built diagram: simulation, the run monitor, the logged result, metrics, plots and
the run folder."""
