"""The local process pool of a sweep (and of the studies that run many scenarios): spawned
workers, recycled after a number of runs because a Python system that declares ports is never
freed in Drake 1.51, and ended with the process that started them even when it is killed outright.
"""

import concurrent.futures
import multiprocessing
import os
import threading
import time

from active_damping.process import configure_process

# Runs a worker does before the pool is replaced by a fresh one (a worker grows by about 2 MB a
# run: Drake 1.51 never frees a Python system).
RUNS_PER_WORKER = 25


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
        self._pool = None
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
        while True:
            with self._lock:
                while not self._queue and not self._closing:
                    self._lock.wait()
                if not self._queue:
                    return
                batch = self._queue[:self.workers * RUNS_PER_WORKER]
                del self._queue[:len(batch)]
                self._pool = concurrent.futures.ProcessPoolExecutor(
                    max_workers=self.workers, mp_context=multiprocessing.get_context("spawn"),
                    initializer=end_with_parent, initargs=(os.getpid(),))
            inner = []
            for future, fn, args, kwargs in batch:
                if not future.set_running_or_notify_cancel():
                    continue
                task = self._pool.submit(fn, *args, **kwargs)
                task.add_done_callback(lambda done, outer=future: _copy_outcome(done, outer))
                inner.append(task)
            concurrent.futures.wait(inner)
            self._pool.shutdown(wait=True)

    def processes(self):
        pool = self._pool
        return list((getattr(pool, "_processes", None) or {}).values()) if pool else []

    def shutdown(self, wait=True, *, cancel_futures=False):
        with self._lock:
            self._closing = True
            if cancel_futures:
                for future, *_ in self._queue:
                    future.cancel()
                self._queue.clear()
            self._lock.notify()
        if cancel_futures and self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)
        if wait:
            self._dispatcher.join()


def _copy_outcome(done, outer):
    if outer.done():   # cancelled by a shutdown meanwhile
        return
    if done.cancelled():
        outer.cancel()
    elif done.exception() is not None:
        outer.set_exception(done.exception())
    else:
        outer.set_result(done.result())


def local_executor(workers):
    return RecyclingProcessPool(workers)
