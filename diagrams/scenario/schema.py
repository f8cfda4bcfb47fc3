"""Scenarios: everything that differs between runs, as a dataclass tree loaded from YAML.

The tree embeds the systems' own parameter dataclasses (``damping`` is
:class:`active_damping.systems.control.damping.DampingParameters`, ``sensing.observer`` extends
:class:`active_damping.systems.estimation.observer.ObserverParameters`, ...), so each default and
each check of a single parameter lives in one place, beside the system that uses it. The parts
that come in kinds are typed variants chosen by ``type``: each such field is the ``typing.Union``
of its config classes, written out below (as Drake's ``hardware_sim`` types its drivers), each
class naming its ``type_name``: the contact models (:mod:`.contacts`), the controller
(:mod:`.controllers`), the tool (:mod:`.tools`) and the position measurement
(:mod:`.measurements`). A dataclass derived from :class:`Scenario` whose field takes a wider
Union, passed as ``load_scenario(..., schema=...)``, loads a variant of one's own.

:func:`load_scenario` reads a file (with ``base:`` inheritance and ``--set`` overrides, see
:mod:`active_damping.diagrams.scenario.documents`), loads it with ``pydrake.common.yaml.yaml_load_typed`` and validates
it: every part's own checks, then the rules that tie fields together (timings). Every error is a
:class:`ScenarioError` with a one-line message naming the field.

The simulated plant (``environment``, ``contact``) and what the controller and observer believe
(``model``) are separate fields, so model errors are explicit.
"""

import dataclasses
import math
import typing
from dataclasses import dataclass, field
from functools import partial
from pydrake.common.yaml import yaml_dump, yaml_load_typed
from pydrake.systems.analysis import GetIntegrationSchemes

from active_damping.diagrams.scenario.contacts import (
    DrakeContactConfig, HertzContactConfig, LinearContactConfig, SmoothLinearContactConfig)
from active_damping.diagrams.scenario.environments import (EnvironmentConfig,
                                                           MultibodyEnvironmentConfig)
from active_damping.diagrams.scenario.controllers import (
    ForcePIControllerConfig, ForceRegulationControllerConfig, FullStateControllerConfig,
    HoverControllerConfig, ImpedanceControllerConfig, SwitchedControllerConfig)
from active_damping.diagrams.scenario.criteria import CriteriaConfig
from active_damping.diagrams.scenario.faults import FaultsConfig
from active_damping.diagrams.scenario.measurements import (RenderedMeasurementConfig,
                                                          SyntheticMeasurementConfig)
from active_damping.diagrams.scenario.timing import frame_timing, is_multiple, tracking_step
from active_damping.diagrams.scenario.documents import (
    SCENARIO_DIRECTORY, ScenarioError, override_document, resolve, scenario_layers, scenario_path,
    to_document)
from active_damping.diagrams.scenario.tools import ArmToolConfig, IdealToolConfig
from active_damping.systems.control.damping import DampingParameters
from active_damping.systems.sensing.force_sensor import ForceTareParameters
from active_damping.systems.estimation.observer_parameters import ObserverParameters
from active_damping.systems.control.supervisor_parameters import SupervisorParameters
from active_damping.systems.parameters import ParameterError, require_length, require_non_negative, require_positive

__all__ = ["Scenario", "ScenarioError", "load_scenario", "scenario_from_data", "SCENARIO_DIRECTORY",
           "scenario_path", "tracking_step", "frame_timing"]


@dataclass
class ModelConfig:
    """What the controller and the observer believe about the environment (kg, N/m, N s/m) and
    the contact."""

    mass: float = 10.0
    stiffness: float = 2000.0
    damping: float = 6.0
    contact: typing.Union[LinearContactConfig, SmoothLinearContactConfig, HertzContactConfig] = field(
        default_factory=partial(SmoothLinearContactConfig, stiffness=20000.0, transition=0.0005))
    # The damping the observer believes (N s/m); None: ``damping``, the law's. The paper's "the
    # estimated value of parameter d in the controller was 100 % higher" reads both ways: the
    # error in the law and the observer (None), or in the law only (the true damping here).
    observer_damping: typing.Optional[float] = None

    def validate(self):
        require_positive("mass", self.mass)
        require_positive("stiffness", self.stiffness)
        require_non_negative("damping", self.damping)
        if self.observer_damping is not None:
            require_non_negative("observer_damping", self.observer_damping)
        return self

    def damping_of_observer(self) -> float:
        return self.damping if self.observer_damping is None else self.observer_damping


