"""Scenario files: inheritance, typed variants (their unions written out, one of one's own), the
old field names refused, the resolved scenario."""

import copy
import dataclasses
import typing
from dataclasses import dataclass, field

import pytest

from active_damping.diagrams.scenario.contacts import (
    ContactModelConfig, HertzContactConfig, LinearContactConfig, SmoothLinearContactConfig)
from active_damping.diagrams.scenario.controllers import (
    ForcePIControllerConfig, ForceRegulationControllerConfig, FullStateControllerConfig,
    HoverControllerConfig, ImpedanceControllerConfig, SwitchedControllerConfig)
from active_damping.diagrams.scenario.documents import dump_document, variant_names
from active_damping.diagrams.scenario.measurements import SyntheticMeasurementConfig
from active_damping.diagrams.scenario.schema import (
    Scenario, ScenarioError, load_scenario, scenario_from_data)
from active_damping.systems.plant.contact import LinearContact


def test_a_variant_states_only_what_differs_from_its_base():
    paper = load_scenario("paper")
    synthetic = load_scenario("paper_synthetic")
    assert isinstance(synthetic.sensing.measurement, SyntheticMeasurementConfig)
    # Everything else is the paper's.
    for name in ("environment", "contact", "model", "damping", "controller", "tool"):
        assert getattr(synthetic, name) == getattr(paper, name), name
    assert synthetic.sensing.observer == paper.sensing.observer
    undamped = load_scenario("paper_undamped")
    assert isinstance(undamped.controller, HoverControllerConfig)
    # The fields the hover law shares with the switched law come from the base.
    assert undamped.controller.hover_z3 == paper.controller.hover_z3


def test_a_user_file_inherits_from_a_shipped_scenario(tmp_path):
    mine = tmp_path / "heavy.yaml"
    mine.write_text("base: paper_synthetic\ndescription: a heavier box\n"
                    "environment:\n  masses: [12.0]\n")
    scenario = load_scenario(mine)
    assert scenario.name == "heavy"
    assert scenario.environment.masses == [12.0]
    assert scenario.environment.stiffnesses == [2000.0]
    assert isinstance(scenario.sensing.measurement, SyntheticMeasurementConfig)
    nested = tmp_path / "heavier.yaml"
    nested.write_text("base: heavy.yaml\nenvironment:\n  masses: [13.0]\n")
    assert load_scenario(nested).environment.masses == [13.0]


def test_inheritance_in_a_circle_is_refused(tmp_path):
    (tmp_path / "a.yaml").write_text("base: b.yaml\n")
    (tmp_path / "b.yaml").write_text("base: a.yaml\n")
    with pytest.raises(ScenarioError, match="inherit in a circle"):
        load_scenario(tmp_path / "a.yaml")


def test_changing_a_variant_type_keeps_the_shared_fields_and_drops_the_others():
    # The paper's switched law has approach_speed and stationary_force; the hover law does not.
    scenario = load_scenario("paper", {"controller.type": "hover"})
    assert isinstance(scenario.controller, HoverControllerConfig)
    assert scenario.controller.hover_z3 == -0.05
    # Back to the switched law with a field of its own, in one layer of overrides.
    scenario = load_scenario("paper_undamped", {"controller.type": "switched",
                                                "controller.stationary_force": 12.0})
    assert isinstance(scenario.controller, SwitchedControllerConfig)
    assert scenario.controller.stationary_force == 12.0
    # A type given by its name alone.
    assert isinstance(load_scenario("paper", {"sensing.measurement": "synthetic"})
                      .sensing.measurement, SyntheticMeasurementConfig)


def test_a_field_of_another_variant_is_unknown():
    with pytest.raises(ScenarioError, match="controller.approach_speed: unknown field"):
        load_scenario("ideal", {"controller.approach_speed": 0.05})
    with pytest.raises(ScenarioError, match="contact.transition: unknown field"):
        load_scenario("paper", {"contact.transition": 0.001})


@pytest.mark.parametrize("old, message", [
    ("controller.kind", "controller.kind: unknown field"),
    ("contact.model", "contact.model: unknown field"),
    ("sensing.camera.noise_sigma", "sensing.camera: unknown field"),
    ("sensing.tracking_offset", "sensing.tracking_offset: unknown field"),
    ("tool.robot", "tool.robot: unknown field"),
])
def test_the_old_field_names_are_unknown(old, message):
    with pytest.raises(ScenarioError, match=message):
        load_scenario("paper", {old: "hover" if old == "controller.kind" else 1.0})


def test_the_resolved_scenario_loads_back_to_the_same_tree(tmp_path):
    for name, overrides in (("paper", {"seed": 3, "environment.masses": [11.0]}),
                            ("paper_synthetic", {}), ("arm_ideal", {}), ("ideal", {})):
        scenario = load_scenario(name, overrides)
        path = tmp_path / f"{name}.yaml"
        path.write_text(dump_document(scenario.resolved_document()))
        assert load_scenario(path) == scenario


