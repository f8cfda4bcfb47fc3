import pytest

from active_damping.diagrams.scenario.schema import SCENARIO_DIRECTORY, Scenario, ScenarioError, load_scenario


@pytest.mark.parametrize("name", sorted(p.stem for p in SCENARIO_DIRECTORY.glob("*.yaml")))
def test_every_shipped_scenario_loads(name):
    scenario = load_scenario(name)
    assert isinstance(scenario, Scenario)
    assert scenario.name == name


def test_overrides_reach_nested_fields_and_parse_values():
    scenario = load_scenario("ideal", {"controller.k3": "35", "environment.initial_state": "[0.01, 0]",
                                       "damping.two_sided": "true", "seed": 4})
    assert scenario.controller.k3 == 35.0
    assert scenario.environment.initial_state == [0.01, 0.0]
    assert scenario.damping.two_sided is True
    assert scenario.seed == 4


def test_truth_and_model_are_separate():
    scenario = load_scenario("ideal", {"model.damping": 6.0})
    assert scenario.environment.dampings == [3.0]
    assert scenario.model.damping == 6.0


@pytest.mark.parametrize("overrides, field", [
    ({"environment.colour": "red"}, "environment.colour: unknown field"),
    ({"controler.k3": 1.0}, "controler: unknown field"),
    ({"environment.masses": "[-10]"}, "environment.masses[0]: must be positive"),
    ({"model.mass": 0.0}, "model.mass: must be positive"),
    ({"controller.p4": 1.0}, "controller.p4: must be >= p3 / (4 k3 k4) = 25"),
    ({"controller.k4": -2.0}, "controller.k4: must be positive"),
    ({"controller.type": "pid"}, "controller.type: unknown controller type 'pid' (known: switched, full_state, hover"),
    ({"contact.type": "plastic"}, "contact.type: unknown contact model type 'plastic'"),
    ({"contact.exponent": 0.5, "contact.type": "hertz"}, "contact.exponent: must be >= 1"),
    ({"simulation.duration": "abc"}, "simulation.duration: expected float"),
    ({"environment.stiffnesses": "[1, 2]"}, "environment.stiffnesses: must have one entry per mass"),
    ({"contact_normal": "[0, 0, -2]"}, "contact_normal: must be a unit vector"),
    ({"controller.type": "switched", "controller.stationary_force": 40.0},
     "controller.stationary_force: must be below damping.max_force (35 N)"),
])
def test_bad_input_names_the_field(overrides, field):
    with pytest.raises(ScenarioError) as error:
        load_scenario("ideal", overrides)
    message = str(error.value)
    assert field in message
    assert "\n" not in message


def test_unknown_scenario_and_bad_yaml(tmp_path):
    with pytest.raises(ScenarioError, match="no scenario named"):
        load_scenario("does_not_exist")
    bad = tmp_path / "bad.yaml"
    bad.write_text("environment: {masses: [10.0]\n")
    with pytest.raises(ScenarioError, match="bad.yaml"):
        load_scenario(bad)
    odd = tmp_path / "odd.yaml"
    odd.write_text("simulation:\n  duration: 1.0\n  speed: 2\n")
    with pytest.raises(ScenarioError, match="simulation.speed: unknown field"):
        load_scenario(odd)
