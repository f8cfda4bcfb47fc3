"""The frames' timing, a rule across parts: the faults, the position measurement and the observer
decide together how late a frame reaches the observer and how old it can be when read.
:func:`frame_timing` works it out once; the schema checks it at load (``_validate_faults``) and
the builder reads it (the observer's history, the link's latency)."""

from dataclasses import dataclass


def is_multiple(value, period) -> bool:
    """Whether ``value`` is a whole number of ``period`` (to 1e-9 relative)."""
    ratio = value / period
    return abs(ratio - round(ratio)) < 1e-9 * max(1.0, ratio)


def tracking_step(sensing):
    """Which observer step of the camera period the edge tracker runs in: "first" for
    ``sensing.measurement.tracking_offset`` in (0, prediction_period), "last" for
    (measurement_period - prediction_period, measurement_period), None otherwise (refused by
    validation)."""
    step = sensing.observer.prediction_period
    period = sensing.measurement_period
    offset = sensing.measurement.tracking_offset
    if 0.0 < offset < step - 1e-9:
        return "first"
    if period - step + 1e-9 < offset < period:
        return "last"
    return None


@dataclass(frozen=True)
class FrameTiming:
    """How the frames reach the observer (s).

    ``latency``: every frame's true capture-to-observer latency (``faults.camera_delay``, or the
    modelled ``sensing.observer.measurement_delay``; ``latency_field`` names which).
    ``own_latency``: what the position measurement gives by itself; ``link_latency``: what the link
    between it and the observer adds to make the true one. ``oldest``: how old a frame can be, by
    its stamp, when the observer reads it; ``parts``: what makes that age up, by the field that
    sets each part (the true latency, the lateness and an early stamp), plus a wait for the
    observer's next update when they leave its step grid."""

    latency: float
    latency_field: str
    own_latency: float
    link_latency: float
    oldest: float
    parts: dict


def frame_timing(scenario) -> FrameTiming:
    """The frames' timing of ``scenario`` (see :class:`FrameTiming`)."""
    f, sensing = scenario.faults, scenario.sensing
    observer = sensing.observer
    step, period = observer.prediction_period, sensing.measurement_period
    if f.camera_delay is None:
        latency, where = observer.measurement_delay, "sensing.observer.measurement_delay"
    else:
        latency, where = f.camera_delay, "faults.camera_delay"
    own = sensing.measurement.own_latency(sensing, latency)
    # The most a frame can arrive after its true latency: late, out of order, jittered.
    late = 0.0
    if f.late_frame_rate:
        late = period if f.late_frame_delay is None else f.late_frame_delay
    if f.out_of_order_rate:
        late = max(late, period + step)
    parts = {where: latency, "faults.late_frame_delay": late + f.latency_jitter,
             "faults.timestamp_offset": max(0.0, -f.timestamp_offset)}
    oldest = sum(parts.values())
    on_grid = not f.latency_jitter
    for value in parts.values():
        on_grid = on_grid and (not value or is_multiple(value, step))
    if not on_grid:
        oldest += step
    return FrameTiming(latency, where, own, max(0.0, latency - own), oldest, parts)
