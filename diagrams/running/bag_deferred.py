"""A run's bag written once the simulation is over, in a process of its own (see
:class:`DeferredBag`): the run keeps what its recorders sample and spools the frames, and the
writer (:class:`active_damping.diagrams.running.bag.BagWriter`) runs on the other core while the
run makes its figures.
"""

import os
from pathlib import Path

import numpy as np

from active_damping.diagrams.running.bag import BagLayout, BagWriter

__all__ = ["BagJob", "DeferredBag"]


class DeferredBag:
    """The sink a run attaches to its recorders, writing ``run.mcap`` once the simulation is
    over: it keeps each instant's samples (as the run's log keeps its own) and spools the frames
    to a file beside the bag, and :meth:`write_in_background` then writes the bag in a child
    process forked at that moment, on the other core while the run makes its figures. (With
    rosbags a message costs about 20 us to make and write, and the first of each type 5 ms:
    written inline, the bag made a synthetic run about 15 % slower.)

    Lifetime: the child is forked after the simulation. Of the run's threads (meshcat's
    server, the renderer's) it has none, and it takes none of their locks: it runs Python,
    numpy, rosbags and file writes only. It ignores SIGINT (the run handles Ctrl-C), ends when
    the run's process is gone (killed outright), writes the bag at ``path`` and ends with
    ``os._exit``. The run waits for it (:meth:`BagJob.wait`) before its outputs move into place,
    and kills it (:meth:`BagJob.cancel`) if it stops before. Where there is no fork, the bag is
    written in the run's own process."""

    def __init__(self, path, layout: BagLayout, images=True):
        self.path = Path(path)
        self.layout = layout
        self.images = images
        self._kinds = {}        # the signals' names and sizes: the blocks of their rows
        self._filled = {}       # ... and the rows filled in the last block
        self._frames_path = self.path.with_name(f".{self.path.name}.frames")
        self._frames = None
        self._frame_stamps = []
        self._frame_shape = None
        self._job = None

    # Rows a block of a recorder's samples.
    _BLOCK = 4096

    def record(self, time, samples):
        # One row an instant, [time, the values...], in blocks by recorder (the names and sizes
        # of its signals kept once): about 8 bytes a value, as the run's log keeps its own.
        key = tuple((name, len(values)) for name, values in samples.items())
        blocks = self._kinds.setdefault(key, [])
        if not blocks or self._filled[key] == self._BLOCK:
            blocks.append(np.empty((self._BLOCK, 1 + sum(size for _, size in key))))
            self._filled[key] = 0
        row = blocks[-1][self._filled[key]]
        row[0] = time
        row[1:] = np.concatenate(list(samples.values()))
        self._filled[key] += 1

    def _unpacked(self):
        """(time, {name: values}) of every recorded instant, in time order."""
        import heapq

        def rows(key, blocks):
            for number, block in enumerate(blocks):
                count = self._filled[key] if number == len(blocks) - 1 else self._BLOCK
                for row in block[:count]:
                    samples, start = {}, 1
                    for name, size in key:
                        samples[name] = row[start:start + size]
                        start += size
                    yield row[0], samples

        streams = [rows(key, blocks) for key, blocks in self._kinds.items()]
        yield from heapq.merge(*streams, key=lambda entry: entry[0])

    def record_frame(self, capture_time, image):
        if not self.images:
            return
        if self._frames is None:
            self._frames = open(self._frames_path, "wb")
            self._frame_shape = image.shape
        self._frames.write(np.ascontiguousarray(image).tobytes())
        self._frame_stamps.append(capture_time)

    def write(self):
        """Writes the bag, in this process."""
        frames = None
        if self._frame_stamps:
            frames = np.memmap(self._frames_path, dtype=np.uint8, mode="r",
                               shape=(len(self._frame_stamps), *self._frame_shape))
        # Each frame where the run recorded it: at the next capture, a period after its own.
        period = self.layout.camera["period"] if self.layout.camera else 0.0
        with BagWriter(self.path, self.layout, self.images) as writer:
            index = 0
            for time, samples in self._unpacked():
                while (index < len(self._frame_stamps)
                       and self._frame_stamps[index] + period <= time + 1e-9):
                    writer.record_frame(self._frame_stamps[index], frames[index])
                    index += 1
                writer.record(time, samples)
            for index in range(index, len(self._frame_stamps)):
                writer.record_frame(self._frame_stamps[index], frames[index])
        del frames

    def write_in_background(self) -> "BagJob":
        import signal

        if self._frames is not None:
            self._frames.close()
        if not hasattr(os, "fork"):
            self.write()
            self._job = BagJob(self, None, None)
            return self._job
        read, write = os.pipe()
        # SIGINT and SIGTERM wait until each side knows its part: the child that it ignores
        # Ctrl-C (and ends by os._exit, never through the run's own code), the run that it has
        # a writer to stop.
        held = signal.pthread_sigmask(signal.SIG_BLOCK, (signal.SIGINT, signal.SIGTERM))
        pid = os.fork()
        if pid == 0:
            code = 1
            try:
                signal.signal(signal.SIGINT, signal.SIG_IGN)
                signal.signal(signal.SIGTERM, signal.SIG_DFL)
                signal.pthread_sigmask(signal.SIG_SETMASK, held)
                os.close(read)
                from active_damping.diagrams.commands.pool import end_with_parent
                end_with_parent(os.getppid())
                self.write()
                code = 0
            except BaseException as error:     # told to the run, which reports it
                try:
                    os.write(write, f"{type(error).__name__}: {error}".encode()[:4000])
                except OSError:
                    pass
            finally:
                os._exit(code)
        try:
            os.close(write)
            # Known before a held Ctrl-C arrives: cancel() then stops it.
            self._job = BagJob(self, pid, read)
            return self._job
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, held)

    def cancel(self):
        """Stops the writer if one runs, and removes the spooled frames."""
        if self._job is not None:
            self._job.cancel()
        self.discard()

    def discard(self):
        Path(self._frames_path).unlink(missing_ok=True)


class BagJob:
    """The bag being written by :meth:`DeferredBag.write_in_background`'s child."""

    def __init__(self, bag, pid, pipe):
        self._bag, self._pid, self._pipe = bag, pid, pipe

    def wait(self):
        """Waits for the bag; raises OSError with the writer's error where it failed."""
        if self._pid is None:
            self._bag.discard()
            return
        chunks = []
        while True:
            chunk = os.read(self._pipe, 4096)
            if not chunk:
                break
            chunks.append(chunk)
        _, status = os.waitpid(self._pid, 0)
        self._finish()
        code = os.waitstatus_to_exitcode(status)
        if code != 0:
            message = b"".join(chunks).decode(errors="replace") or (
                f"the writer ended by signal {-code}" if code < 0 else f"exit status {code}")
            raise OSError(f"run.mcap: {message}")

    def cancel(self):
        """Stops the writer if it still runs (the run stopped before its outputs were whole)."""
        if self._pid is not None:
            import signal
            try:
                os.kill(self._pid, signal.SIGKILL)
                os.waitpid(self._pid, 0)
            except (ProcessLookupError, ChildProcessError):
                pass
            self._finish()

    def _finish(self):
        if self._pipe is not None:
            os.close(self._pipe)
        self._pid = self._pipe = None
        self._bag.discard()
