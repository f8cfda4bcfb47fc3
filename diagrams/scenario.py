"""Scenarios: everything that differs between runs, as a dataclass tree loaded from YAML.

The YAML goes through ``pydrake.common.yaml.yaml_load_typed``. Before that, the raw document is walked
against the schema so that an unknown key or a value of the wrong type is reported with its dotted
path; after it, :func:`validate` checks the values (signs, timings, gains) and raises
:class:`ScenarioError` with a one-line message naming the field.

The simulated plant (``environment``, ``contact``) and what the controller and observer believe
(``model``) are separate fields, so model errors are explicit.
"""


import dataclasses
import math
import typing
from dataclasses import dataclass, field
from pathlib import Path

from pydrake.common.yaml import yaml_dump, yaml_load_data, yaml_load_file, yaml_load_typed

from diagrams.arm import ArmConfig
from diagrams.camera import CameraConfig
from systems.damping import DampingFunction

SCENARIO_DIRECTORY = Path(__file__).resolve().parent / "scenarios"


class ScenarioError(ValueError):
    """An invalid scenario; the message names the offending field."""


@dataclass
class EnvironmentConfig:
    """The simulated environment: a chain of masses, the contact acting on the first."""

    masses: list[float] = field(default_factory=lambda: [10.0])
    stiffnesses: list[float] = field(default_factory=lambda: [2000.0])
    dampings: list[float] = field(default_factory=lambda: [3.0])
    # [z1, z2], or the whole chain state [x1, v1, x2, v2, ...].
    initial_state: list[float] = field(default_factory=lambda: [0.02, 0.0])
    # World position of the workpiece centre at rest (the box centre), m.
    nominal_position: list[float] = field(default_factory=lambda: [1.0, 0.0, 0.2])
    box_size: float = 0.4


@dataclass
class ContactConfig:
    """A contact law: ``linear`` (stiffness), ``smooth_linear`` (stiffness, transition) or ``hertz``
    (coefficient, exponent)."""

    model: str = "linear"
    stiffness: float = 10000.0
    transition: float = 0.0005
    coefficient: float = 1.0e6
    exponent: float = 1.5


@dataclass
class ModelConfig:
    """What the controller and the observer believe about the environment and the contact."""

    mass: float = 10.0
    stiffness: float = 2000.0
    damping: float = 6.0
    contact: ContactConfig = field(default_factory=lambda: ContactConfig(
        model="smooth_linear", stiffness=20000.0, transition=0.0005))


@dataclass
class DampingConfig:
    """The damping function h (Eqs. 14-16); its contact stiffness is the model's."""

    active_damping: float = 200.0
    max_force: float = 35.0
    smoothing_velocity: float = 0.01
    saturation_blend: float = 0.04
    two_sided: bool = False
    # Two-sided only: the largest force reduction while the environment moves away (N).
    release_force: typing.Optional[float] = None


@dataclass
class ControllerConfig:
    """``full_state`` (Eq. 30, continuous time), ``switched`` (Eqs. 55-56, sampled) or ``none``."""

    kind: str = "switched"
    k3: float = 20.0
    k4: float = 20.0
    p3: float = 40000.0
    p4: typing.Optional[float] = None
    # The damping law is active from start_time; before it the tool hovers at hover_z3.
    start_time: float = 2.0
    hover_z3: float = -0.05
    hover_stiffness: float = 400.0
    hover_damping: float = 40.0
    stationary_force: float = 15.0
    control_period: float = 0.004
    # Switched law: the relative speed of the approach far from the surface (m/s); none: unlimited.
    approach_speed: typing.Optional[float] = 0.06


@dataclass
class ToolConfig:
    """``ideal`` (double integrator) or ``arm`` (the three-link arm, feedback-linearised)."""

    robot: str = "ideal"
    initial_z3: float = -0.05
    initial_z4: float = 0.0
    arm: ArmConfig = field(default_factory=ArmConfig)


@dataclass
class ObserverConfig:
    """The multi-rate Kalman observer (Section IV-A); its environment model is ``model``."""

    prediction_period: float = 0.004
    # The camera frame read at t is the workpiece position at t - measurement_delay.
    measurement_delay: float = 0.04
    force_noise_density: float = 0.03
    velocity_noise_density: float = 0.0
    position_random_walk_density: float = 1.0e-8
    initial_position_std: float = 0.01
    initial_displacement_std: float = 0.03
    initial_velocity_std: float = 0.3
    # Chi-square(3) gate on the normalised innovation; none: no gating.
    gate_probability: typing.Optional[float] = 0.999
    # The observer's prior for the workpiece centre is the true nominal position plus this, m.
    initial_position_error: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])


