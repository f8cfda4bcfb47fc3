"""Recording a diagram's signals at their instants, and playing recorded signals back into one.

``SignalRecorder`` samples named vector inputs on a clock of its own and hands each instant's
samples to a sink (a plain-Python object with ``record(time, {name: values})``); ``FrameRecorder`` does the
same for camera frames. ``StampedPlayer`` is the other way round: recorded samples, each at its
stamp, as output ports in simulated time, so that the systems downstream of a sensor (the
tracker, the observer, the law) run on recorded data exactly as they run on simulated data.
They know no file format: :mod:`active_damping.diagrams.running.bag` writes and reads ROS 2
bags for them.
"""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem
from pydrake.systems.sensors import ImageRgba8U

__all__ = ["FrameRecorder", "SignalRecorder", "StampedPlayer", "stamp_ns"]


def stamp_ns(time):
    """A time in s as integer nanoseconds (the stamps of a bag)."""
    return int(round(float(time) * 1e9))


class SignalRecorder(LeafSystem):
    """Samples its vector inputs every ``period`` (s, from ``offset``) and calls
    ``sink.record(time, {name: values})``; ``sink`` is attached after the diagram is built
    (:meth:`attach`), and without one the samples are dropped.

    A publish event: at an instant t_k it runs before that instant's discrete updates, so what it
    records is what those updates read (a sampled law's input at t_k, the estimate it holds over
    the step before), the values ``LogVectorOutput`` logs at t_k.

    .. pydrake_system::

        name: SignalRecorder
        input_ports:
        - <one per name of ``sizes``>
    """

    def __init__(self, sizes: dict, period, offset=0.0):
        super().__init__()
        self._ports = {name: self.DeclareVectorInputPort(name, int(size))
                       for name, size in sizes.items()}
        self._sink = None
        self.DeclarePeriodicPublishEvent(period, offset, self._publish)

    def attach(self, sink):
        """Sends the samples to ``sink`` from now on (None: drop them)."""
        self._sink = sink

    def _publish(self, context):
        if self._sink is not None:
            self._sink.record(context.get_time(), {name: port.Eval(context)
                                                   for name, port in self._ports.items()})
        return EventStatus.Succeeded()


class FrameRecorder(LeafSystem):
    """Records the camera's frames: at every capture instant ``offset + k * period`` (s) after the
    first it reads the ``color_image`` input and calls ``sink.record_frame(capture_time, image)``
    with the previous capture's time. With a camera that holds each capture until the next one,
    the frame read at capture k + 1, in the publish phase before that instant's capture replaces
    it, is the one captured at k: the frame the edge tracker tracked (see EdgeTrackerSystem's
    timing contract). (The events are the camera's own instants, not one period later: periodic
    event times are offset + k period in floating point, and 0.04 + 5 * 0.04 falls after
    6 * 0.04.)

    .. pydrake_system::

        name: FrameRecorder
        input_ports:
        - color_image
    """

    def __init__(self, period, offset=0.0):
        super().__init__()
        self._image = self.DeclareAbstractInputPort("color_image",
                                                    AbstractValue.Make(ImageRgba8U()))
        self._period, self._first = float(period), float(offset) + 0.5 * float(period)
        self._sink = None
        self.DeclarePeriodicPublishEvent(period, offset, self._publish)

    def attach(self, sink):
        self._sink = sink

    def _publish(self, context):
        t = context.get_time()
        if self._sink is not None and t > self._first:
            self._sink.record_frame(t - self._period, self._image.Eval(context).data)
        return EventStatus.Succeeded()


class StampedPlayer(LeafSystem):
    """Recorded samples as output ports, each sample from its stamp on.

    ``streams`` maps an output name to ``(stamps_ns, values)``: integer nanosecond stamps in
    increasing order and one row of values a stamp. Its output at time t is the row of the latest
    stamp at or before t (``before`` before the first, NaN by default). ``held`` names streams
    that are also given as ``<name>_held``, a zero-order hold on the sampling clock ``period``:
    at a sample instant t_k the discrete updates read the sample of t_{k-1}, as they read a held
    sensor. ``frames`` = ``(stamps_ns, images)`` (HxWx4 uint8 each) adds ``color_image`` (the
    latest frame, an ImageRgba8U) and ``image_time`` (its stamp, s; NaN before the first).

    .. pydrake_system::

        name: StampedPlayer
        output_ports:
        - <one per stream, and <name>_held for the held ones>
        - color_image
        - image_time
    """

    def __init__(self, streams: dict, held=(), period=None, frames=None, before=None):
        super().__init__()
        self._streams = {}
        before = before or {}
        for name, (stamps, values) in streams.items():
            stamps = np.asarray(stamps, dtype=np.int64)
            values = np.asarray(values, dtype=float).reshape(len(stamps), -1)
            if np.any(np.diff(stamps) < 0):
                raise ValueError(f"stream {name}: stamps must increase")
            first = np.asarray(before.get(name, np.full(values.shape[1], np.nan)), dtype=float)
            self._streams[name] = (stamps, values, first)
            self.DeclareVectorOutputPort(
                name, values.shape[1],
                lambda context, out, name=name: out.SetFromVector(self._at(name, context)),
                prerequisites_of_calc={self.time_ticket()})
        self._held = {}
        for name in held:
            index = self.DeclareDiscreteState(self._streams[name][2])
            self._held[name] = index
            self.DeclareStateOutputPort(f"{name}_held", index)
        if self._held:
            if period is None:
                raise ValueError("held streams need the sampling period")
            self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._hold)
        self._frames = None
        if frames is not None:
            stamps, images = frames
            self._frames = (np.asarray(stamps, dtype=np.int64), images)
            height, width = images[0].shape[:2] if len(images) else (0, 0)
            self._blank = ImageRgba8U(int(width), int(height))
            self.DeclareAbstractOutputPort(
                "color_image", lambda: AbstractValue.Make(self._blank), self._calc_image,
                prerequisites_of_calc={self.time_ticket()})
            self.DeclareVectorOutputPort("image_time", 1, self._calc_image_time,
                                         prerequisites_of_calc={self.time_ticket()})

    @staticmethod
    def _index(stamps, context):
        # The latest stamp at or before now (to the nanosecond).
        return int(np.searchsorted(stamps, stamp_ns(context.get_time()), side="right")) - 1

    def _at(self, name, context):
        stamps, values, first = self._streams[name]
        index = self._index(stamps, context)
        return values[index] if index >= 0 else first

    def _hold(self, context, discrete_state):
        for name, index in self._held.items():
            discrete_state.set_value(index, self._at(name, context))

    def _calc_image(self, context, output):
        stamps, images = self._frames
        index = self._index(stamps, context)
        image = ImageRgba8U(self._blank.width(), self._blank.height())
        if index >= 0:
            image.mutable_data[:] = images[index]
        output.set_value(image)

    def _calc_image_time(self, context, output: BasicVector):
        stamps, _ = self._frames
        index = self._index(stamps, context)
        output.SetAtIndex(0, stamps[index] * 1e-9 if index >= 0 else np.nan)
