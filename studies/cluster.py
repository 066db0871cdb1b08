"""Where a study's independent tasks run: in this process, on local cores, or on a Dask cluster.

A study (Monte Carlo chunks, the baseline tuning grid, the tolerance sweep's missions) is a
list of tasks that do not talk to each other. `run_tasks(fn, tasks, ...)` yields
``(index, fn(task))`` as each task finishes; the caller files each result under its
index, so the assembled result is the same whatever ran where or in which order: a study
is bit-identical on 1 process, N local workers or a cluster for the same seed.

Where, in order:

* ``scheduler="tcp://HOST:PORT"``: an existing Dask distributed cluster (`distributed`,
  the optional extra ``tandem-lift[cluster]``); every worker needs this package, same
  version (see docs/performance.md for starting a scheduler and workers);
* ``scheduler="local"``, or ``workers > 1`` with `distributed` installed: a Dask
  `LocalCluster` of ``workers`` single-threaded worker processes on 127.0.0.1 (no
  dashboard), started for this study and stopped after;
* ``workers > 1`` without `distributed`: a local process pool;
* ``workers == 1``: in this process, one task after another.

`fn` must be a module-level function (it is pickled to the workers).
"""

from __future__ import annotations

import importlib.util
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from contextlib import ExitStack, contextmanager
from multiprocessing import get_context
from typing import Any

LOCAL = "local"
CONNECT_TIMEOUT_S = 10.0  # to reach a remote scheduler
SCHEDULER_HELP = (
    "run on the Dask cluster at ADDRESS (tcp://HOST:8786; 'local' for a LocalCluster of "
    "--workers processes; needs the cluster extra)"
)


class ClusterError(RuntimeError):
    """The scheduler could not be reached or `distributed` is missing; says which."""


def have_dask() -> bool:
    """Whether dask.distributed is installed (the `cluster` extra)."""
    return importlib.util.find_spec("distributed") is not None


def describe(workers: int, scheduler: str | None) -> str:
    """Where `run_tasks` will run with these arguments, in words."""
    if scheduler not in (None, LOCAL):
        return f"Dask cluster at {scheduler}"
    if scheduler == LOCAL or (workers > 1 and have_dask()):
        return f"Dask LocalCluster, {workers} worker process(es) on 127.0.0.1"
    if workers > 1:
        return f"{workers} local processes"
    return "this process"


def check_workers(workers: object) -> int:
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers: must be an integer >= 1 (got {workers!r})")
    return workers


@contextmanager
def dask_client(scheduler: str | None, workers: int) -> Iterator[Any]:
    """A `distributed.Client` on `scheduler`, or on a fresh LocalCluster of `workers`."""
    if not have_dask():
        raise ClusterError(
            "scheduler: dask.distributed is not installed (pip install 'tandem-lift[cluster]')"
        )
    from distributed import Client, LocalCluster

    if scheduler in (None, LOCAL):
        cluster = LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
            silence_logs=40,  # logging.ERROR: the progress bar stays readable
        )
        try:
            with Client(cluster) as client:
                yield client
        finally:
            cluster.close()
        return
    try:
        client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError, ValueError) as exc:
        raise ClusterError(f"scheduler: cannot reach {scheduler}: {exc}") from None
    try:
        yield client
    finally:
        client.close()


class Engine:
    """Runs batches of independent tasks where the module docstring says; reusable.

    ``with Engine(workers, scheduler) as eng: eng.map(fn, tasks, shared)`` keeps one pool
    or cluster connection across several batches (the stages of a grid search). With
    `shared`, tasks run as ``fn(shared, task)`` and `shared` travels to each worker once
    (Dask: scattered; a process pool: with every task).
    """

    def __init__(self, workers: int = 1, scheduler: str | None = None, spawn: bool = False):
        self.workers = check_workers(workers)
        self.scheduler = scheduler
        self.spawn = spawn  # pool processes start fresh (tasks that open sockets/threads)
        self.use_dask = scheduler is not None or (workers > 1 and have_dask())
        self._stack = ExitStack()
        self._client: Any = None
        self._pool: ProcessPoolExecutor | None = None

    @property
    def where(self) -> str:
        return describe(self.workers, self.scheduler)

    def __enter__(self) -> Engine:
        if self.use_dask:
            self._client = self._stack.enter_context(dask_client(self.scheduler, self.workers))
        elif self.workers > 1:
            ctx = get_context("spawn") if self.spawn else None
            self._pool = self._stack.enter_context(
                ProcessPoolExecutor(max_workers=self.workers, mp_context=ctx)
            )
        return self

    def __exit__(self, *exc: object) -> None:
        self._stack.close()
        self._client = self._pool = None

    def tasks(
        self, fn: Callable[..., Any], tasks: Sequence[Any], shared: Any = None
    ) -> Iterator[tuple[int, Any]]:
        """Yield ``(i, result of task i)`` in completion order."""
        args = () if shared is None else (shared,)
        if self._client is not None:
            from distributed import as_completed as dask_completed

            if shared is not None:
                # hash=False: a fresh key per batch; a shared key could be released by the
                # previous batch while this one still needs it ("lost dependencies")
                args = (self._client.scatter(shared, broadcast=True, hash=False),)
            futures = [self._client.submit(fn, *args, t, pure=False) for t in tasks]
            index = {f.key: i for i, f in enumerate(futures)}
            for fut in dask_completed(futures):
                yield index[fut.key], fut.result()
        elif self._pool is not None:
            pending = {self._pool.submit(fn, *args, t): i for i, t in enumerate(tasks)}
            for fut in as_completed(pending):
                yield pending[fut], fut.result()
        else:
            for i, t in enumerate(tasks):
                yield i, fn(*args, t)

    def map(
        self,
        fn: Callable[..., Any],
        tasks: Sequence[Any],
        shared: Any = None,
        done: Callable[[int, Any], None] | None = None,
    ) -> list[Any]:
        """Every task's result, in task order; `done(i, result)` as each finishes."""
        out: list[Any] = [None] * len(tasks)
        for i, res in self.tasks(fn, tasks, shared):
            out[i] = res
            if done is not None:
                done(i, res)
        return out


def run_ordered(
    fn: Callable[..., Any],
    tasks: Sequence[Any],
    workers: int = 1,
    scheduler: str | None = None,
    shared: Any = None,
    spawn: bool = False,
    done: Callable[[int, Any], None] | None = None,
) -> list[Any]:
    """One batch on a fresh `Engine` (see `Engine.map`)."""
    if not tasks:
        return []
    workers = min(check_workers(workers), len(tasks))
    with Engine(workers, scheduler, spawn) as eng:
        return eng.map(fn, tasks, shared, done)