@dataclass
class SensingConfig:
    """How the controller learns the environment's state: ``truth`` (the simulated state itself) or
    ``observer`` (the Kalman observer fed by the force sensor and a position measurement). The
    position measurement is ``rendered`` (camera, image noise, edge tracker) or ``synthetic`` (the
    true workpiece position plus Gaussian noise, no rendering)."""

    estimate: str = "observer"
    measurement: str = "rendered"
    # The force sensor: a sample-and-hold of the contact force every force_period, with noise (N).
    force_period: float = 0.004
    force_noise: float = 0.0
    measurement_period: float = 0.04
    synthetic_noise_std: list[float] = field(default_factory=lambda: [0.0005, 0.0005, 0.0002])
    camera: CameraConfig = field(default_factory=CameraConfig)
    # The tracker runs this long after each capture (s), inside the first or the last observer
    # step of the camera period (see diagrams.contact_transition.tracking_prior). Late, the
    # background camera renders while the simulation runs on.
    tracking_offset: float = 0.038
    observer: ObserverConfig = field(default_factory=ObserverConfig)


@dataclass
class SimulationConfig:
    duration: float = 6.0
    log_period: float = 0.001
    integrator: str = "runge_kutta3"
    accuracy: float = 1.0e-6
    max_step: float = 0.004


