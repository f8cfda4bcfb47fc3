import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, Sine

from active_damping.systems.sensing.force_sensor import ForceSensor, ForceTare, IdealForceSensor, force_sensor_system
from active_damping.systems.sensing.position_sensor import (DelayedPositionSensor, SampledPositionSensor,
                                     position_sensor_system)


def run_force_sensor(noise, seed, source, sensor=None):
    builder = DiagramBuilder()
    sensor = builder.AddSystem(sensor or ForceSensor(period=0.004, noise=noise, seed=seed))
    signal = builder.AddSystem(source)
    builder.Connect(signal.get_output_port(0), sensor.get_contact_force_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    samples = []
    context = simulator.get_mutable_context()
    sensor_context = sensor.GetMyContextFromRoot(context)
    for t in np.arange(0.0005, 0.2, 0.001):
        simulator.AdvanceTo(t)
        samples.append((t, sensor.get_measured_force_output_port().Eval(sensor_context)[0]))
    return np.array(samples)


def test_force_sensor_samples_and_holds():
    samples = run_force_sensor(0.0, 0, Sine(10.0, 5.0, 0.0, 1))
    t, value = samples.T
    held_from = np.floor(t / 0.004 + 1e-9) * 0.004
    np.testing.assert_allclose(value, 10.0 * np.sin(5.0 * held_from), atol=1e-9)


def test_ideal_force_sensor_is_the_noise_free_sensor_in_cpp():
    """IdealForceSensor (a zero-order hold and a pass-through) holds the same samples as a
    ForceSensor without noise, and its force_sample is the force at the instant read."""
    expected = run_force_sensor(0.0, 0, Sine(10.0, 5.0, 0.0, 1))
    ideal = run_force_sensor(0.0, 0, Sine(10.0, 5.0, 0.0, 1), IdealForceSensor(0.004))
    np.testing.assert_array_equal(ideal, expected)
    sensor = IdealForceSensor(0.004)
    context = sensor.CreateDefaultContext()
    sensor.get_contact_force_input_port().FixValue(context, [7.5])
    assert sensor.get_force_sample_output_port().Eval(context)[0] == 7.5
    assert isinstance(force_sensor_system(0.004), IdealForceSensor)
    for changes in (dict(noise=0.1), dict(bias=0.2), dict(drift=0.01), dict(scale_error=0.05)):
        assert isinstance(force_sensor_system(0.004, **changes), ForceSensor)
    with pytest.raises(ValueError, match="period"):
        IdealForceSensor(0.0)


def test_force_sensor_noise_is_seeded_and_has_the_stated_spread():
    first = run_force_sensor(0.5, 3, ConstantVectorSource([15.0]))
    again = run_force_sensor(0.5, 3, ConstantVectorSource([15.0]))
    other = run_force_sensor(0.5, 4, ConstantVectorSource([15.0]))
    np.testing.assert_array_equal(first, again)
    assert not np.allclose(first[:, 1], other[:, 1])
    per_sample = first[::4, 1]
    assert np.std(per_sample) == pytest.approx(0.5, rel=0.35)
    assert np.mean(per_sample) == pytest.approx(15.0, abs=0.25)


def test_force_sensor_rejects_bad_parameters():
    with pytest.raises(ValueError, match="period"):
        ForceSensor(period=0.0)
    with pytest.raises(ValueError, match="noise"):
        ForceSensor(noise=-1.0)


def test_position_sensor_measures_the_workpiece_centre_one_period_late():
    builder = DiagramBuilder()
    sensor = builder.AddSystem(SampledPositionSensor(
        [1.0, 0.0, 0.2], (0.0, 0.0, -1.0), period=0.04, noise_std=(1e-9, 1e-9, 1e-9)))
    # z1(t) = 0.01 sin(5 t): the box centre moves along -z.
    z1 = builder.AddSystem(Sine([0.01, 0.05], [5.0, 5.0], [0.0, np.pi / 2], 2))
    builder.Connect(z1.get_output_port(0), sensor.get_environment_state_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = sensor.GetMyContextFromRoot(simulator.get_context())
    assert sensor.get_measurement_valid_output_port().Eval(context)[0] == 0.0
    simulator.AdvanceTo(0.1)   # last sample at t = 0.08
    position = sensor.get_position_measurement_output_port().Eval(context)
    np.testing.assert_allclose(position, [1.0, 0.0, 0.2 - 0.01 * np.sin(5 * 0.08)], atol=1e-8)
    assert sensor.get_measurement_valid_output_port().Eval(context)[0] == 1.0
    covariance = sensor.get_measurement_covariance_output_port().Eval(context).reshape(3, 3)
    np.testing.assert_allclose(covariance, np.diag([1e-18] * 3))


def test_position_sensor_rejects_bad_parameters():
    with pytest.raises(ValueError, match="noise_std"):
        SampledPositionSensor([1, 0, 0.2], noise_std=(0.0, 1e-3, 1e-3))
    with pytest.raises(ValueError, match="contact_normal"):
        SampledPositionSensor([1, 0, 0.2], contact_normal=(0, 0, -2))


def test_force_sample_is_the_current_sample_for_discrete_consumers():
    """Read at a sampling instant, ``force_sample`` is the sample of that instant (the force then,
    with that sample's noise); the held ``measured_force`` still shows the previous one."""
    builder = DiagramBuilder()
    sensor = builder.AddSystem(ForceSensor(period=0.004, noise=0.3, seed=2))
    signal = builder.AddSystem(Sine(10.0, 5.0, 0.0, 1))
    builder.Connect(signal.get_output_port(0), sensor.get_contact_force_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    sensor_context = sensor.GetMyContextFromRoot(context)
    simulator.AdvanceTo(0.0101)   # last sample at 8 ms, held
    held = sensor.get_measured_force_output_port().Eval(sensor_context)[0]
    # The sample at 8 ms as a consumer updating at 8 ms sees it: evaluate at that instant.
    context.SetTime(0.008)
    sample_at_8ms = sensor.get_force_sample_output_port().Eval(sensor_context)[0]
    assert held == pytest.approx(sample_at_8ms, abs=1e-3)   # the input moved a little since
    noise = sample_at_8ms - 10.0 * np.sin(5.0 * 0.008)
    assert noise != 0.0 and abs(noise) < 1.5
    context.SetTime(0.0121)
    later = sensor.get_force_sample_output_port().Eval(sensor_context)[0]
    assert later - 10.0 * np.sin(5.0 * 0.0121) != pytest.approx(noise)


# --- Stamps and latency -----------------------------------------------------------------------------

class Reader(LeafSystem):
    """An observer's clock: reads a measurement's ports at every 4 ms update and records each new
    capture time with the time it was first read."""

    def __init__(self):
        super().__init__()
        self.time = self.DeclareVectorInputPort("measurement_time", 1)
        self.valid = self.DeclareVectorInputPort("measurement_valid", 1)
        self.position = self.DeclareVectorInputPort("position_measurement", 3)
        self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(0.004, 0.0, self._read)
        self.seen = []

    def _read(self, context, discrete_state):
        stamp = self.time.Eval(context)[0]
        valid = self.valid.Eval(context)[0]
        if stamp == stamp and valid and (not self.seen or self.seen[-1][1] != stamp):
            self.seen.append((context.get_time(), stamp, self.position.Eval(context)[2]))


@pytest.mark.parametrize("latency", [0.004, 0.04, 0.064, 0.2])
def test_the_synthetic_sensor_is_read_its_latency_after_each_capture_with_its_stamp(latency):
    builder = DiagramBuilder()
    sensor = builder.AddSystem(position_sensor_system(
        [1.0, 0.0, 0.2], period=0.04, noise_std=(1e-9, 1e-9, 1e-9), latency=latency,
        step=0.004))
    z1 = builder.AddSystem(Sine([0.01, 0.05], [5.0, 5.0], [0.0, np.pi / 2], 2))
    reader = builder.AddSystem(Reader())
    builder.Connect(z1.get_output_port(0), sensor.get_environment_state_input_port())
    for name in ("measurement_time", "measurement_valid", "position_measurement"):
        builder.Connect(sensor.GetOutputPort(name), reader.GetInputPort(name))
    Simulator(builder.Build()).AdvanceTo(1.0)
    assert isinstance(sensor, DelayedPositionSensor) == (latency > 0.004)
    read, stamps, z = np.array(reader.seen).T
    np.testing.assert_allclose(stamps, 0.04 * np.arange(stamps.size), atol=1e-12)
    np.testing.assert_allclose(read - stamps, latency, atol=1e-9)
    # Each frame is the box at its capture time.
    np.testing.assert_allclose(z, 0.2 - 0.01 * np.sin(5.0 * stamps), atol=1e-8)


# --- The tare ---------------------------------------------------------------------------------------

def run_tare(reading, drift, until=3.0, start=0.0, end=2.0):
    """A sensor reading ``reading(t)`` (N, a Sine or a constant source), tared over [start, end):
    the tared force_sample read at 4 ms instants after ``until``, and the final offset."""
    builder = DiagramBuilder()
    sensor = builder.AddSystem(IdealForceSensor(0.004))
    tare = builder.AddSystem(ForceTare(0.004, start, end, drift=drift))
    builder.AddSystem(reading)
    builder.Connect(reading.get_output_port(0), sensor.get_contact_force_input_port())
    builder.Connect(sensor.get_force_sample_output_port(), tare.get_force_sample_input_port())
    builder.Connect(sensor.get_measured_force_output_port(), tare.get_measured_force_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(until)
    context = tare.GetMyContextFromRoot(simulator.get_context())
    return (tare.get_force_sample_output_port().Eval(context)[0],
            tare.get_measured_force_output_port().Eval(context)[0],
            tare.get_force_offset_output_port().Eval(context)[0], tare, context)


def test_the_tare_subtracts_the_offset_seen_in_free_space():
    sample, held, offset, tare, context = run_tare(ConstantVectorSource([1.7]), drift=False)
    assert offset == pytest.approx(1.7) and sample == pytest.approx(0.0, abs=1e-12)
    assert held == pytest.approx(0.0, abs=1e-12)
    # 500 samples in [0, 2): the window's sums.
    sums = context.get_discrete_state_vector().value()
    assert sums[0] == 500


def test_the_tare_with_drift_fits_the_offset_and_its_rate_and_extrapolates():
    # A sensor drifting 0.1 N/s from a -2 N offset: read 4 s after the window, still 0.
    drifting = builder_free_ramp(-2.0, 0.1)
    sample, held, offset, _, _ = run_tare(drifting, drift=True, until=6.0)
    assert offset == pytest.approx(-2.0 + 0.1 * 6.0, abs=1e-9)
    assert sample == pytest.approx(0.0, abs=1e-9)
    # Without the rate, the drift since the window's mean instant is left.
    sample, _, offset, _, _ = run_tare(builder_free_ramp(-2.0, 0.1), drift=False, until=6.0)
    assert sample == pytest.approx(0.1 * (6.0 - 0.998), abs=1e-6)


def test_a_sensor_that_reads_zero_is_passed_on_bit_for_bit():
    sample, held, offset, _, _ = run_tare(Sine(0.0, 1.0, 0.0, 1), drift=True)
    assert (sample, held, offset) == (0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="window"):
        ForceTare(0.004, 2.0, 1.0)


def builder_free_ramp(offset, rate):
    """A reading offset + rate t, from Drake's primitives (a ramp: Sine of tiny frequency is not
    one, so an affine system of the time)."""
    from pydrake.systems.primitives import AffineSystem
    # x' = 1 (x = t from x(0) = 0), y = rate x + offset.
    return AffineSystem(A=[[0.0]], B=np.zeros((1, 0)), f0=[1.0], C=[[rate]], D=np.zeros((1, 0)),
                        y0=[offset])