@dataclass
class ObserverConfig(ObserverParameters):
    """The multi-rate Kalman observer (Section IV-A); its environment model is ``model``."""

    # The observer's prior for the workpiece centre is the true nominal position plus this, m.
    # (Checked with the sensing block's own fields: the observer's parameters check only what
    # the observer reads.)
    initial_position_error: list[float] = field(default_factory=partial(list, (0.0, 0.0, 0.0)))


ESTIMATES = ("truth", "observer")


@dataclass
class SensingConfig:
    """How the controller learns the environment's state: ``estimate: truth`` (the simulated state
    itself) or ``observer`` (the Kalman observer fed by the force sensor and the position
    ``measurement``, every ``measurement_period`` seconds). The force sensor samples and holds
    the contact force every ``force_period`` with Gaussian noise of ``force_noise`` N."""

    estimate: str = "observer"
    force_period: float = 0.004
    force_noise: float = 0.0
    measurement_period: float = 0.04
    measurement: typing.Union[RenderedMeasurementConfig, SyntheticMeasurementConfig] = field(
        default_factory=RenderedMeasurementConfig)
    observer: ObserverConfig = field(default_factory=ObserverConfig)
    force_tare: ForceTareParameters = field(default_factory=ForceTareParameters)

    def validate(self):
        if self.estimate not in ESTIMATES:
            raise ParameterError("estimate", f"must be one of {', '.join(ESTIMATES)}, got "
                                 f"{self.estimate!r}")
        require_positive("force_period", self.force_period)
        require_non_negative("force_noise", self.force_noise)
        require_positive("measurement_period", self.measurement_period)
        require_length("observer.initial_position_error", self.observer.initial_position_error, 3)
        return self


@dataclass
class SimulationConfig:
    """How long and how finely to simulate: Drake's integrator ``integrator`` (a name of
    ``pydrake.systems.analysis.GetIntegrationSchemes()``) at ``accuracy`` with steps of at most
    ``max_step`` s; signals logged every ``log_period`` s. A run shorter than the controller's
    start time needs ``approach_only: true``."""

    duration: float = 6.0
    log_period: float = 0.001
    integrator: str = "runge_kutta3"
    accuracy: float = 1.0e-6
    max_step: float = 0.004
    # A run that ends before the controller's damping law starts must say that it is meant.
    approach_only: bool = False

    def validate(self):
        for name in ("duration", "log_period", "accuracy", "max_step"):
            require_positive(name, getattr(self, name))
        schemes = GetIntegrationSchemes()
        if self.integrator not in schemes:
            raise ParameterError("integrator", f"must be one of {', '.join(schemes)}, got "
                                 f"{self.integrator!r}")
        if self.log_period > self.duration:
            raise ParameterError("log_period", f"must not exceed duration ({self.duration:g} s)")
        # Bounds with their reasons: beyond them a value is a slip, not a run.
        if self.duration > MAX_DURATION:
            raise ParameterError("duration", f"must be at most {MAX_DURATION:g} s (a day of "
                                 f"simulated time; a contact transition lasts seconds), got "
                                 f"{self.duration:g} s")
        if not self.accuracy < 1.0:
            raise ParameterError("accuracy", f"must be below 1 (a relative accuracy; 1e-6 is "
                                 f"typical), got {self.accuracy:g}")
        return self


# A day of simulated time: the longest run a scenario may ask for.
MAX_DURATION = 86400.0