@dataclass
class Scenario:
    name: str = "paper"
    description: str = ""
    seed: int = 0
    # Unit vector from the tool into the environment, world frame.
    contact_normal: list[float] = field(default_factory=lambda: [0.0, 0.0, -1.0])
    environment: EnvironmentConfig = field(default_factory=EnvironmentConfig)
    contact: ContactConfig = field(default_factory=ContactConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    damping: DampingConfig = field(default_factory=DampingConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    tool: ToolConfig = field(default_factory=ToolConfig)
    sensing: SensingConfig = field(default_factory=SensingConfig)
    simulation: SimulationConfig = field(default_factory=SimulationConfig)


CONTACT_MODELS = ("linear", "smooth_linear", "hertz")
CONTROLLER_KINDS = ("full_state", "switched", "none")
ROBOTS = ("ideal", "arm")
ESTIMATES = ("truth", "observer")
MEASUREMENTS = ("rendered", "synthetic")
INTEGRATORS = ("runge_kutta3", "runge_kutta5", "radau3")


def _scalar_types(annotation):
    if typing.get_origin(annotation) is typing.Union:
        return tuple(a for a in typing.get_args(annotation) if a is not type(None))
    return (annotation,)


def _check_raw(schema, data, path):
    """Walks the raw YAML against the schema: unknown keys, wrong types and non-finite numbers,
    with dotted paths. Numbers that YAML 1.1 left as strings (``1e-6``) are converted in place."""
    if not isinstance(data, dict):
        raise ScenarioError(f"{path or 'scenario'}: expected a mapping, got {data!r}")
    fields = {f.name: f for f in dataclasses.fields(schema)}
    hints = typing.get_type_hints(schema)
    for key, value in data.items():
        where = f"{path}.{key}" if path else str(key)
        if key not in fields:
            raise ScenarioError(f"{where}: unknown field (known: {', '.join(fields)})")
        annotation = hints[key]
        if dataclasses.is_dataclass(annotation):
            _check_raw(annotation, value, where)
            continue
        if typing.get_origin(annotation) is list:
            (item_type,) = typing.get_args(annotation)
            if not isinstance(value, list):
                raise ScenarioError(f"{where}: expected a list, got {value!r}")
            data[key] = [_check_scalar(item_type, item, f"{where}[{index}]")
                         for index, item in enumerate(value)]
            continue
        if value is None and type(None) in typing.get_args(annotation):
            continue
        (scalar_type,) = _scalar_types(annotation)
        data[key] = _check_scalar(scalar_type, value, where)


def _check_scalar(scalar_type, value, where):
    """The value, checked against (and for numbers written as strings, converted to) its type."""
    if scalar_type is float and isinstance(value, str):
        try:
            value = float(value)
        except ValueError:
            pass
    if scalar_type is float:
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        if ok and not math.isfinite(value):
            raise ScenarioError(f"{where}: must be a finite number, got {value!r}")
    elif scalar_type is int:
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif scalar_type is bool:
        ok = isinstance(value, bool)
    elif scalar_type is str:
        ok = isinstance(value, str)
    else:
        ok = True
    if not ok:
        raise ScenarioError(f"{where}: expected {scalar_type.__name__}, got {value!r}")
    return value


def _numbers(value):
    """YAML 1.1 reads 1e-6 as a string; numbers written that way are numbers all the same."""
    if isinstance(value, list):
        return [_numbers(item) for item in value]
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            return value
    return value


def _apply_override(data, dotted, value):
    keys = dotted.split(".")
    if not all(keys):
        raise ScenarioError(f"{dotted}: not a dotted field name")
    node = data
    for key in keys[:-1]:
        child = node.get(key)
        if child is None:
            child = node[key] = {}
        if not isinstance(child, dict):
            raise ScenarioError(f"{dotted}: {key} is not a group of fields")
        node = child
    if hasattr(value, "tolist"):   # numpy scalars and arrays
        value = value.tolist()
    if isinstance(value, str):
        try:
            value = _numbers(yaml_load_data(f"value: {value}")["value"])
        except Exception:  # a string that is not YAML stays a string
            pass
    node[keys[-1]] = value


def tracking_step(sensing: SensingConfig):
    """Which observer step of the camera period the edge tracker runs in: "first" for
    ``tracking_offset`` in (0, prediction_period), "last" for (measurement_period -
    prediction_period, measurement_period), None otherwise (refused by validation)."""
    step = sensing.observer.prediction_period
    period = sensing.measurement_period
    offset = sensing.tracking_offset
    if 0.0 < offset < step - 1e-9:
        return "first"
    if period - step + 1e-9 < offset < period:
        return "last"
    return None


def scenario_path(name_or_path) -> Path:
    """A bare name such as ``paper`` means ``diagrams/scenarios/paper.yaml``."""
    candidate = Path(name_or_path)
    if candidate.suffix in (".yaml", ".yml") or candidate.exists():
        path = candidate
    else:
        path = SCENARIO_DIRECTORY / f"{name_or_path}.yaml"
    if not path.is_file():
        known = ", ".join(sorted(p.stem for p in SCENARIO_DIRECTORY.glob("*.yaml")))
        raise ScenarioError(f"scenario: no scenario named {str(name_or_path)!r} (known: {known})")
    return path


def load_scenario(name_or_path="paper", overrides=None) -> Scenario:
    """Loads and validates a scenario; ``overrides`` maps dotted field names to values."""
    path = scenario_path(name_or_path)
    try:
        data = yaml_load_file(str(path)) or {}
    except Exception as error:
        message = " ".join(str(error).split())
        raise ScenarioError(f"{path.name}: not valid YAML ({message})") from None
    if not isinstance(data, dict):
        raise ScenarioError(f"{path.name}: expected a mapping of fields at the top level")
    return scenario_from_data(data, overrides, default_name=path.stem)


def scenario_from_data(data, overrides=None, default_name="scenario") -> Scenario:
    data = dict(data)
    data.setdefault("name", default_name)
    for dotted, value in (overrides or {}).items():
        _apply_override(data, dotted, value)
    _check_raw(Scenario, data, "")
    try:
        scenario = yaml_load_typed(schema=Scenario, data=yaml_dump(data), defaults=Scenario())
    except (RuntimeError, ValueError, TypeError) as error:
        raise ScenarioError(f"scenario: {error}") from None
    validate(scenario)
    return scenario


def _positive(where, value):
    if not (math.isfinite(value) and value > 0):
        raise ScenarioError(f"{where}: must be positive, got {value}")


def _non_negative(where, value):
    if not (math.isfinite(value) and value >= 0):
        raise ScenarioError(f"{where}: must be non-negative, got {value}")


def _choice(where, value, choices):
    if value not in choices:
        raise ScenarioError(f"{where}: must be one of {', '.join(choices)}, got {value!r}")


def _is_multiple(value, period):
    ratio = value / period
    return abs(ratio - round(ratio)) < 1e-9 * max(1.0, ratio)


def _validate_contact(where, contact: ContactConfig):
    _choice(f"{where}.model", contact.model, CONTACT_MODELS)
    if contact.model in ("linear", "smooth_linear"):
        _positive(f"{where}.stiffness", contact.stiffness)
    if contact.model == "smooth_linear":
        _positive(f"{where}.transition", contact.transition)
    if contact.model == "hertz":
        _positive(f"{where}.coefficient", contact.coefficient)
        if not contact.exponent >= 1.0:
            raise ScenarioError(f"{where}.exponent: must be >= 1, got {contact.exponent}")


def contact_stiffness_scale(contact: ContactConfig) -> float:
    """The stiffness that converts a force into a penetration for the damping function, N/m."""
    if contact.model == "hertz":
        # Secant stiffness of the Hertz law at 1 mm of penetration.
        return contact.coefficient * 1e-3 ** (contact.exponent - 1.0)
    return contact.stiffness


def validate(s: Scenario) -> None:
    """Checks values and their consistency; raises ScenarioError naming the field."""
    if not s.name.replace("_", "").replace("-", "").isalnum():
        raise ScenarioError(f"name: must be letters, digits, '_' or '-', got {s.name!r}")
    if s.seed < 0:
        raise ScenarioError(f"seed: must be non-negative, got {s.seed}")
    if len(s.contact_normal) != 3:
        raise ScenarioError("contact_normal: must have 3 entries")
    norm = math.sqrt(sum(c * c for c in s.contact_normal))
    if not abs(norm - 1.0) <= 1e-6:
        raise ScenarioError(f"contact_normal: must be a unit vector, its norm is {norm:.6g}")
    e = s.environment
    n = len(e.masses)
    if n == 0:
        raise ScenarioError("environment.masses: must not be empty")
    for name in ("stiffnesses", "dampings"):
        if len(getattr(e, name)) != n:
            raise ScenarioError(
                f"environment.{name}: must have one entry per mass ({n}), got {len(getattr(e, name))}")
    for i in range(n):
        _positive(f"environment.masses[{i}]", e.masses[i])
        _positive(f"environment.stiffnesses[{i}]", e.stiffnesses[i])
        _non_negative(f"environment.dampings[{i}]", e.dampings[i])
    if len(e.initial_state) not in (2, 2 * n):
        raise ScenarioError(
            f"environment.initial_state: must have 2 or {2 * n} entries, got {len(e.initial_state)}")
    if len(e.nominal_position) != 3:
        raise ScenarioError("environment.nominal_position: must have 3 entries")
    _positive("environment.box_size", e.box_size)
    _validate_contact("contact", s.contact)
    m = s.model
    _positive("model.mass", m.mass)
    _positive("model.stiffness", m.stiffness)
    _non_negative("model.damping", m.damping)
    _validate_contact("model.contact", m.contact)
    d = s.damping
    for name in ("active_damping", "max_force", "saturation_blend"):
        _positive(f"damping.{name}", getattr(d, name))
    _non_negative("damping.smoothing_velocity", d.smoothing_velocity)
    try:
        DampingFunction(contact_stiffness_scale(s.model.contact), active_damping=d.active_damping,
                        max_force=d.max_force, smoothing_velocity=d.smoothing_velocity,
                        saturation_blend=d.saturation_blend, two_sided=d.two_sided,
                        release_force=d.release_force)
    except ValueError as error:
        raise ScenarioError(f"damping: {error}") from None
    if d.release_force is not None:
        if not d.two_sided:
            raise ScenarioError("damping.release_force: applies only with damping.two_sided: true")
        _positive("damping.release_force", d.release_force)
    c = s.controller
    _choice("controller.kind", c.kind, CONTROLLER_KINDS)
    for name in ("k3", "k4", "p3", "control_period", "hover_stiffness", "hover_damping"):
        _positive(f"controller.{name}", getattr(c, name))
    if c.p4 is not None:
        smallest = c.p3 / (4.0 * c.k3 * c.k4)
        if not (math.isfinite(c.p4) and c.p4 >= smallest * (1 - 1e-12)):
            raise ScenarioError(
                f"controller.p4: must be >= p3 / (4 k3 k4) = {smallest:.6g}, got {c.p4}")
    _non_negative("controller.start_time", c.start_time)
    if c.approach_speed is not None:
        _positive("controller.approach_speed", c.approach_speed)
    _non_negative("controller.stationary_force", c.stationary_force)
    if c.stationary_force >= d.max_force:
        raise ScenarioError(
            f"controller.stationary_force: must be below damping.max_force ({d.max_force}), "
            f"got {c.stationary_force}")
    if c.kind == "switched" and d.two_sided:
        release = d.max_force if d.release_force is None else d.release_force
        if release >= c.stationary_force:
            raise ScenarioError(
                f"damping.release_force: must be below controller.stationary_force "
                f"({c.stationary_force}) with a two-sided damping function, got {release}")
    _choice("tool.robot", s.tool.robot, ROBOTS)
    if s.tool.robot == "arm":
        try:
            s.tool.arm.validate()
        except ValueError as error:
            raise ScenarioError(f"tool.arm: {error}") from None
    _choice("sensing.estimate", s.sensing.estimate, ESTIMATES)
    _choice("sensing.measurement", s.sensing.measurement, MEASUREMENTS)
    _positive("sensing.force_period", s.sensing.force_period)
    _non_negative("sensing.force_noise", s.sensing.force_noise)
    _positive("sensing.measurement_period", s.sensing.measurement_period)
    if len(s.sensing.synthetic_noise_std) != 3:
        raise ScenarioError("sensing.synthetic_noise_std: must have 3 entries")
    for i, value in enumerate(s.sensing.synthetic_noise_std):
        _positive(f"sensing.synthetic_noise_std[{i}]", value)
    if s.sensing.measurement == "rendered":
        try:
            s.sensing.camera.validate()
        except ValueError as error:
            raise ScenarioError(f"sensing.camera: {error}") from None
        if not math.isclose(s.sensing.camera.period, s.sensing.measurement_period):
            raise ScenarioError(
                f"sensing.camera.period: must equal sensing.measurement_period "
                f"({s.sensing.measurement_period}), got {s.sensing.camera.period}")
    o = s.sensing.observer
    _positive("sensing.observer.prediction_period", o.prediction_period)
    _non_negative("sensing.observer.measurement_delay", o.measurement_delay)
    if not _is_multiple(s.sensing.measurement_period, o.prediction_period):
        raise ScenarioError(
            f"sensing.measurement_period: must be a multiple of sensing.observer.prediction_period "
            f"({o.prediction_period}), got {s.sensing.measurement_period}")
    if not _is_multiple(o.measurement_delay, o.prediction_period):
        raise ScenarioError(
            f"sensing.observer.measurement_delay: must be a multiple of "
            f"sensing.observer.prediction_period ({o.prediction_period}), got {o.measurement_delay}")
    if s.sensing.measurement == "rendered" and tracking_step(s.sensing) is None:
        step = s.sensing.observer.prediction_period
        period = s.sensing.measurement_period
        offset = s.sensing.tracking_offset
        raise ScenarioError(
            f"sensing.tracking_offset: must lie inside the first or the last observer step of "
            f"the camera period, (0, {step:g}) or ({period - step:g}, {period:g}), got {offset}")
    for name in ("force_noise_density", "position_random_walk_density", "initial_position_std",
                 "initial_displacement_std", "initial_velocity_std"):
        _positive(f"sensing.observer.{name}", getattr(o, name))
    _non_negative("sensing.observer.velocity_noise_density", o.velocity_noise_density)
    if o.gate_probability is not None and not 0.0 < o.gate_probability < 1.0:
        raise ScenarioError(
            f"sensing.observer.gate_probability: must be in (0, 1), got {o.gate_probability}")
    if len(o.initial_position_error) != 3:
        raise ScenarioError("sensing.observer.initial_position_error: must have 3 entries")
    if s.sensing.estimate == "observer" and not math.isclose(o.measurement_delay,
                                                             s.sensing.measurement_period):
        raise ScenarioError(
            f"sensing.observer.measurement_delay: the camera and the synthetic sensor deliver "
            f"each measurement one sensing.measurement_period ({s.sensing.measurement_period}) "
            f"after capture, got {o.measurement_delay}")
    if s.sensing.measurement == "rendered" and s.sensing.camera.offset != 0.0:
        raise ScenarioError(
            f"sensing.camera.offset: must be 0 (the tracker and the observer assume captures at "
            f"multiples of the period), got {s.sensing.camera.offset}")
    if (c.kind == "switched" and s.sensing.estimate == "observer"
            and not _is_multiple(c.control_period, o.prediction_period)):
        raise ScenarioError(
            f"controller.control_period: must be a multiple of sensing.observer.prediction_period "
            f"({o.prediction_period}), got {c.control_period}")
    if c.kind == "switched" and not _is_multiple(s.sensing.measurement_period, c.control_period):
        raise ScenarioError(
            f"controller.control_period: must divide sensing.measurement_period "
            f"({s.sensing.measurement_period}), got {c.control_period}")
    if c.kind == "switched" and not _is_multiple(c.control_period, s.sensing.force_period):
        raise ScenarioError(
            f"controller.control_period: must be a multiple of sensing.force_period "
            f"({s.sensing.force_period}), got {c.control_period}")
    sim = s.simulation
    _positive("simulation.duration", sim.duration)
    _positive("simulation.log_period", sim.log_period)
    _positive("simulation.accuracy", sim.accuracy)
    _positive("simulation.max_step", sim.max_step)
    _choice("simulation.integrator", sim.integrator, INTEGRATORS)
    if sim.log_period > sim.duration:
        raise ScenarioError(
            f"simulation.log_period: must not exceed simulation.duration ({sim.duration})")
