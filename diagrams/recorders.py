"""The recorders of a run's bag, wired to a diagram under construction (``build_diagram``'s
``bag``). What replay reads (the force sensor's sample, the tool's state) comes at every sample of
the sensor's clock, as a cell records it; what a viewer shows (the estimate, the truth, the law's
outputs, the arm's joints, /tf) at meshcat's rate (16 ms), ``log.csv`` keeping every sample.
(Each message costs about 20 us to make and write with rosbags: at 4 ms they all made a
synthetic run about 20 % slower.) The writer is
:class:`active_damping.diagrams.running.bag.BagWriter`.
"""

from active_damping.systems.recording import FrameRecorder, SignalRecorder

__all__ = ["add_bag_recorders"]


def add_bag_recorders(builder, sample_period, view_period, outputs, force_sample, signals,
                      controller, supervisor, camera=None):
    """The recorders of a run's bag: what the sampled parts read at each instant of the force
    sensor's clock, every ``sample_period`` (the sensor's sample ``force_sample``, the tool's
    state, the law's phase, the supervisor's mode, the measurement); what a viewer shows (the
    estimate, the truth, the law's outputs, the arm's joints, the frames' poses) every
    ``view_period``; and the camera's frames (``camera``, where given) at their captures. The
    ports come from the diagram's ``outputs`` (by name), its ``signals``, its ``controller``'s
    and ``supervisor``'s parts. Returns the recorders, for ``attach_recording``."""

    def recorder(name, named_ports, period):
        ports = {key: port for key, port in named_ports if port is not None}
        system = builder.AddNamedSystem(name, SignalRecorder(
            {key: port.size() for key, port in ports.items()}, period))
        for key, port in ports.items():
            builder.Connect(port, system.GetInputPort(key))
        return system

    sampled = recorder("bag_signals", (
        ("force_sample", force_sample), ("tool_state", outputs["tool_state"]),
        ("sensor_wrench", outputs.get("sensor_wrench")),
        ("controller_phase", controller.phase), ("supervisor_mode", supervisor.mode),
        ("innovation_nis", outputs.get("innovation_nis")),
        # The measurement as the observer reads it; its time last (the writer reads the
        # three together).
        ("position_measurement", outputs.get("position_measurement")),
        ("measurement_valid", outputs.get("measurement_valid")),
        ("measurement_time", outputs.get("measurement_time"))), sample_period)
    viewed = recorder("bag_view", (
        # The true box centre: the plant's where it gives one, else from z1 (the writer's).
        ("box_position", signals.box_position),
        ("environment_state", None if signals.box_position is not None
         else outputs["environment_state"]),
        ("tool_pose", outputs["tool_state"]), ("joint_state", outputs.get("joint_state")),
        ("workpiece_position", signals.workpiece_position),
        ("desired_force", controller.desired_force),
        ("tool_acceleration", controller.tool_acceleration)), view_period)
    recorders = [sampled, viewed]
    if camera is not None:
        frames = builder.AddNamedSystem("bag_frames", FrameRecorder(
            camera.config.period, camera.config.offset))
        builder.Connect(camera.get_color_image_output_port(), frames.GetInputPort("color_image"))
        recorders.append(frames)
    return recorders
