"""The safety supervisor (systems/control/supervisor.py): its laws, the logic alone (trips, causes,
latching, resuming, escalation, the health test), the diagram's switch (the controller's command
exactly until a trip), and in a scenario: present everywhere, silent in the nominal runs, acting
on a real fault."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from active_damping.diagrams.running.simulation import simulate
from active_damping.diagrams.scenario.schema import ScenarioError, load_scenario
from active_damping.systems.control.supervisor import (
    FORCE_HOLD, NORMAL, RETREAT, ForceHoldLaw, RetreatLaw, SafetySupervisor, SupervisorParameters)

PERIOD = 0.004


# --- The laws -------------------------------------------------------------------------------------

def test_force_hold_closes_in_slowly_holds_the_force_and_yields_fast():
    law = ForceHoldLaw(15.0, gain=0.002, speed=0.05, velocity_gain=100.0, yield_speed=0.5,
                       limit=60.0)
    assert law.velocity(0.0) == 0.05                          # free space: closes in
    assert law.velocity(5.0) == pytest.approx(0.02)           # touching: gain * force error
    assert law.velocity(15.0) == 0.0                          # at the hold force: still
    assert law.velocity(-5.0) == 0.05                         # a negative reading is no force
    assert law.velocity(40.0) == pytest.approx(-0.05)         # pressed: backs off
    assert law.velocity(60.5) == -0.5                         # beyond the limit: yields outright
    assert ForceHoldLaw(40.0, 0.01, 0.05, 100.0).velocity(1.0) == 0.05   # closing-in limit
    assert ForceHoldLaw(0.0, 0.01, 0.05, 100.0).velocity(0.0) == 0.0     # nothing to hold
    # The velocity loop: u drives z4 to the desired speed.
    assert law.control(0.05, 0.0) == pytest.approx(0.0)
    assert law.control(0.0, 15.0) == 0.0 and law.control(0.1, 15.0) == pytest.approx(-10.0)


def test_retreat_backs_off_at_a_bounded_speed_and_stops_at_its_target():
    law = RetreatLaw(speed=0.05, velocity_gain=100.0, yield_speed=1.0)
    assert law.velocity(0.0, -0.05, measured_force=5.0) == -1.0   # touched: yields outright
    assert law.velocity(0.0, -0.05) == -0.05                  # far: at the speed limit
    assert law.velocity(-0.05, -0.05) == 0.0                  # there: still
    assert law.velocity(-0.049, -0.05) == pytest.approx(-0.025)
    # A double integrator under the law reaches the target without passing it.
    z3, z4, dt = 0.002, 0.1, 1e-4
    lowest = z3
    for _ in range(int(1.5 / dt)):
        z4 += law.control(z3, z4, -0.05) * dt
        z3 += z4 * dt
        lowest = min(lowest, z3)
        assert z4 >= -0.05 - 1e-3 or z3 > -0.04
    assert z3 == pytest.approx(-0.05, abs=1e-4) and lowest > -0.0505


# --- The logic alone --------------------------------------------------------------------------------

def logic_context(logic, force=0.0, tool=(0.0, 0.0), nis=None, fusion=0.0):
    """A context of ``logic`` (a SafetySupervisor: the logic with its inputs wired) with its
    inputs fixed."""
    context = logic.CreateDefaultContext()
    logic.get_command_input_port().FixValue(context, [0.0])
    logic.get_measured_force_input_port().FixValue(context, [force])
    logic.get_tool_state_input_port().FixValue(context, list(tool))
    if nis is not None:
        logic.get_recent_nis_input_port().FixValue(context, nis)
        logic.get_last_fusion_time_input_port().FixValue(context, [fusion])
    return context


def safe_command(supervisor, context):
    logic = supervisor.logic
    return logic.get_safe_command_output_port().Eval(logic.GetMyContextFromRoot(context))[0]


def test_a_force_above_the_limit_trips_once_and_latches():
    logic = SafetySupervisor(SupervisorParameters(max_force=60.0), PERIOD, hold_force=15.0)
    context = logic_context(logic, force=59.0)
    simulator = Simulator(logic, context)
    simulator.AdvanceTo(0.1)
    assert logic.mode(context) == NORMAL and logic.trips(context) == []
    assert logic.get_tool_acceleration_output_port().Eval(context)[0] == 0.0   # the command
    logic.get_measured_force_input_port().FixValue(context, [61.0])
    simulator.AdvanceTo(0.105)                 # the update at 0.1 (AdvanceTo(0.1) stopped before it)
    assert logic.mode(context) == FORCE_HOLD
    trips = logic.trips(context)
    assert len(trips) == 1 and trips[0]["cause"] == "max_force"
    assert trips[0]["time"] == pytest.approx(0.1) and trips[0]["value"] == 61.0
    assert logic.get_tool_acceleration_output_port().Eval(context)[0] == pytest.approx(-100.0)
    # Above the limit the force hold yields at once: u = 100 (-1 - 0).
    assert safe_command(logic, context) == pytest.approx(-100.0)
    # The force back to normal: still in force hold (latched), holding 15 N.
    logic.get_measured_force_input_port().FixValue(context, [15.0])
    logic.get_tool_state_input_port().FixValue(context, [0.0, 0.01])
    simulator.AdvanceTo(0.2)
    assert logic.mode(context) == FORCE_HOLD and len(logic.trips(context)) == 1
    assert safe_command(logic, context) == pytest.approx(-1.0)


def test_a_force_above_the_limit_again_in_force_hold_escalates_to_the_retreat():
    logic = SafetySupervisor(SupervisorParameters(max_force=60.0), PERIOD, hold_force=15.0)
    context = logic_context(logic, force=70.0)
    simulator = Simulator(logic, context)
    simulator.AdvanceTo(0.01)
    assert logic.mode(context) == FORCE_HOLD
    logic.get_measured_force_input_port().FixValue(context, [20.0])
    simulator.AdvanceTo(0.05)
    assert logic.mode(context) == FORCE_HOLD
    logic.get_measured_force_input_port().FixValue(context, [61.0])
    simulator.AdvanceTo(0.06)
    assert logic.mode(context) == RETREAT
    # Touched in the retreat, the tool yields outright: u = 100 (-1 - 0).
    assert safe_command(logic, context) == pytest.approx(-100.0)


def test_a_force_that_stays_above_the_limit_in_force_hold_escalates_to_the_retreat():
    parameters = SupervisorParameters(max_force=60.0, escalate_after=0.02, retreat_distance=0.05)
    logic = SafetySupervisor(parameters, PERIOD, hold_force=15.0)
    context = logic_context(logic, force=70.0, tool=(0.003, 0.0))
    simulator = Simulator(logic, context)
    simulator.AdvanceTo(0.03)
    assert logic.mode(context) == RETREAT
    assert [trip["cause"] for trip in logic.trips(context)] == ["max_force",
                                                                 "max_force_in_safe_mode"]
    # Pressed in the retreat (70 N), it yields at 1 m/s; let go, it heads for 50 mm short of
    # where the tool was.
    assert safe_command(logic, context) == pytest.approx(-100.0)
    logic.get_measured_force_input_port().FixValue(context, [0.0])
    simulator.AdvanceTo(0.04)
    assert safe_command(logic, context) == pytest.approx(100.0 * -0.05)


def test_the_safe_mode_is_the_one_asked_for():
    logic = SafetySupervisor(SupervisorParameters(safe_mode="retreat"), PERIOD, hold_force=15.0)
    context = logic_context(logic, force=100.0)
    Simulator(logic, context).AdvanceTo(0.01)
    assert logic.mode(context) == RETREAT


def test_the_health_test_trips_on_innovations_and_on_a_lost_camera_from_the_start_time():
    parameters = SupervisorParameters(nis_window=16, nis_threshold=100.0, nis_fraction=0.8,
                                      max_frame_age=0.5)
    logic = SafetySupervisor(parameters, PERIOD, start_time=1.0, hold_force=15.0, health=True)
    assert logic.logic.health_failure(2.0, np.full(16, 3.0), 1.9) is None
    # 13 of the last 16 frames far off (0.81): lost; 12 (0.75), as outliers can be: not.
    nis = np.full(16, 3.0)
    nis[:13] = 500.0
    assert logic.logic.health_failure(2.0, nis, 1.9) == ("innovation", 13 / 16)
    nis[12] = 3.0
    assert logic.logic.health_failure(2.0, nis, 1.9) is None
    nis[12] = 100.0                       # at the threshold is not beyond it
    assert logic.logic.health_failure(2.0, nis, 1.9) is None
    # Fewer frames than the window so far: no verdict on the innovations.
    partial = np.full(16, np.nan)
    partial[:14] = 1e4
    assert logic.logic.health_failure(2.0, partial, 1.9) is None
    assert logic.logic.health_failure(2.0, np.full(16, 3.0), 1.4) == ("no_frames", pytest.approx(0.6))
    assert logic.logic.health_failure(0.6, np.full(16, np.nan), np.nan) == ("no_frames", 0.6)
    # In a context: nothing before the start time, then the trip.
    nis[12] = 500.0
    context = logic_context(logic, force=10.0, nis=nis, fusion=0.0)
    simulator = Simulator(logic, context)
    simulator.AdvanceTo(0.99)
    assert logic.mode(context) == NORMAL
    simulator.AdvanceTo(1.01)
    assert logic.mode(context) == FORCE_HOLD
    assert logic.trips(context)[0]["cause"] == "innovation"
    assert logic.trips(context)[0]["time"] == pytest.approx(1.0)


# --- Resuming after a trip ---------------------------------------------------------------------------

def under_way(logic, force, until, tool=(0.0, 0.0), **inputs):
    """A context of ``logic`` and its simulator, the task settled (the measured force at the
    hold force, 15 N) from the start to ``until``, then ``force``."""
    context = logic_context(logic, force=15.0, tool=tool, **inputs)
    simulator = Simulator(logic, context)
    simulator.AdvanceTo(until)
    logic.get_measured_force_input_port().FixValue(context, [force])
    return context, simulator


def test_the_safe_mode_hands_the_command_back_after_a_calm_of_resume_after():
    logic = SafetySupervisor(SupervisorParameters(max_force=60.0, resume_after=0.1), PERIOD,
                             hold_force=15.0)
    context, simulator = under_way(logic, 61.0, 0.2)
    logic.get_command_input_port().FixValue(context, [0.25])
    simulator.AdvanceTo(0.202)                 # the trip at 0.2, 0.2 s into the task
    assert logic.mode(context) == FORCE_HOLD
    logic.get_measured_force_input_port().FixValue(context, [15.0])
    simulator.AdvanceTo(0.298)                 # calm since the trip: not long enough yet
    assert logic.mode(context) == FORCE_HOLD
    simulator.AdvanceTo(0.302)
    assert logic.mode(context) == NORMAL
    (trip,) = logic.trips(context)
    assert trip["cause"] == "max_force" and trip["resumed"] == pytest.approx(0.3)
    assert logic.get_tool_acceleration_output_port().Eval(context)[0] == 0.25   # the command
    # Watching again: a force above the limit trips again, and before the task has settled again
    # (in the band since 0.304) this trip latches.
    simulator.AdvanceTo(0.31)
    logic.get_measured_force_input_port().FixValue(context, [61.0])
    simulator.AdvanceTo(0.314)
    logic.get_measured_force_input_port().FixValue(context, [15.0])
    simulator.AdvanceTo(1.0)
    assert logic.mode(context) == FORCE_HOLD and len(logic.trips(context)) == 2
    assert "resumed" not in logic.trips(context)[1]


def test_a_trip_before_the_task_settled_latches():
    # A controller that cannot hold the contact (a wrong model, a biased camera) trips as the
    # task begins: handing it back would only press again.
    logic = SafetySupervisor(SupervisorParameters(max_force=60.0, resume_after=0.1), PERIOD,
                             hold_force=15.0)
    context, simulator = under_way(logic, 61.0, 0.05)
    simulator.AdvanceTo(0.06)
    logic.get_measured_force_input_port().FixValue(context, [15.0])
    simulator.AdvanceTo(1.0)
    assert logic.mode(context) == FORCE_HOLD and "resumed" not in logic.trips(context)[0]
    # Never settled at all (the force never near the hold force): the same.
    logic = SafetySupervisor(SupervisorParameters(max_force=60.0, resume_after=0.1), PERIOD,
                             hold_force=15.0)
    context = logic_context(logic, force=10.0)
    simulator = Simulator(logic, context)
    simulator.AdvanceTo(0.3)
    logic.get_measured_force_input_port().FixValue(context, [61.0])
    simulator.AdvanceTo(0.31)
    logic.get_measured_force_input_port().FixValue(context, [10.0])
    simulator.AdvanceTo(1.0)
    assert logic.mode(context) == FORCE_HOLD


def test_a_force_above_the_limit_in_the_safe_mode_starts_the_calm_again():
    parameters = SupervisorParameters(max_force=60.0, safe_mode="retreat", resume_after=0.1)
    logic = SafetySupervisor(parameters, PERIOD, hold_force=15.0)
    context, simulator = under_way(logic, 70.0, 0.2)
    simulator.AdvanceTo(0.202)
    assert logic.mode(context) == RETREAT
    logic.get_measured_force_input_port().FixValue(context, [0.0])
    simulator.AdvanceTo(0.25)
    logic.get_measured_force_input_port().FixValue(context, [70.0])    # touched at 0.252
    simulator.AdvanceTo(0.254)
    logic.get_measured_force_input_port().FixValue(context, [0.0])
    simulator.AdvanceTo(0.35)
    assert logic.mode(context) == RETREAT      # 0.1 s after the touch, not after the trip
    simulator.AdvanceTo(0.358)
    assert logic.mode(context) == NORMAL
    assert logic.trips(context)[0]["resumed"] == pytest.approx(0.352)


def test_a_failing_health_test_holds_the_resume_back():
    parameters = SupervisorParameters(nis_window=16, resume_after=0.2)
    logic = SafetySupervisor(parameters, PERIOD, hold_force=15.0, health=True)
    context, simulator = under_way(logic, 15.0, 0.3, nis=np.full(16, 3.0), fusion=0.0)
    logic.get_recent_nis_input_port().FixValue(context, np.full(16, 500.0))
    logic.get_last_fusion_time_input_port().FixValue(context, [0.3])
    simulator.AdvanceTo(0.322)
    assert logic.mode(context) == FORCE_HOLD
    assert logic.trips(context)[0]["cause"] == "innovation"
    simulator.AdvanceTo(0.6)
    assert logic.mode(context) == FORCE_HOLD    # the estimate still far from the frames
    logic.get_recent_nis_input_port().FixValue(context, np.full(16, 3.0))
    logic.get_last_fusion_time_input_port().FixValue(context, [0.6])
    simulator.AdvanceTo(0.75)                   # the last failing check at 0.56
    assert logic.mode(context) == FORCE_HOLD
    simulator.AdvanceTo(0.77)
    assert logic.mode(context) == NORMAL
    assert logic.trips(context)[0]["resumed"] == pytest.approx(0.76)


def test_after_max_resumes_the_next_trip_latches():
    parameters = SupervisorParameters(max_force=60.0, resume_after=0.02, max_resumes=1)
    logic = SafetySupervisor(parameters, PERIOD, hold_force=15.0)
    context, simulator = under_way(logic, 61.0, 0.1)
    simulator.AdvanceTo(0.102)
    logic.get_measured_force_input_port().FixValue(context, [15.0])
    simulator.AdvanceTo(0.13)
    assert logic.mode(context) == NORMAL
    simulator.AdvanceTo(0.2)                    # settled again at 0.144
    logic.get_measured_force_input_port().FixValue(context, [61.0])
    simulator.AdvanceTo(0.202)
    logic.get_measured_force_input_port().FixValue(context, [15.0])
    simulator.AdvanceTo(1.0)
    assert logic.mode(context) == FORCE_HOLD
    trips = logic.trips(context)
    assert len(trips) == 2 and "resumed" in trips[0] and "resumed" not in trips[1]


@pytest.mark.parametrize("changes,field", [
    (dict(max_force=0.0), "max_force"), (dict(safe_mode="stop"), "safe_mode"),
    (dict(nis_window=20), "nis_window"), (dict(nis_window=0), "nis_window"),
    (dict(nis_threshold=-1.0), "nis_threshold"), (dict(max_frame_age=0.0), "max_frame_age"),
    (dict(nis_fraction=0.0), "nis_fraction"), (dict(nis_fraction=1.5), "nis_fraction"),
    (dict(hold_force=70.0), "hold_force"), (dict(yield_speed=0.0), "yield_speed"),
    (dict(resume_after=0.0), "resume_after"), (dict(max_resumes=-1), "max_resumes"),
    (dict(max_resumes=4), "max_resumes"), (dict(max_resumes=1.5), "max_resumes")])
def test_invalid_parameters_name_the_field(changes, field):
    with pytest.raises(ValueError, match=f"^{field}:"):
        SupervisorParameters(**changes).validate()


# --- The switch -----------------------------------------------------------------------------------

def switch_diagram(command, force):
    builder = DiagramBuilder()
    supervisor = builder.AddSystem(SafetySupervisor(SupervisorParameters(), PERIOD,
                                                    hold_force=15.0))
    for port, value in ((supervisor.get_command_input_port(), [command]),
                        (supervisor.get_measured_force_input_port(), [force]),
                        (supervisor.get_tool_state_input_port(), [0.0, 0.02])):
        source = builder.AddSystem(ConstantVectorSource(value))
        builder.Connect(source.get_output_port(), port)
    builder.ExportOutput(supervisor.get_tool_acceleration_output_port(), "u")
    builder.ExportOutput(supervisor.get_mode_output_port(), "mode")
    return builder.Build(), supervisor


def test_the_switch_passes_the_command_on_exactly_until_a_trip():
    command = 1.2345678901234567
    diagram, supervisor = switch_diagram(command, force=30.0)
    simulator = Simulator(diagram)
    simulator.AdvanceTo(0.5)
    context = simulator.get_context()
    assert diagram.GetOutputPort("u").Eval(context)[0] == command       # bit for bit
    assert supervisor.trips(context) == []
    diagram, supervisor = switch_diagram(command, force=80.0)
    simulator = Simulator(diagram)
    simulator.AdvanceTo(0.01)
    context = simulator.get_context()
    assert diagram.GetOutputPort("mode").Eval(context)[0] == FORCE_HOLD
    assert diagram.GetOutputPort("u").Eval(context)[0] == pytest.approx(100.0 * (-1.0 - 0.02))


# --- In the scenarios -------------------------------------------------------------------------------

QUICK = {"simulation.duration": 1.0, "simulation.approach_only": True}


def test_every_scenario_has_one_and_bad_input_names_the_field():
    for name, overrides in (("ideal", {}), ("paper_synthetic", QUICK)):
        scenario = load_scenario(name, overrides)
        assert scenario.supervisor.max_force == 60.0
    with pytest.raises(ScenarioError, match="^supervisor.max_force: must be above the force "
                                            "the controller holds"):
        load_scenario("paper", {"supervisor.max_force": 10.0})
    with pytest.raises(ScenarioError, match="^supervisor.max_force: must be positive"):
        load_scenario("paper", {"supervisor.max_force": -5.0})
    with pytest.raises(ScenarioError, match="^supervisor.safe_mode: must be one of"):
        load_scenario("paper", {"supervisor.safe_mode": "freeze"})


def test_a_run_records_its_trips_and_logs_the_mode():
    # The camera lost from the start: no frame is ever fused, so the supervisor switches to the
    # force hold as the damping law starts, and the force sensor alone holds 15 N.
    result = simulate(load_scenario("paper_synthetic", {
        "faults.frame_drop_rate": 1.0}))
    metrics = result.metrics()
    assert [trip["cause"] for trip in metrics["supervisor_trips"]] == ["no_frames"]
    assert metrics["supervisor_trips"][0]["time"] == pytest.approx(2.0)
    assert metrics["criteria"]["supervisor_trips"] == {"limit": 0, "value": 1, "passed": False}
    mode = result.extra["supervisor_mode"]
    assert np.all(mode[result.time < 2.0] == NORMAL) and np.all(mode[result.time > 2.01] ==
                                                                FORCE_HOLD)
    assert metrics["stationary_force_error"] == pytest.approx(0.0, abs=0.3)
    assert metrics["peak_force"] < 60.0


@pytest.mark.slow
def test_the_nominal_runs_never_trip():
    for name in ("paper_synthetic", "paper_undamped", "ideal", "arm_ideal"):
        assert simulate(load_scenario(name)).metrics()["supervisor_trips"] == [], name


def test_a_force_reading_that_is_not_a_number_trips():
    logic = SafetySupervisor(SupervisorParameters(), PERIOD, hold_force=15.0)
    context = logic_context(logic, force=float("nan"))
    Simulator(logic, context).AdvanceTo(0.01)
    assert logic.mode(context) == FORCE_HOLD and logic.trips(context)[0]["cause"] == "max_force"
    # With no force to go by, the force hold yields.
    assert safe_command(logic, context) == pytest.approx(-100.0)


def test_a_tool_faster_than_max_speed_trips():
    logic = SafetySupervisor(SupervisorParameters(max_speed=0.75), PERIOD, hold_force=15.0)
    context = logic_context(logic, force=10.0, tool=(0.0, 0.7))
    simulator = Simulator(logic, context)
    simulator.AdvanceTo(0.01)
    assert logic.mode(context) == NORMAL
    logic.get_tool_state_input_port().FixValue(context, [0.0, -0.8])
    simulator.AdvanceTo(0.02)
    assert logic.mode(context) == FORCE_HOLD
    assert logic.trips(context)[0]["cause"] == "max_speed"
    assert logic.trips(context)[0]["value"] == pytest.approx(0.8)
    # No limit: no trip.
    free = SafetySupervisor(SupervisorParameters(max_speed=None), PERIOD, hold_force=15.0)
    context = logic_context(free, force=10.0, tool=(0.0, 5.0))
    Simulator(free, context).AdvanceTo(0.02)
    assert free.mode(context) == NORMAL


def test_after_a_trip_a_command_that_is_not_a_number_is_not_passed_on():
    supervisor = SafetySupervisor(SupervisorParameters(max_force=60.0), PERIOD, hold_force=15.0)
    context = logic_context(supervisor, force=61.0)
    supervisor.get_command_input_port().FixValue(context, [float("nan")])
    Simulator(supervisor, context).AdvanceTo(0.01)
    assert supervisor.mode(context) == FORCE_HOLD
    # The force hold's command (yield: 100 (-1 - 0)), not the controller's NaN.
    assert supervisor.get_tool_acceleration_output_port().Eval(context)[0] == pytest.approx(-100.0)
