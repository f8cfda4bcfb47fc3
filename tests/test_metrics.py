import numpy as np
import pytest

from active_damping.diagrams.running import metrics


def test_force_metrics():
    t = np.linspace(0, 4, 4001)
    f = np.where((t > 1) & (t < 1.5), 30.0, 0.0) + np.where(t > 2, 15.0, 0.0)
    assert metrics.peak_force(t, f) == 30.0
    assert metrics.first_contact_time(t, f) == pytest.approx(1.001)
    assert metrics.contact_losses(t, f) == 1
    assert metrics.stationary_force_error(t, f, 15.0) == pytest.approx(0.0)
    assert metrics.first_contact_time(t, 0 * f) is None
    assert metrics.contact_losses(t, 0 * f) == 0


def test_settling_and_residual():
    t = np.linspace(0, 6, 6001)
    z = 0.02 * np.exp(-2 * t) * np.cos(14 * t)
    settle = metrics.settling_time(t, z, tolerance=0.001)
    assert abs(z[t >= settle]).max() <= 0.001 + 1e-6
    assert abs(z[t < settle][-1]) > 0.001 - 1e-4
    assert metrics.residual_amplitude(t, 0.01 * np.sin(14 * t), window=1.0) == pytest.approx(0.02, rel=1e-3)
    assert metrics.settling_time(t, 0.01 * np.sin(14 * t), tolerance=0.001) is None


def test_estimation_rms():
    t = np.linspace(0, 2, 2001)
    truth = np.sin(t)
    estimate = truth + np.where(t < 0.5, 1.0, 0.001)
    assert metrics.estimation_rms(t, estimate, truth, start=0.5) == pytest.approx(0.001)


def test_the_worst_over_runs_is_the_largest_the_largest_magnitude_or_the_smallest():
    runs = [{"peak_force": 31.0, "stationary_force_error": 0.3, "real_time_factor": 3.1},
            {"peak_force": 36.5, "stationary_force_error": -0.8, "real_time_factor": 2.4},
            {"peak_force": 29.0, "stationary_force_error": None},
            {}]
    assert metrics.worst_over_runs(runs, "peak_force") == 36.5
    # A signed figure by its magnitude.
    assert metrics.worst_over_runs(runs, "stationary_force_error") == 0.8
    assert metrics.worst_over_runs(runs, "real_time_factor", higher_is_better=True) == 2.4
    assert metrics.worst_over_runs(runs, "estimation_rms") is None
    assert metrics.worst_over_runs([], "peak_force") is None
    # A NaN is the worst, wherever it comes.
    for order in (runs + [{"peak_force": float("nan")}], [{"peak_force": float("nan")}] + runs):
        assert np.isnan(metrics.worst_over_runs(order, "peak_force"))


def test_the_run_monitor_catches_a_1_ms_loss_and_a_peak_between_log_samples():
    """A tool moved through a prescribed motion against a resting box: it leaves the surface for
    1 ms and presses 5 mm deep for 2 ms, both between two 4 ms log samples. The monitor, which
    sees every integrator step, counts the loss and the 50 N peak; the log alone misses both."""
    import numpy as np
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import LogVectorOutput, TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial

    from active_damping.diagrams.running.monitor import RunMonitor
    from active_damping.diagrams.running.results import SimulationResult
    from active_damping.systems.plant.contact import ContactForce, LinearContact
    from active_damping.systems.plant.environment import LumpedMassEnvironment

    times = [0.0, 0.5005, 0.5006, 0.5014, 0.5015, 0.7011, 0.7012, 0.7029, 0.703, 1.0]
    depth = [1e-3, 1e-3, -1e-3, -1e-3, 1e-3, 1e-3, 5e-3, 5e-3, 1e-3, 1e-3]
    motion = PiecewisePolynomial.FirstOrderHold(times, np.vstack([depth, np.zeros(len(times))]))
    builder = DiagramBuilder()
    box = builder.AddSystem(LumpedMassEnvironment([1e6], [1.0], [0.0]))
    tool = builder.AddSystem(TrajectorySource(motion))
    contact = builder.AddSystem(ContactForce(LinearContact(1e4)))
    builder.Connect(box.get_contact_point_state_output_port(),
                    contact.get_environment_state_input_port())
    builder.Connect(tool.get_output_port(), contact.get_tool_state_input_port())
    builder.Connect(contact.get_contact_force_output_port(), box.get_contact_force_input_port())
    for port, name in ((contact.get_contact_force_output_port(), "contact_force"),
                       (box.get_contact_point_state_output_port(), "environment_state"),
                       (tool.get_output_port(), "tool_state")):
        builder.ExportOutput(port, name)
    force_log = LogVectorOutput(contact.get_contact_force_output_port(), builder, 0.004)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.get_mutable_integrator().set_maximum_step_size(1e-4)
    monitor = RunMonitor(diagram, 1.0)
    simulator.set_monitor(monitor)
    simulator.AdvanceTo(1.0)
    log = force_log.FindLog(simulator.get_context())
    t, f = log.sample_times(), log.data()[0]
    zeros = np.zeros_like(t)
    with_monitor = SimulationResult(t, zeros, zeros, zeros, zeros, f, f, zeros, zeros, 0.0,
                                    contact=monitor.record).metrics()
    log_only = SimulationResult(t, zeros, zeros, zeros, zeros, f, f, zeros, zeros, 0.0).metrics()
    assert with_monitor["contact_losses"] == 1 and log_only["contact_losses"] == 0
    assert with_monitor["peak_force"] == pytest.approx(50.0, rel=1e-3)
    assert log_only["peak_force"] < 11.0
