"""The local process pool of a sweep (and of the studies that run many scenarios): spawned
workers, recycled after a number of runs because a Python system that declares ports is never
freed in Drake 1.51, and ended with the process that started them even when it is killed outright.
"""

import concurrent.futures
import concurrent.futures.process
import multiprocessing
import os
import threading
import time

from active_damping.process import configure_process

# Runs a worker does before the pool is replaced by a fresh one (a worker grows by about 2 MB a
# run: Drake 1.51 never frees a Python system).
RUNS_PER_WORKER = 25

class WorkerDied(RuntimeError):
    """The worker process running a task ended without an answer (killed, out of memory, a crash
    in native code), and again when the task was tried alone: it never finished, which is not a
    failure of the task's own run."""


def end_with_parent(parent, period=0.5):
    """A worker's initializer: a watcher thread that ends the worker once ``parent`` (the sweep's
    process) is gone, even when it was killed outright (SIGKILL leaves no time to stop its
    workers): the worker is then adopted by another process, and its parent id changes."""
    def watch():
        while os.getppid() == parent:
            time.sleep(period)
        os._exit(1)
    threading.Thread(target=watch, name="end-with-parent", daemon=True).start()


class RecyclingProcessPool(concurrent.futures.Executor):
    """A local pool of spawned worker processes, replaced by a fresh one after every
    ``workers * RUNS_PER_WORKER`` runs (Drake 1.51 never frees a Python system: a worker grows by
    about 2 MB a run). ``ProcessPoolExecutor(max_tasks_per_child=...)`` would do this, but in
    Python 3.11 it hangs once its first workers retire. Submissions are queued and fed to one pool
    at a time by a dispatcher thread, so at most ``workers`` processes run."""

    def __init__(self, workers):
        # The workers start with this process's environment: one BLAS thread each unless it says
        # otherwise (active_damping.process), whatever imported numpy here first.
        configure_process()
        self.workers = workers
        self._queue = []
        self._lock = threading.Condition()
        self._closing = False
        self._cancelled = False   # shut down with cancel_futures: nothing is tried again
        self._pools = []
        self._dispatcher = threading.Thread(target=self._dispatch, daemon=True,
                                            name="sweep_dispatcher")
        self._dispatcher.start()

    def submit(self, fn, /, *args, **kwargs):
        future = concurrent.futures.Future()
        with self._lock:
            if self._closing:
                raise RuntimeError("cannot submit after shutdown")
            self._queue.append((future, fn, args, kwargs))
            self._lock.notify()
        return future

    def _dispatch(self):
        batch = []
        try:
            while True:
                with self._lock:
                    while not self._queue and not self._closing:
                        self._lock.wait()
                    if not self._queue:
                        return
                    batch = self._queue[:self.workers * RUNS_PER_WORKER]
                    del self._queue[:len(batch)]
                    self._pools = [concurrent.futures.ProcessPoolExecutor(
                        max_workers=self.workers, mp_context=multiprocessing.get_context("spawn"),
                        initializer=end_with_parent, initargs=(os.getpid(),))]
                batch = [entry for entry in batch if entry[0].set_running_or_notify_cancel()]
                broken = self._run(self._pools[0], batch, last=False)
                # A dead worker breaks its whole pool: the tasks queued beside it, which never
                # started, fail with it. Each is tried again alone, in a process of its own, so
                # that only a task that kills its worker by itself is given up.
                for start in range(0, len(broken), self.workers):
                    if self._cancelled:
                        break
                    self._pools = []
                    for entry in broken[start:start + self.workers]:
                        self._pools.append(concurrent.futures.ProcessPoolExecutor(
                            max_workers=1, mp_context=multiprocessing.get_context("spawn"),
                            initializer=end_with_parent, initargs=(os.getpid(),)))
                        self._run(self._pools[-1], [entry], last=True, wait=False)
                    for pool in self._pools:
                        pool.shutdown(wait=True)
                # Shut down meanwhile: what was not tried again is cancelled, not left running.
                for entry in broken:
                    if not entry[0].done():
                        entry[0].set_exception(concurrent.futures.CancelledError())
        except BaseException as error:
            # A failure of the pool itself (a submit to a pool shut down or broken meanwhile):
            # every task not finished gets it, so that no one waits for them forever.
            with self._lock:
                self._closing = True          # no later submit waits for a dispatcher gone
                pending = [entry[0] for entry in batch + self._queue]
                self._queue.clear()
            for future in pending:
                if future.done():
                    continue
                if future.running() or future.set_running_or_notify_cancel():
                    future.set_exception(error)

    @staticmethod
    def _run(pool, batch, last, wait=True):
        """Runs ``batch`` on ``pool``, passing each outcome on as it comes (results stream); on
        the first attempt, returns the entries a dead worker broke instead."""
        inner = []
        for entry in batch:
            task = pool.submit(entry[1], *entry[2], **entry[3])
            task.add_done_callback(
                lambda done, outer=entry[0]:
                None if _broken(done) and not last else _copy_outcome(done, outer))
            inner.append((entry, task))
        if not wait:
            return []
        concurrent.futures.wait([task for _, task in inner])
        pool.shutdown(wait=True)
        return [entry for entry, task in inner if _broken(task) and not entry[0].done()]

    def processes(self):
        return [process for pool in list(self._pools)
                for process in list((getattr(pool, "_processes", None) or {}).values())]

    def shutdown(self, wait=True, *, cancel_futures=False):
        with self._lock:
            self._closing = True
            self._cancelled = self._cancelled or cancel_futures
            if cancel_futures:
                for future, *_ in self._queue:
                    future.cancel()
                self._queue.clear()
            self._lock.notify()
        if cancel_futures:
            for pool in list(self._pools):
                pool.shutdown(wait=False, cancel_futures=True)
        if wait:
            self._dispatcher.join()


def _broken(task):
    return not task.cancelled() and isinstance(task.exception(),
                                               concurrent.futures.process.BrokenProcessPool)


def _copy_outcome(done, outer):
    if outer.done():   # cancelled by a shutdown meanwhile
        return
    if done.cancelled():
        # A future already running cannot be cancelled: it ends with CancelledError instead.
        if not outer.cancel():
            outer.set_exception(concurrent.futures.CancelledError())
    elif _broken(done):
        outer.set_exception(WorkerDied(
            "its worker process died, and again when it ran alone (killed, out of memory, "
            "or a crash in native code)"))
    elif done.exception() is not None:
        outer.set_exception(done.exception())
    else:
        outer.set_result(done.result())


def local_executor(workers):
    return RecyclingProcessPool(workers)
