"""The multibody plant as the truth: the workpiece on its mount, the tool's body, its force sensor
and Drake's contact (systems/plant/multibody.py), checked alone and against the lumped chain."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from active_damping import ScenarioError, load_scenario, simulate
from active_damping.diagrams.scenario.documents import variant_names
from active_damping.diagrams.scenario.schema import Scenario
from active_damping.systems.plant.multibody import ContactMaterial, add_workpiece_plant
from active_damping.systems.plant.workpiece import unit_vector

NOMINAL = np.array([1.0, 0.0, 0.2])
DOWN = np.array([0.0, 0.0, -1.0])


def _workpiece(masses=(10.0,), stiffnesses=(2000.0,), dampings=(3.0,), tool=False,
               point_force=True, material=None, **kwargs):
    builder = DiagramBuilder()
    workpiece = add_workpiece_plant(builder, masses, stiffnesses, dampings, NOMINAL, 0.4, DOWN,
                                    **kwargs)
    if tool:
        workpiece.add_tool_body(material or ContactMaterial())
    ports = workpiece.finalize(builder, point_force=point_force)
    for name, port in ports.outputs.items():
        builder.ExportOutput(port, name)
    for name, inputs in ports.inputs.items():
        builder.ExportInput(inputs[0], name)
    diagram = builder.Build()
    return workpiece, diagram


def _simulate(diagram, workpiece, duration, inputs=None, chain=None, tool=None):
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    for name, value in (inputs or {}).items():
        diagram.GetInputPort(name).FixValue(context, value)
    if chain is not None:
        workpiece.set_chain_state(context, chain)
    if tool is not None:
        workpiece.set_tool_state(context, *tool)
    simulator.get_mutable_integrator().set_target_accuracy(1e-9)
    simulator.AdvanceTo(duration)
    return context


def test_the_loaded_box_rests_at_its_nominal_centre_under_gravity():
    # The spring's free length carries the weight: from rest, nothing moves.
    workpiece, diagram = _workpiece(masses=(10.0, 4.0), stiffnesses=(2000.0, 800.0),
                                    dampings=(3.0, 1.0))
    context = _simulate(diagram, workpiece, 1.0, {"point_force": [0.0]})
    np.testing.assert_allclose(diagram.GetOutputPort("environment_state").Eval(context), [0, 0],
                               atol=1e-9)
    np.testing.assert_allclose(diagram.GetOutputPort("box_position").Eval(context), NOMINAL,
                               atol=1e-9)
    # Without the free length the box would sag m g / k = 49 mm: the spring holds 98.1 N.
    plant = workpiece.plant
    from pydrake.multibody.tree import ForceElementIndex
    elements = [plant.get_force_element(ForceElementIndex(i))
                for i in range(plant.num_force_elements())]
    spring = [element for element in elements if type(element).__name__ == "PrismaticSpring"]
    # The box's spring carries the box; the one below it both masses.
    free = {element.joint().name(): element.nominal_position() for element in spring}
    assert free == pytest.approx({"mount_1": -10.0 * 9.81 / 2000.0,
                                  "mount_2": -14.0 * 9.81 / 800.0})


def test_the_chain_follows_the_lumped_model_and_a_steady_force_compresses_it():
    workpiece, diagram = _workpiece()
    context = _simulate(diagram, workpiece, 0.05, {"point_force": [0.0]}, chain=[0.02, 0.1])
    # m x'' = -k x - d x' + f: against the closed form over a short time at tight accuracy.
    from scipy.integrate import solve_ivp
    exact = solve_ivp(lambda t, y: [y[1], (-2000 * y[0] - 3 * y[1]) / 10.0], (0, 0.05),
                      [0.02, 0.1], rtol=1e-11, atol=1e-13).y[:, -1]
    np.testing.assert_allclose(diagram.GetOutputPort("environment_state").Eval(context), exact,
                               atol=1e-8)
    # A 20 N force along n holds the box 10 mm in, damped to rest.
    workpiece, diagram = _workpiece(dampings=(200.0,))
    context = _simulate(diagram, workpiece, 5.0, {"point_force": [20.0]})
    np.testing.assert_allclose(diagram.GetOutputPort("environment_state").Eval(context),
                               [0.01, 0.0], atol=2e-6)


def test_a_mount_off_the_normal_moves_the_box_along_its_axis():
    axis = unit_vector([np.sin(np.radians(15)), 0.0, -np.cos(np.radians(15))], "axis")
    workpiece, diagram = _workpiece(mount_axis=axis)
    context = _simulate(diagram, workpiece, 0.0, {"point_force": [0.0]}, chain=[0.02, 0.0])
    # x1 = 20 mm along the axis: z1 its projection on n, the centre moved along the axis.
    np.testing.assert_allclose(diagram.GetOutputPort("environment_state").Eval(context),
                               [0.02 * np.cos(np.radians(15)), 0.0], atol=1e-12)
    np.testing.assert_allclose(diagram.GetOutputPort("box_position").Eval(context),
                               NOMINAL + 0.02 * axis, atol=1e-12)
    with pytest.raises(ValueError, match="mount_axis must not have zero length"):
        _workpiece(mount_axis=[0.0, 0.0, 0.0])


def test_a_force_off_centre_tilts_the_box_on_its_bushing():
    workpiece, diagram = _workpiece(dampings=(200.0,), tilt_stiffness=2000.0, tilt_damping=20.0,
                                    contact_offset=[0.03, 0.0, 0.0])
    context = _simulate(diagram, workpiece, 5.0, {"point_force": [20.0]})
    plant_context = workpiece.plant.GetMyContextFromRoot(context)
    R = workpiece.box.EvalPoseInWorld(plant_context).rotation()
    # 20 N at 30 mm about a pivot 0.4 m below the pressed face: 0.6 N m against 2000 N m/rad
    # (and the force's own lever as the box turns): about 0.3 mrad about y.
    angle = R.ToRollPitchYaw().pitch_angle()
    assert abs(angle) == pytest.approx(20.0 * 0.03 / 2000.0, rel=0.1)
    z1, z2 = diagram.GetOutputPort("environment_state").Eval(context)
    # The pressed point moves in by the spring's 10 mm and the turn's 30 mm x angle.
    assert z1 == pytest.approx(0.01 + 0.03 * abs(angle), abs=2e-5)
    assert abs(z2) < 1e-6


def test_the_weld_sensor_reads_the_contact_force_and_the_log_the_contact():
    # The tool body pressed into the box and held: the contact force, the weld's reaction (its
    # tip's weight and inertia taken out) and the box's spring all agree at rest.
    workpiece, diagram = _workpiece(tool=True, point_force=False)
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    # The drive holds the carriage still (u = 0) with a measured force of 30 N fed forward.
    diagram.GetInputPort("tool_acceleration").FixValue(context, [0.0])
    diagram.GetInputPort("measured_force").FixValue(context, [30.0])
    # The 30 N is held where the box is pressed 15 mm in and the tip 3 mm into it.
    workpiece.set_chain_state(context, [0.015, 0.0])
    workpiece.set_tool_state(context, 0.018, 0.0)
    force = diagram.GetOutputPort("contact_force").Eval(context)[0]
    assert force == pytest.approx(10000.0 * 0.003, rel=1e-9)
    assert diagram.GetOutputPort("sensor_force").Eval(context)[0] == pytest.approx(force, rel=1e-9)
    wrench = diagram.GetOutputPort("sensor_wrench").Eval(context)
    # On the tip from the carriage: pushing it along +n with the contact force, holding its weight.
    np.testing.assert_allclose(wrench[3:], [0.0, 0.0, -30.0 + 0.05 * 9.81], atol=1e-9)
    np.testing.assert_allclose(diagram.GetOutputPort("tool_state").Eval(context), [0.018, 0])
    np.testing.assert_allclose(diagram.GetOutputPort("tool_position").Eval(context),
                               NOMINAL + DOWN * (0.018 - 0.2), atol=1e-12)


def test_the_drive_makes_the_tool_a_double_integrator_in_free_space():
    workpiece, diagram = _workpiece(tool=True, point_force=False)
    context = _simulate(diagram, workpiece, 0.2, {"tool_acceleration": [0.5],
                                                  "measured_force": [0.0]}, tool=(-0.05, 0.0))
    # z3 = -0.05 + u t^2 / 2 (gravity carried by the drive).
    np.testing.assert_allclose(diagram.GetOutputPort("tool_state").Eval(context),
                               [-0.05 + 0.25 * 0.04, 0.1], atol=1e-9)
    assert diagram.GetOutputPort("contact_force").Eval(context)[0] == 0.0


def test_hydroelastic_contact_presses_with_a_patch():
    material = ContactMaterial(model="hydroelastic", hydroelastic_modulus=2.0e6)
    builder = DiagramBuilder()
    workpiece = add_workpiece_plant(builder, [10.0], [2000.0], [3.0], NOMINAL, 0.4, DOWN,
                                    contact_model="hydroelastic_with_fallback")
    workpiece.add_tool_body(material)
    ports = workpiece.finalize(builder)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    ports.inputs["tool_acceleration"][0].FixValue(
        diagram.GetSubsystemContext(ports.inputs["tool_acceleration"][0].get_system(), context),
        [0.0])
    ports.inputs["measured_force"][0].FixValue(
        diagram.GetSubsystemContext(ports.inputs["measured_force"][0].get_system(), context),
        [0.0])
    workpiece.set_tool_state(context, 0.002, 0.0)
    force_port = ports.outputs["contact_force"]
    force = force_port.Eval(diagram.GetSubsystemContext(force_port.get_system(), context))[0]
    results = workpiece.plant.get_contact_results_output_port().Eval(
        workpiece.plant.GetMyContextFromRoot(context))
    assert results.num_hydroelastic_contacts() == 1
    assert results.num_point_pair_contacts() == 0
    assert force > 1.0


def _compare(name, one, multibody):
    lumped = simulate(load_scenario(name, one))
    drake = simulate(load_scenario(name, multibody))
    return lumped, drake


def test_the_two_plants_agree_with_the_true_state():
    # The full-state law of `ideal` with the paper's linear contact: Drake's point contact with
    # that stiffness, no dissipation, on axis.
    base = {"contact.type": "linear", "contact.stiffness": 10000.0}
    lumped, drake = _compare("ideal", base, {
        "environment.type": "multibody", "contact.type": "drake",
        "contact.point_stiffness": 10000.0})
    assert np.max(np.abs(lumped.z1 - drake.z1)) < 5e-5
    assert np.max(np.abs(lumped.contact_force - drake.contact_force)) < 0.5
    # The switched law with the true state, on the ideal tool.
    paper = {"tool.type": "ideal", "sensing.estimate": "truth"}
    lumped, drake = _compare("paper_synthetic", {**base, **paper}, {
        **paper, "environment.type": "multibody", "contact.type": "drake",
        "contact.point_stiffness": 10000.0})
    assert np.max(np.abs(lumped.z1 - drake.z1)) < 5e-5
    assert np.max(np.abs(lumped.contact_force - drake.contact_force)) < 0.5
    assert drake.metrics()["passed"] and lumped.metrics()["passed"]


def test_a_scalar_law_on_the_multibody_box_is_the_lumped_chain():
    lumped, drake = _compare("ideal", {}, {"environment.type": "multibody"})
    assert np.max(np.abs(lumped.z1 - drake.z1)) < 1e-9
    assert np.max(np.abs(lumped.contact_force - drake.contact_force)) < 1e-6


@pytest.mark.parametrize("overrides, message", [
    ({"contact.static_friction": -0.5}, "contact.static_friction: must be non-negative"),
    ({"contact.hydroelastic_modulus": 0.0}, "contact.hydroelastic_modulus: must be positive"),
    ({"contact.plant.time_step": 0.01}, "contact.plant.time_step: must not be longer than the "
                                        "control period"),
    ({"contact.tip": "probe"}, "contact.tip: a flat probe needs hydroelastic contact"),
    ({"environment.mount_axis": [0.0, 0.0, 0.0]}, "environment.mount_axis: must not have zero "
                                                  "length"),
    ({"environment.type": "lumped"}, "contact.type: drake needs environment.type: multibody"),
    ({"contact.plant.discrete_contact_approximation": "fast"},
     "contact.plant.discrete_contact_approximation: must be one of"),
])
def test_bad_multibody_input_names_the_field(overrides, message):
    with pytest.raises(ScenarioError, match=message.replace("(", r"\(").replace(")", r"\)")):
        load_scenario("paper_drake_synthetic", overrides)


def test_a_mount_across_the_normal_is_refused():
    with pytest.raises(ScenarioError, match="environment.mount_axis: must point along the "
                                            "contact normal within 78 deg, got 90 deg"):
        load_scenario("paper_drake_synthetic", {"environment.mount_axis": [1.0, 0.0, 0.0]})


def test_a_mount_off_the_normal_trips_with_a_cause_and_the_energy_account_closes():
    # The box swings along an axis 15 deg off the normal the model assumes: the observer's frames
    # disagree with its estimate, the supervisor trips on that and says so, the force stays
    # bounded, and the account (the plant's energy, the box moving along the axis) still closes.
    tilted = [float(np.sin(np.radians(15.0))), 0.0, -float(np.cos(np.radians(15.0)))]
    result = simulate(load_scenario("paper_drake_synthetic", {"environment.mount_axis": tilted}))
    metrics = result.metrics()
    assert not metrics["diverged"]
    assert [trip["cause"] for trip in metrics["supervisor_trips"]] == ["innovation"]
    assert metrics["peak_force"] < 60.0
    assert abs(metrics["energy_account_error"]) < 0.01


def test_the_workpiece_energy_is_the_plants_bodies_springs_and_bushing_about_rest():
    # Two masses under gravity, displaced and moving: the springs' free lengths cancel gravity
    # about rest, so E is the lumped chain's; the joints' damping takes d v^2 out.
    workpiece, diagram = _workpiece(masses=(10.0, 4.0), stiffnesses=(2000.0, 800.0),
                                    dampings=(3.0, 1.0))
    context = diagram.CreateDefaultContext()
    diagram.GetInputPort("point_force").FixValue(context, [0.0])
    assert diagram.GetOutputPort("energy").Eval(context) == pytest.approx(np.zeros(4), abs=1e-12)
    workpiece.set_chain_state(context, [0.02, 0.3, 0.005, -0.1])
    energy, damping, contact, friction = diagram.GetOutputPort("energy").Eval(context)
    assert energy == pytest.approx(0.5 * 10.0 * 0.3 ** 2 + 0.5 * 4.0 * 0.1 ** 2
                                   + 0.5 * 2000.0 * 0.015 ** 2 + 0.5 * 800.0 * 0.005 ** 2,
                                   rel=1e-9)
    assert damping == pytest.approx(3.0 * 0.4 ** 2 + 1.0 * 0.1 ** 2, rel=1e-9)
    assert (contact, friction) == (0.0, 0.0)
    # A box that tilts, without gravity: its turn's kinetic energy, the bushing's 0.5 k theta^2
    # and its damping's d theta'^2 count too.
    workpiece, diagram = _workpiece(tilt_stiffness=200.0, tilt_damping=2.0, gravity=(0, 0, 0))
    context = diagram.CreateDefaultContext()
    plant_context = workpiece.plant.GetMyMutableContextFromRoot(context)
    workpiece.tilt.set_angles(plant_context, [0.0, 0.02, 0.0])
    workpiece.tilt.set_angular_velocity(plant_context, [0.0, 0.5, 0.0])
    workpiece.set_chain_state(context, [0.01, 0.0])
    energy, damping, _, _ = diagram.GetOutputPort("energy").Eval(context)
    # The cube turns about a point 0.2 m from its centre: I = m s^2 / 6 + m 0.2^2 about it.
    inertia = 10.0 * 0.4 ** 2 / 6.0 + 10.0 * 0.2 ** 2
    assert energy == pytest.approx(0.5 * inertia * 0.5 ** 2 + 0.5 * 200.0 * 0.02 ** 2
                                   + 0.5 * 2000.0 * 0.01 ** 2, rel=1e-9)
    assert damping == pytest.approx(2.0 * 0.5 ** 2, rel=1e-9)


@pytest.mark.parametrize("controller", variant_names(Scenario, "controller"))
def test_the_plants_energy_account_closes_with_tilt_and_friction_for_every_controller(controller):
    # Pressed off centre on the tilting mount with friction 0.5: the plant's energy (the box's
    # turn and the bushing in it) against the contact's normal work, its friction's, the joint
    # damping's and the bushing's, each apart.
    overrides = {"controller.type": controller, "simulation.duration": 3.0}
    if controller == "hover":
        # The hover law never starts a damping law: no free space to tare the sensor in.
        overrides["sensing.force_tare.enabled"] = False
    result = simulate(load_scenario("paper_drake_offset_synthetic", overrides))
    metrics = result.metrics()
    assert not metrics["diverged"]
    assert abs(metrics["energy_account_error"]) < 0.01, metrics
    assert metrics["energy_removed_by_damper"] > 0.0
    if metrics["first_contact_time"] is None:
        assert controller == "hover"          # holds the tool off the box
        return
    # The tip slides on the face as the box rocks: friction takes energy out, far less than the
    # tool's push.
    assert 0.0 < metrics["energy_removed_by_friction"] < 0.1 * abs(
        metrics["energy_removed_by_tool"])


def test_the_arm_as_bodies_of_the_plant_follows_the_arm_on_the_lumped_plant():
    # The paper's arm with the switched law and the true state: on its own plant with the linear
    # law at its tip, and as bodies of the multibody plant touching the box through Drake's
    # point contact of the same stiffness, its tip welded on through the force sensor.
    truth = {"sensing.estimate": "truth"}
    lumped, drake = _compare("paper_synthetic", {
        **truth, "contact.type": "linear", "contact.stiffness": 10000.0}, {
        **truth, "environment.type": "multibody", "contact.type": "drake",
        "contact.point_stiffness": 10000.0})
    assert np.max(np.abs(lumped.z1 - drake.z1)) < 5e-5
    assert np.max(np.abs(lumped.contact_force - drake.contact_force)) < 0.5
    assert np.max(np.abs(lumped.z3 - drake.z3)) < 5e-5
    # The joints moved the same way.
    for i in (1, 2, 3):
        assert np.max(np.abs(lumped.extra[f"q{i}"] - drake.extra[f"q{i}"])) < 1e-4
    assert drake.metrics()["passed"] and lumped.metrics()["passed"]


def test_the_arms_links_touch_the_box_as_contact_and_the_sensor_sees_the_tip_alone():
    from active_damping.diagrams.builder import build_diagram
    built = build_diagram(load_scenario("paper_drake_arm_synthetic"))
    context = built.diagram.CreateDefaultContext()
    built.set_initial_conditions(context)
    workpiece = built.plant.workpiece
    plant = workpiece.plant
    systems = built.plant.environment.systems

    def evaluate(z3):
        # The arm at rest with its tip z3 into the resting box (the box at rest too).
        built.tool.set_initial_state(context, z3, 0.0)
        built.plant.set_environment_state(context, [0.0, 0.0])
        results = plant.get_contact_results_output_port().Eval(
            plant.GetMyContextFromRoot(context))
        bodies = {plant.get_body(info.bodyA_index()).name() for info in (
            results.point_pair_contact_info(i) for i in range(results.num_point_pair_contacts()))}
        bodies |= {plant.get_body(info.bodyB_index()).name() for info in (
            results.point_pair_contact_info(i) for i in range(results.num_point_pair_contacts()))}
        force = systems["contact"].get_output_port().Eval(
            systems["contact"].GetMyContextFromRoot(context))[0]
        sensed = systems["sensor"].GetOutputPort("force").Eval(
            systems["sensor"].GetMyContextFromRoot(context))[0]
        return bodies, force, sensed

    # The tip 2 mm in: the tip alone touches, and the sensor reads its 20 N.
    bodies, force, sensed = evaluate(0.002)
    assert bodies == {"box", "tool_tip"}
    assert force == pytest.approx(10000.0 * 0.002, rel=1e-6)
    assert sensed == pytest.approx(force, rel=1e-3)
    # Pushed 0.15 m in, the wrist's flange (its end 0.11 m behind the tip) is 40 mm inside the
    # box too: the box feels both, the sensor the tip's alone.
    bodies, force, sensed = evaluate(0.15)
    assert bodies == {"box", "tool_tip", "link3"}
    assert sensed == pytest.approx(10000.0 * 0.15, rel=1e-3)
    assert force == pytest.approx(10000.0 * (0.15 + 0.04), rel=1e-6)


def test_a_broken_arm_model_on_the_multibody_plant_names_the_field(tmp_path):
    broken = tmp_path / "arm.sdf"
    broken.write_text("<sdf version='1.9'><model name='arm'><link name='base'/>")
    from active_damping.diagrams.builder import build_diagram
    with pytest.raises(ScenarioError, match=r"^tool\.arm\.model: .* is not a usable arm model"):
        build_diagram(load_scenario("paper_drake_arm_synthetic",
                                    {"tool.arm.model": str(broken)}))
