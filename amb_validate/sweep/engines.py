"""Where the points run: this process (serial) or dask.distributed (an embedded LocalCluster, or an existing scheduler), with the task size.
"""

from __future__ import annotations

import contextlib
import os
import time as _time
import uuid

from amb_validate.errors import InputError
from amb_validate.model.params import Params
from amb_validate.sweep.point import _run_task, _warm_up


def choose_points_per_task(n_points: int, n_workers: int) -> int:
    """Default task size: enough tasks for ~10 per worker (balance at the end of the sweep, little work
    lost with a dying worker), at most 8 points (a task of 8 points is 2–4 s here, so the scheduler's
    ~1 ms per task is < 0.1 %).  See docs/sweeps.md for the measurement behind it."""
    return int(max(1, min(8, n_points // max(1, 10 * n_workers))))


class _SerialEngine:
    name = "serial"
    n_workers = 1

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def run(self, params, settings, tasks):
        for task in tasks:
            yield task, _run_task(params, settings, task), None


class _DaskEngine:
    """dask.distributed: an embedded LocalCluster (owned, closed at the end), an address or a Client."""

    name = "dask"

    def __init__(self, params: Params, *, workers=None, scheduler=None, client=None, n_tasks=None):
        self.params = params
        self.workers, self.scheduler, self.client = workers, scheduler, client
        self.n_tasks = n_tasks
        self._owned = []
        self.warm_up_seconds = None

    def __enter__(self):
        try:
            import dask
            from distributed import Client, LocalCluster
        except ImportError:
            raise InputError("dask.distributed is not installed: pip install 'dask[distributed]', or use the "
                             "serial engine (engine='serial', --engine serial)") from None
        if self.client is None and self.scheduler:
            try:
                self.client = Client(self.scheduler, timeout="20s")
            except (OSError, TimeoutError) as exc:
                raise InputError(f"cannot connect to the dask scheduler {self.scheduler}: {exc}") from None
            self._owned.append(self.client)
        elif self.client is None:
            import logging

            n = self.workers or os.cpu_count() or 1
            if self.n_tasks:
                n = max(1, min(n, self.n_tasks))
            # one single-threaded process per core; NUMBA_NUM_THREADS must be set before the worker
            # imports numba, hence the pre-spawn environment (a prange kernel would oversubscribe)
            with dask.config.set({"distributed.nanny.pre-spawn-environ.NUMBA_NUM_THREADS": 1}):
                cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                       dashboard_address=None, silence_logs=logging.ERROR)
            self._owned.append(cluster)
            self.client = Client(cluster)
            self._owned.insert(0, self.client)
        t0 = _time.perf_counter()
        self.client.run(_warm_up, self.params)
        self.warm_up_seconds = _time.perf_counter() - t0
        return self

    def __exit__(self, *exc):
        for obj in self._owned:
            with contextlib.suppress(Exception):
                obj.close()
        return False

    @property
    def n_workers(self) -> int:
        return max(1, len(self.client.scheduler_info(n_workers=-1).get("workers", {})))

    def _threads(self) -> int:
        return max(1, sum(self.client.nthreads().values()))

    def run(self, params, settings, tasks):
        """Yield (task, result, None) or (task, None, error text) as tasks finish, in any order.

        At most ~4 tasks per worker thread are in flight (the queue refills as they finish), so a sweep
        of a million points neither floods the scheduler nor holds a million futures.
        """
        from distributed import as_completed

        tasks = list(tasks)
        token = uuid.uuid4().hex[:8]
        # the parameters (~1.5 kB pickled) travel inside each task rather than scattered once: scattered
        # data lives only in worker memory and would be lost with the last worker holding it
        pending = iter(enumerate(tasks))
        futures = {}
        ac = as_completed()

        def submit_more():
            limit = 4 * self._threads() + 2
            while len(futures) < limit:
                nxt = next(pending, None)
                if nxt is None:
                    return
                k, task = nxt
                fut = self.client.submit(_run_task, params, settings, task, key=f"amb-sweep-{token}-{k}",
                                         pure=False)
                futures[fut.key] = (fut, task)
                ac.add(fut)

        submit_more()
        try:
            for fut in ac:
                _f, task = futures.pop(fut.key)
                if fut.status == "finished":
                    result, error = fut.result(), None
                else:
                    exc = fut.exception()
                    result, error = None, f"{type(exc).__name__}: {exc}"
                fut.release()
                submit_more()
                yield task, result, error
        finally:
            for fut, _t in futures.values():
                fut.cancel()
