"""The one task runner of the studies: serial or on Dask, with retries, progress and failure reports.

:class:`TaskRunner` evaluates ``func(item, **shared)`` for many items and hands each outcome
(value or error text, attempts, wall and CPU seconds, worker) to a callback in this process as
it arrives. The rpm sweep (``sweep.run_sweep``), the saturation maps and the stability charts all
run through it, so they share one behaviour:

- where the work runs (``scheduler``): ``None`` or ``"local"`` starts a ``distributed.LocalCluster``
  of ``n_workers`` single-threaded worker processes (default: one per core) and closes it
  afterwards; ``"tcp://host:port"`` connects to an existing cluster (workers need viscostring
  installed); a ``distributed.Client`` is used as is; ``"serial"`` is a plain loop in this
  process, the reference for the parallel runs;
- the local cluster runs without Dask's statistical profiler: it samples every worker thread each
  10 ms and cost these pure-Python tasks 30 % CPU (measured: 7.3 s against 5.6 s for the same
  belt points). Clusters passed in keep their own settings (start their workers with
  ``distributed.worker.profile.enabled: false``);
- large read-only inputs (``shared``) are scattered to the workers once;
- a task whose function raises is resubmitted up to ``retries`` times; a worker that dies
  mid-task is replaced and Dask reschedules its task (after repeated losses Dask gives up with
  KilledWorker, which counts as a failed attempt); a task that still fails is reported with its
  error text and attempts, never dropped;
- a tqdm progress bar on stderr.

Without the ``dask`` extra only ``scheduler="serial"`` works; the others raise
:class:`DaskMissingError` saying which extra to install.
"""

from __future__ import annotations

import os
import sys
import time
import traceback
from dataclasses import dataclass
from typing import Callable, Mapping, Sequence

#: Longest error text kept per failed task (the full traceback goes to the log).
MAX_ERROR_CHARS = 2000

#: What to tell a user whose environment lacks Dask.
DASK_HINT = ("needs Dask, which is the optional 'dask' extra: pip install 'viscostring[dask]' "
             "(or -e '.[dask]' from a clone); or run in this process with scheduler='serial' "
             "(--scheduler serial on the command line)")


class DaskMissingError(RuntimeError):
    """A Dask scheduler was asked for but dask.distributed is not installed."""


@dataclass
class TaskOutcome:
    """What one item gave.

    Attributes
    ----------
    index : int
        Position of the item in the submitted sequence.
    value : object
        The function's return value (None if it failed).
    error : str or None
        Error text of the last attempt (None on success).
    attempts : int
        Attempts made (1 = no retry).
    wall_s, cpu_s : float
        Wall and CPU seconds of the successful attempt (NaN on failure).
    worker : str
        ``host:pid`` of the process that computed it ("" on failure).
    """

    index: int
    value: object
    error: str | None
    attempts: int
    wall_s: float = float("nan")
    cpu_s: float = float("nan")
    worker: str = ""

    @property
    def ok(self) -> bool:
        return self.error is None


def _timed_call(func: Callable, item, shared: Mapping) -> dict:
    """Run one item where it is scheduled; the value with its wall and CPU time and the worker."""
    t0, c0 = time.perf_counter(), time.process_time()
    value = func(item, **shared)
    return {"value": value, "wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0,
            "worker": f"{os.uname().nodename}:{os.getpid()}"}


def error_text(exc: BaseException) -> str:
    """One-paragraph text of an exception (type and message), at most MAX_ERROR_CHARS."""
    return "".join(traceback.format_exception_only(type(exc), exc)).strip()[:MAX_ERROR_CHARS]


def check_retries(retries) -> int:
    """``retries`` as int; ValueError unless it is an integer >= 0."""
    if isinstance(retries, bool) or not isinstance(retries, int) or retries < 0:
        raise ValueError(f"retries must be an integer >= 0, got {retries!r}")
    return retries