@dataclass
class Scenario:
    name: str = "scenario"
    description: str = ""
    # Whether a run prints the paper's Section V figures beside its own (the paper's scenarios).
    compare_with_paper: bool = False
    seed: int = 0
    # Unit vector from the tool into the environment, world frame.
    contact_normal: list[float] = field(default_factory=partial(list, (0.0, 0.0, -1.0)))
    environment: typing.Union[EnvironmentConfig, MultibodyEnvironmentConfig] = field(
        default_factory=EnvironmentConfig)
    contact: typing.Union[LinearContactConfig, SmoothLinearContactConfig, HertzContactConfig,
                          DrakeContactConfig] = field(default_factory=LinearContactConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    damping: DampingParameters = field(default_factory=DampingParameters)
    controller: typing.Union[SwitchedControllerConfig, FullStateControllerConfig,
                             HoverControllerConfig, ForceRegulationControllerConfig,
                             ImpedanceControllerConfig, ForcePIControllerConfig] = field(
        default_factory=SwitchedControllerConfig)
    tool: typing.Union[IdealToolConfig, ArmToolConfig] = field(default_factory=IdealToolConfig)
    sensing: SensingConfig = field(default_factory=SensingConfig)
    faults: FaultsConfig = field(default_factory=FaultsConfig)
    supervisor: SupervisorParameters = field(default_factory=SupervisorParameters)
    criteria: CriteriaConfig = field(default_factory=CriteriaConfig)
    simulation: SimulationConfig = field(default_factory=SimulationConfig)

    def resolved_document(self) -> dict:
        """Every field as plain data (variants with their ``type``): what ``scenario.yaml`` of a
        run holds, and loads back to this scenario."""
        return to_document(self)


def load_scenario(name_or_path="paper", overrides=None, schema=None) -> "Scenario":
    """Loads and validates a scenario: a shipped scenario's name or a path, ``overrides`` mapping
    dotted field names to values (text is read as YAML: ``"[8.0]"``, ``"true"``, ``"null"``).
    ``schema`` is :class:`Scenario` or a dataclass derived from it (one whose variant fields take
    more types, say)."""
    return scenario_from_data(scenario_layers(scenario_path(name_or_path)), overrides,
                              schema=schema)


def scenario_from_data(data, overrides=None, default_name="scenario", schema=None) -> "Scenario":
    """A validated scenario from a document (as a scenario file holds it; or the layers of
    :func:`scenario_layers`, the furthest base first) and overrides."""
    schema = schema or Scenario
    layers = list(data) if isinstance(data, list) else [data]
    for layer in layers:
        if isinstance(layer, dict) and "name" in layer:
            break
    else:
        layers.append({"name": default_name})
    if overrides:
        layers.append(override_document(overrides))
    tagged = resolve(schema, layers)
    try:
        scenario = yaml_load_typed(schema=schema, data=yaml_dump(tagged), defaults=schema())
    except (RuntimeError, ValueError, TypeError) as error:
        raise ScenarioError(f"scenario: {error}") from None
    validate(scenario)
    return scenario


def _validate_parts(config, path):
    """Runs every part's own ``validate`` (depth first), naming the field of the first error."""
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        if dataclasses.is_dataclass(value):
            _validate_parts(value, f"{path}.{f.name}" if path else f.name)
    if path and hasattr(config, "validate"):
        try:
            config.validate()
        except ParameterError as error:
            raise ScenarioError(str(error.within(path))) from None


def validate(s: Scenario) -> None:
    """Checks values and their consistency; raises ScenarioError naming the field."""
    if not s.name.replace("_", "").replace("-", "").isalnum():
        raise ScenarioError(f"name: must be letters, digits, '_' or '-', got {s.name!r}")
    if s.seed < 0:
        raise ScenarioError(f"seed: must be non-negative, got {s.seed}")
    if len(s.contact_normal) != 3:
        raise ScenarioError("contact_normal: must have 3 entries")
    squares = 0
    for component in s.contact_normal:
        squares += component * component
    norm = math.sqrt(squares)
    if not abs(norm - 1.0) <= 1e-6:
        raise ScenarioError(f"contact_normal: must be a unit vector, its norm is {norm:.6g}")
    _validate_parts(s, "")
    _validate_timings(s)
    _validate_plant(s)
    start = getattr(s.controller, "start_time", None)
    if start is not None and not start < s.simulation.duration and not s.simulation.approach_only:
        raise ScenarioError(
            f"controller.start_time: the damping law would start at {start:g} s, after the end of "
            f"the run (simulation.duration {s.simulation.duration:g} s); set "
            f"simulation.approach_only: true for a run of the approach alone")
    # A sampling period longer than the run samples nothing after its first instant.
    periods = [("controller.control_period", getattr(s.controller, "control_period", None)),
               ("sensing.force_period", s.sensing.force_period),
               ("sensing.measurement_period", getattr(s.sensing, "measurement_period", None)),
               ("tool.arm.control_period", getattr(getattr(s.tool, "arm", None),
                                                   "control_period", None))]
    for name, period in periods:
        if period is not None and period > s.simulation.duration:
            raise ScenarioError(f"{name}: must not be longer than the run (simulation.duration "
                                f"{s.simulation.duration:g} s), got {period:g} s")
    from active_damping.diagrams.running.monitor import MAX_DISPLACEMENT
    if not abs(s.environment.initial_state[0]) <= MAX_DISPLACEMENT:
        raise ScenarioError(
            f"environment.initial_state: the box would start {s.environment.initial_state[0]:g} m "
            f"from rest, outside the sane envelope the run monitor stops a run at "
            f"(|z1| <= {MAX_DISPLACEMENT:g} m)")
    penetration = s.tool.initial_z3 - s.environment.initial_state[0]
    if penetration >= 0 and not s.tool.start_in_contact:
        raise ScenarioError(
            f"tool.initial_z3: the tool would start {penetration * 1e3:.3g} mm inside the "
            f"workpiece (z3 = {s.tool.initial_z3:g} m, z1 = {s.environment.initial_state[0]:g} m); "
            f"start it outside, or set tool.start_in_contact: true")
    tare = s.sensing.force_tare
    if tare.enabled:
        start = getattr(s.controller, "start_time", math.inf)
        if (not s.tool.start_in_contact and math.isfinite(start) and not tare.start < start):
            raise ScenarioError(
                f"sensing.force_tare.start: must be before the damping law starts "
                f"(controller.start_time {start:g} s): the tare needs free space, got "
                f"{tare.start:g} s")
        if s.tool.start_in_contact or not math.isfinite(start):
            raise ScenarioError(
                f"sensing.force_tare.enabled: the tare needs free space before the damping law "
                f"starts: a tool that starts outside the workpiece and a controller.start_time "
                f"after sensing.force_tare.start ({tare.start:g} s), got "
                f"{'a tool in contact' if s.tool.start_in_contact else f'start_time {start:g}'}")
    stationary = getattr(s.controller, "stationary_force", 0.0)
    if not s.supervisor.max_force > stationary:
        raise ScenarioError(
            f"supervisor.max_force: must be above the force the controller holds "
            f"(controller.stationary_force {stationary:g} N), got {s.supervisor.max_force:g}")
    # The controller's consistency with the model and damping (the stationary force below the
    # limit, ...); the law's own checks come when it is built (Controller.check_law).
    try:
        s.controller.check_with(s)
    except ParameterError as error:
        raise ScenarioError(str(error)) from None


def _validate_plant(s: Scenario):
    """The rules that tie the simulated plant's parts: Drake's contact acts between bodies of the
    multibody plant, the tool's among them, and a discrete plant steps at least
    as often as the controller and the force sensor sample; a mount's axis runs along the
    contact normal within 78 deg (z1 is the box's motion along the normal)."""
    axis = getattr(s.environment, "mount_axis", None)
    if axis is not None:
        cosine = sum(a * n for a, n in zip(axis, s.contact_normal)) / math.sqrt(
            sum(a * a for a in axis))
        if not cosine >= 0.2:
            raise ScenarioError(
                f"environment.mount_axis: must point along the contact normal within 78 deg, "
                f"got {math.degrees(math.acos(max(-1.0, min(1.0, cosine)))):.0f} deg")
    if s.contact.type_name != "drake":
        return
    if s.environment.type_name != "multibody":
        raise ScenarioError("contact.type: drake needs environment.type: multibody (Drake's "
                            "contact acts between bodies of its plant)")
    step = s.contact.plant.time_step
    period = min(s.sensing.force_period, getattr(s.controller, "control_period", math.inf))
    if step > 0.0 and not step <= period + 1e-12:
        raise ScenarioError(f"contact.plant.time_step: must not be longer than the control "
                            f"period ({period:g} s), got {step:g}")


def _validate_timings(s: Scenario):
    """The rules that tie the sampling of the camera, observer, force sensor and controller."""
    sensing = s.sensing
    o = sensing.observer
    measurement = sensing.measurement
    if measurement.renders and not math.isclose(measurement.camera.period,
                                                sensing.measurement_period):
        raise ScenarioError(
            f"sensing.measurement.camera.period: must equal sensing.measurement_period "
            f"({sensing.measurement_period}), got {measurement.camera.period}")
    if not is_multiple(sensing.measurement_period, o.prediction_period):
        raise ScenarioError(
            f"sensing.measurement_period: must be a multiple of sensing.observer.prediction_period "
            f"({o.prediction_period}), got {sensing.measurement_period}")
    if measurement.renders and tracking_step(sensing) is None:
        step, period = o.prediction_period, sensing.measurement_period
        raise ScenarioError(
            f"sensing.measurement.tracking_offset: must lie inside the first or the last "
            f"observer step of the camera period, (0, {step:g}) or ({period - step:g}, "
            f"{period:g}), got {measurement.tracking_offset}")
    if (sensing.estimate == "observer" and measurement.renders
            and tracking_step(sensing) == "last"
            and not math.isclose(o.measurement_delay, sensing.measurement_period)):
        raise ScenarioError(
            f"sensing.observer.measurement_delay: the edge tracker runs just before the next "
            f"capture and searches from the estimate measurement_delay earlier, which must be its "
            f"frame's capture: one sensing.measurement_period ({sensing.measurement_period}), got "
            f"{o.measurement_delay}")
    _validate_faults(s)
    period = getattr(s.controller, "control_period", None)
    if period is None:
        return
    if sensing.estimate == "observer" and not is_multiple(period, o.prediction_period):
        raise ScenarioError(
            f"controller.control_period: must be a multiple of sensing.observer.prediction_period "
            f"({o.prediction_period}), got {period}")
    if not is_multiple(sensing.measurement_period, period):
        raise ScenarioError(
            f"controller.control_period: must divide sensing.measurement_period "
            f"({sensing.measurement_period}), got {period}")
    if not is_multiple(period, sensing.force_period):
        raise ScenarioError(
            f"controller.control_period: must be a multiple of sensing.force_period "
            f"({sensing.force_period}), got {period}")


def _validate_faults(s: Scenario):
    """The faults that need a part of the scenario, and the delays the pipeline can give."""
    f = s.faults
    sensing = s.sensing
    renders = sensing.estimate == "observer" and sensing.measurement.renders
    if not f.calibrated and not renders:
        raise ScenarioError("faults.calibration_translation: a camera calibration error needs a "
                            "rendered measurement (sensing.measurement.type: rendered)")
    if f.occlusion_window and not renders:
        raise ScenarioError("faults.occlusion_window: an occluder needs a rendered measurement "
                            "(sensing.measurement.type: rendered)")
    if f.torque_limits and type(s.tool).type_name != "arm":
        raise ScenarioError("faults.torque_limits: apply to the arm (tool.type: arm)")
    if (f.measurement_faults or f.camera_delay is not None) and sensing.estimate != "observer":
        raise ScenarioError("faults: frame faults and camera_delay need the observer "
                            "(sensing.estimate: observer)")
    if sensing.estimate != "observer":
        return
    observer = sensing.observer
    step, period = observer.prediction_period, sensing.measurement_period
    timing = frame_timing(s)
    latency, where, own = timing.latency, timing.latency_field, timing.own_latency
    if latency < max(own, step) - 1e-12:
        reason = ("the edge tracker's result reaches the observer at the next capture"
                  if renders and tracking_step(sensing) == "last" else
                  "the observer reads a frame one step after it is shown at the earliest")
        raise ScenarioError(f"{where}: the true capture-to-observer latency must be at least "
                            f"{max(own, step):g} s ({reason}), got {latency:g}")
    age, parts = timing.oldest, timing.parts
    if f.timestamp_offset > latency + 1e-9:
        raise ScenarioError(
            f"faults.timestamp_offset: frames would be stamped after the observer reads them "
            f"(the latency is {latency:g} s, the offset {f.timestamp_offset:g} s); at most "
            f"{latency:g}")
    history = observer.history_length()
    if age > history + 1e-9:
        culprit = max(parts, key=parts.get)
        if culprit == "faults.late_frame_delay":
            # The lateness is the largest of the late frames' delay, an overtaking's period
            # and a step, plus the jitter: name the one that makes most of it.
            late = (period if f.late_frame_delay is None else f.late_frame_delay) \
                if f.late_frame_rate else 0.0
            overtaken = period + step if f.out_of_order_rate else 0.0
            culprit = max((("faults.late_frame_delay", late),
                           ("faults.out_of_order_rate", overtaken),
                           ("faults.latency_jitter", f.latency_jitter)), key=lambda x: x[1])[0]
        raise ScenarioError(
            f"{culprit}: frames would be up to {age:g} s old when the observer reads them "
            f"(latency {latency:g} s, lateness {parts['faults.late_frame_delay']:g} s, early "
            f"stamps {parts['faults.timestamp_offset']:g} s), beyond the observer's history of "
            f"{history:g} s (sensing.observer.history)")