def test_a_variant_of_ones_own_is_one_class_and_one_line_of_the_union():
    """Adding a contact model: a config class with its ``type_name``, listed in the field's
    Union (here in a schema derived from Scenario, as a user's package would do)."""

    @dataclass
    class DoubledLinearConfig(ContactModelConfig):
        type_name = "doubled_linear"
        stiffness: float = 5000.0

        def build(self):
            return LinearContact(2.0 * self.stiffness)

    @dataclass
    class MyScenario(Scenario):
        contact: typing.Union[LinearContactConfig, SmoothLinearContactConfig,
                              HertzContactConfig, DoubledLinearConfig] = field(
            default_factory=LinearContactConfig)

    scenario = load_scenario("ideal", {"contact.type": "doubled_linear", "contact.stiffness": 4e3},
                             schema=MyScenario)
    assert isinstance(scenario, MyScenario) and isinstance(scenario.contact, DoubledLinearConfig)
    assert scenario.contact.build().stiffness(0.001) == 8000.0
    # The shipped schema does not know it, and an unknown type is never a fallback.
    with pytest.raises(ScenarioError, match="contact.type: unknown contact model type "
                                            "'doubled_linear'"):
        load_scenario("ideal", {"contact.type": "doubled_linear"})
    with pytest.raises(ScenarioError, match="unknown contact model type 'quadratic'"):
        load_scenario("ideal", {"contact.type": "quadratic"}, schema=MyScenario)


def test_the_variant_fields_write_their_unions_out():
    hints = typing.get_type_hints(Scenario)
    assert typing.get_args(hints["controller"]) == (
        SwitchedControllerConfig, FullStateControllerConfig, HoverControllerConfig,
        ForceRegulationControllerConfig, ImpedanceControllerConfig, ForcePIControllerConfig)
    assert variant_names(Scenario, "tool") == ["ideal", "arm"]


def test_the_system_defaults_are_the_scenario_defaults():
    """One source per parameter: a default config and a system made without arguments agree."""
    from active_damping.systems.control.backstepping import HoverLaw, HoverParameters, SwitchedDampingParameters
    from active_damping.systems.control.controllers import SwitchedDampingController
    from active_damping.systems.control.damping import DampingFunction, DampingParameters
    from active_damping.systems.estimation.observer import MultiRateKalmanObserver, ObserverParameters

    h = DampingFunction(10000.0)
    assert dataclasses.asdict(h.parameters) == dataclasses.asdict(DampingParameters())
    controller = SwitchedDampingController(10.0, 2000.0, 6.0, LinearContact(1e4), h)
    defaults = SwitchedDampingParameters()
    assert controller.law.approach_speed == defaults.approach_speed
    assert controller.control_period == defaults.control_period
    assert controller.start_time == defaults.start_time
    hover = HoverLaw()
    assert (hover.position, hover.stiffness, hover.damping) == dataclasses.astuple(
        HoverParameters())
    observer = MultiRateKalmanObserver(10.0, 2000.0, 6.0, [1.0, 0.0, 0.2])
    assert observer.filter.prediction_period == ObserverParameters().prediction_period
    assert observer.model.force_noise_density == ObserverParameters().force_noise_density


def test_scenario_from_data_names_the_field():
    with pytest.raises(ScenarioError, match="environment.masses: expected a list"):
        scenario_from_data({"environment": {"masses": 3.0}})
    scenario = scenario_from_data({"contact": {"type": "linear", "stiffness": 5e3}})
    assert scenario.contact == LinearContactConfig(stiffness=5e3)


def test_scenario_from_data_leaves_the_callers_data_as_it_was():
    """Merging and overrides work on copies: the same data loads again, to the same scenario."""
    data = {"sensing": {"measurement": {"camera": {"noise_sigma": 4.0}}},
            "contact": {"type": "linear"}}
    original = copy.deepcopy(data)
    first = scenario_from_data(data, {"sensing.measurement.camera.seed": 3})
    assert data == original
    again = scenario_from_data(data, {"sensing.measurement.camera.seed": 3})
    assert again.resolved_document() == first.resolved_document()
    assert first.sensing.measurement.camera.noise_sigma == 4.0


def test_the_d_error_can_sit_in_the_law_only():
    """model.observer_damping: the observer's damping apart from the law's (None: the law's)."""
    from active_damping.diagrams.builder import build_diagram
    both = load_scenario("paper_synthetic")
    law_only = load_scenario("paper_synthetic", {"model.observer_damping": 3.0})
    assert both.model.damping_of_observer() == both.model.damping == 6.0
    assert law_only.model.damping_of_observer() == 3.0 and law_only.model.damping == 6.0
    for scenario, expected in ((both, 6.0), (law_only, 3.0)):
        built = build_diagram(scenario)
        assert list(built.observer.model.environment.dampings) == [expected]
        assert built.controller.system.law.damping == 6.0
    with pytest.raises(ScenarioError, match="model.observer_damping: must be non-negative"):
        load_scenario("paper_synthetic", {"model.observer_damping": -1.0})