class TaskRunner:
    """Serial or Dask execution of study tasks (see the module docstring); a context manager.

    Parameters
    ----------
    scheduler : None, "local", "serial", a scheduler address or a distributed.Client
    n_workers : int, optional
        Workers of the local cluster (default: one per core).
    threads_per_worker : int
        Threads per local worker (1: the tasks are CPU-bound numpy/Python).

    Attributes
    ----------
    n_workers : int
        Workers available once entered (1 for "serial").
    client : distributed.Client or None
    """

    def __init__(self, scheduler=None, n_workers: int | None = None, threads_per_worker: int = 1):
        if not (scheduler is None or isinstance(scheduler, str) or _is_client(scheduler)):
            raise ValueError(f"scheduler must be None, 'local', 'serial', a scheduler address or a "
                             f"distributed.Client, got {scheduler!r}")
        if n_workers is not None and (isinstance(n_workers, bool) or not isinstance(n_workers, int)
                                      or n_workers < 1):
            raise ValueError(f"n_workers must be an integer >= 1, got {n_workers!r}")
        self.scheduler = scheduler
        self.requested_workers = n_workers
        self.threads_per_worker = int(threads_per_worker)
        self.client = None
        self.n_workers = 1
        self._cluster = None
        self._own_client = False

    @property
    def serial(self) -> bool:
        return self.scheduler == "serial"

    # -- cluster ---------------------------------------------------------------------------------
    def __enter__(self) -> "TaskRunner":
        if self.serial:
            return self
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            raise DaskMissingError(f"scheduler {self.scheduler or 'local'!r} {DASK_HINT}") from None
        if self.scheduler is None or self.scheduler == "local":
            import dask
            n = self.requested_workers or os.cpu_count() or 1
            with dask.config.set({"distributed.worker.profile.enabled": False}):
                self._cluster = LocalCluster(n_workers=n, threads_per_worker=self.threads_per_worker,
                                             processes=True, dashboard_address=None, silence_logs=50)
            self.client, self._own_client = Client(self._cluster), True
        elif isinstance(self.scheduler, str):
            self.client, self._own_client = Client(self.scheduler), True
        else:
            self.client = self.scheduler
        self.n_workers = max(1, len(self.client.scheduler_info().get("workers", {})))
        return self

    def __exit__(self, *exc) -> None:
        if self._own_client and self.client is not None:
            self.client.close()
        if self._cluster is not None:
            self._cluster.close()
        self.client, self._cluster, self._own_client = None, None, False

    # -- running ---------------------------------------------------------------------------------
    def run(self, func: Callable, items: Sequence, *, shared: Mapping | None = None,
            retries: int = 1, on_outcome: Callable[[TaskOutcome], None] | None = None,
            progress: bool = True, desc: str = "tasks", unit: str = "task") -> list[TaskOutcome]:
        """Evaluate ``func(item, **shared)`` for every item.

        Parameters
        ----------
        func : callable
            Importable or picklable; raises on failure. Deterministic, so that parallel results
            equal serial ones.
        items : sequence
            One task per item.
        shared : mapping, optional
            Keyword arguments of every call (scattered once to the workers).
        retries : int
            Extra attempts for an item whose function raises.
        on_outcome : callable, optional
            Called in this process with each TaskOutcome as it arrives (completion order).
        progress : bool
            tqdm bar on stderr.

        Returns
        -------
        list of TaskOutcome
            In item order.
        """
        retries = check_retries(retries)
        shared = dict(shared or {})
        outcomes: list[TaskOutcome | None] = [None] * len(items)
        bar = _bar(len(items), desc, unit) if progress and items else None

        def finish(outcome: TaskOutcome) -> None:
            outcomes[outcome.index] = outcome
            if on_outcome is not None:
                on_outcome(outcome)
            if bar is not None:
                bar.update(1)

        try:
            if self.serial:
                self._run_serial(func, items, shared, retries, finish)
            else:
                if self.client is None:
                    raise RuntimeError("enter the TaskRunner (with TaskRunner(...) as runner) before run()")
                self._run_dask(func, items, shared, retries, finish)
        finally:
            if bar is not None:
                bar.close()
        return outcomes

    @staticmethod
    def _run_serial(func, items, shared, retries, finish) -> None:
        for index, item in enumerate(items):
            for attempt in range(1, retries + 2):
                try:
                    out = _timed_call(func, item, shared)
                except Exception as exc:        # a failed item is reported, never dropped
                    error = error_text(exc)
                else:
                    finish(TaskOutcome(index, out["value"], None, attempt, out["wall_s"],
                                       out["cpu_s"], out["worker"]))
                    break
            else:
                finish(TaskOutcome(index, None, error, retries + 1))

    def _run_dask(self, func, items, shared, retries, finish) -> None:
        from distributed import as_completed

        client = self.client
        shared_f = {k: client.scatter(v, broadcast=True, hash=False) for k, v in shared.items()}
        futures = {client.submit(_timed_call, func, item, shared_f, pure=False): (index, 1)
                   for index, item in enumerate(items)}
        pending = as_completed(list(futures))
        for fut in pending:
            index, attempt = futures.pop(fut)
            try:
                out = fut.result()
            except Exception as exc:            # includes KilledWorker after repeated worker loss
                if attempt <= retries:
                    again = client.submit(_timed_call, func, items[index], shared_f, pure=False)
                    futures[again] = (index, attempt + 1)
                    pending.add(again)
                    continue
                finish(TaskOutcome(index, None, error_text(exc), attempt))
            else:
                finish(TaskOutcome(index, out["value"], None, attempt, out["wall_s"], out["cpu_s"],
                                   out["worker"]))


def _is_client(obj) -> bool:
    try:
        from distributed import Client
    except ImportError:
        return False
    return isinstance(obj, Client)


def _bar(total: int, desc: str, unit: str):
    from tqdm.auto import tqdm
    return tqdm(total=total, desc=desc, unit=unit, mininterval=0.5, file=sys.stderr)
