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


#: below this many points to compute, ``engine="auto"`` runs them in this process.  Measured (2 cores
#: shared with other jobs, so slow; docs/sweeps.md): the serial engine did 4 points (t_end 0.1 s) in
#: 6.1 s and 8 in 7.5 s — ~4.7 s of kernel compilation, then ~0.35 s a point — while a local dask cluster
#: spent 15.6 s of a 23.3 s four-point sweep starting its workers and compiling the kernels in each (9.1
#: of 15.8 s on a quieter machine, issue 14).  The cluster saves (1 - 1/W) x 0.35 s a point on W
#: workers, so it pays off only past some 30 (8 cores) to 50 (2 cores) points: 32.
SERIAL_BELOW_POINTS = 32


def choose_engine(engine: str, n_todo: int, *, workers=None, scheduler=None, client=None) -> tuple[str, str]:
    """(engine, why) for ``engine`` ``"auto"``, ``"dask"`` or ``"serial"``: ``"auto"`` is dask for a
    scheduler, a client, an explicit worker count or at least :data:`SERIAL_BELOW_POINTS` points to
    compute, serial below that.  ``why`` says so in words (empty when the caller chose)."""
    if engine != "auto":
        return engine, ""
    if scheduler or client is not None:
        return "dask", "dask: a scheduler was given"
    if workers:
        return "dask", "dask: a worker count was given"
    if n_todo >= SERIAL_BELOW_POINTS:
        return "dask", f"dask: {n_todo} points to compute (serial below {SERIAL_BELOW_POINTS})"
    return "serial", (f"serial: {n_todo} point(s) to compute, fewer than the {SERIAL_BELOW_POINTS} at which "
                      "starting a dask cluster pays off (--engine dask to use it anyway)")


def choose_points_per_task(n_points: int, n_workers: int) -> int:
    """Default task size: enough tasks for ~10 per worker (balance at the end of the sweep, little work
    lost with a dying worker), at most 8 points (a task of 8 points is 2–4 s here, so the scheduler's
    ~1 ms per task is < 0.1 %).  See docs/sweeps.md for the measurement behind it."""
    return int(max(1, min(8, n_points // max(1, 10 * n_workers))))


def dashboard_settings(dashboard: str | bool | None) -> dict:
    """LocalCluster keywords: no dashboard unless asked (True: dask's default address :8787, or an address
    like ":8790").  Without it the scheduler's small HTTP server (health, metrics) still starts, and with
    dask's default it would take port 8787 too ("Port 8787 is already in use" beside a running
    notebook's cluster): a free port (":0") instead."""
    if not dashboard:
        return {"dashboard_address": ":0", "scheduler_kwargs": {"dashboard": False}}
    return {"dashboard_address": ":8787" if dashboard is True else str(dashboard)}


class _SerialEngine:
    name = "serial"
    n_workers = 1

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def run(self, params, settings, tasks, function=None):
        function = function or _run_task
        for task in tasks:
            yield task, function(params, settings, task), None


class _DaskEngine:
    """dask.distributed: an embedded LocalCluster (owned, closed at the end), an address or a Client."""

    name = "dask"

    def __init__(self, params: Params, *, workers=None, scheduler=None, client=None, n_tasks=None,
                 dashboard: str | bool | None = None):
        self.params = params
        self.workers, self.scheduler, self.client = workers, scheduler, client
        self.n_tasks = n_tasks
        self.dashboard = dashboard
        self.dashboard_link = None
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
                                       silence_logs=logging.ERROR, **dashboard_settings(self.dashboard))
            self._owned.append(cluster)
            self.client = Client(cluster)
            self._owned.insert(0, self.client)
            if self.dashboard:
                self.dashboard_link = self.client.dashboard_link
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

    @staticmethod
    def _outcome(fut):
        """(result, None) of a finished future, (None, error text) of a failed one, (None, None) of one whose
        result went with a dead worker (status "lost" or back to "pending": it is being recomputed)."""
        if fut.status == "error":
            exc = fut.exception()
            return None, f"{type(exc).__name__}: {exc}"
        if fut.status != "finished":
            return None, None
        try:
            return fut.result(timeout=60), None
        except Exception:  # noqa: BLE001 - lost between the status and the fetch: look again
            if fut.status == "error":
                exc = fut.exception()
                return None, f"{type(exc).__name__}: {exc}"
            return None, None

    def run(self, params, settings, tasks, function=None):
        """Yield (task, result, None) or (task, None, error text) as tasks finish, in any order.

        ``function(params, settings, task)`` computes a task (default the sweep's points,
        :func:`amb_validate.sweep.point._run_task`); it must be importable by the workers.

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
                fut = self.client.submit(function or _run_task, params, settings, task,
                                         key=f"amb-sweep-{token}-{k}", pure=False)
                futures[fut.key] = (fut, task)
                ac.add(fut)

        submit_more()
        try:
            for fut in ac:
                if fut.key not in futures:
                    continue  # yielded twice (re-added below and finished again): handled already
                result, error = self._outcome(fut)
                if result is None and error is None:
                    # its worker died holding it (a result not yet fetched is lost with the worker's memory):
                    # the scheduler recomputes it, so wait for it again instead of counting a failed task
                    ac.add(fut)
                    continue
                _f, task = futures.pop(fut.key)
                fut.release()
                submit_more()
                yield task, result, error
        finally:
            for fut, _t in futures.values():
                fut.cancel()


def run_tasks(function, params: Params, settings, tasks, *, engine: str = "serial", scheduler: str | None = None,
              workers: int | None = None, client=None):
    """Run ``function(params, settings, task)`` for every task on the sweep's engines and yield ``(task,
    result, error)`` as they finish (any order; ``error`` the text of a failed task, else None).

    ``engine``: ``"serial"`` (this process) or ``"dask"`` (``scheduler`` = ``tcp://HOST:PORT`` of a running
    cluster, a ``client``, or an embedded LocalCluster of ``workers`` processes).  What other ensembles
    than sweeps use (the validation budget's members, :mod:`amb_validate.vv.ensemble`): the same engines,
    the same warm-up of the workers' kernels, the same handling of workers that die.
    """
    tasks = list(tasks)
    if engine == "serial":
        yield from _SerialEngine().run(params, settings, tasks, function)
        return
    if engine != "dask":
        raise InputError(f"engine {engine!r} is not one of 'serial', 'dask'")
    with _DaskEngine(params, workers=workers, scheduler=scheduler, client=client, n_tasks=len(tasks)) as eng:
        yield from eng.run(params, settings, tasks, function)
