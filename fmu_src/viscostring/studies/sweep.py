"""Parameter sweeps with an incremental, resumable results table (CSV), run by the studies' TaskRunner.

:func:`run_sweep` evaluates ``func(point, **shared)`` for every point (a dict of scalars) and
appends one CSV row per finished point as it arrives (flushed and fsync'ed), so an interrupted
sweep loses at most the points that were running. Called again on the same file it computes only
the points that are missing or failed before. Where the points run (serial, a local Dask cluster,
an existing one), retries, progress and failure reports are those of :class:`tasks.TaskRunner`: a
point whose function raises is retried ``retries`` times, then written with ``status = failed``,
the number of attempts and the error text, never dropped.
"""

from __future__ import annotations

import csv
import json
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable, Mapping, Sequence

from .tasks import TaskOutcome, TaskRunner, check_retries

STATUS_OK = "ok"
STATUS_FAILED = "failed"
#: Bookkeeping columns written after the point fields and before the result columns.
META_COLUMNS = ("status", "attempts", "error", "wall_s", "worker")


@dataclass
class SweepReport:
    """Outcome of :func:`run_sweep`.

    Attributes
    ----------
    rows : list of dict
        One row per point, in the order of ``points`` (values as written to the CSV, parsed back:
        floats where they parse, else strings).
    computed : list of dict
        Points evaluated by this call (in completion order).
    reused : list of dict
        Points taken from the existing results file.
    failed : list of dict
        Rows whose status is ``failed`` after the retries.
    path : Path
        The results file.
    wall_time : float
        Seconds spent in this call (including cluster start-up).
    compute_time : float
        Seconds from the first submission to the last result (cluster start-up excluded).
    """

    rows: list
    computed: list
    reused: list
    failed: list
    path: Path
    wall_time: float
    compute_time: float = 0.0
    n_workers: int = 1


def _fmt(value) -> str:
    """Exact, round-trippable text of a table value."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value)
    try:
        import numpy as np
        if isinstance(value, np.floating):
            return repr(float(value))
        if isinstance(value, np.integer):
            return str(int(value))
    except ImportError:  # pragma: no cover
        pass
    return str(value)


def _parse(text: str):
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


def point_key(point: Mapping, fields: Sequence[str]) -> tuple[str, ...]:
    """The identity of a point: its field values as exact text."""
    return tuple(_fmt(point[f]) for f in fields)


class ResultsFile:
    """Append-only CSV of sweep rows with a JSON sidecar describing the study (``meta``).

    The header is ``point fields + META_COLUMNS + result columns``. Reading keeps, per point, the
    last complete row; a truncated last line (the process was killed while writing) is ignored.
    """

    def __init__(self, path, point_fields: Sequence[str], columns: Sequence[str], meta: Mapping | None = None):
        self.path = Path(path)
        self.point_fields = tuple(point_fields)
        self.columns = tuple(columns)
        clash = set(self.point_fields) & (set(self.columns) | set(META_COLUMNS))
        if clash:
            raise ValueError(f"point fields {sorted(clash)} clash with result/bookkeeping columns")
        self.header = self.point_fields + META_COLUMNS + self.columns
        self.meta = dict(meta or {})
        self.meta_path = self.path.with_name(self.path.name + ".meta.json")

    # -- reading -------------------------------------------------------------------------------
    def read(self) -> dict[tuple, dict]:
        """Rows of the file by point key (last complete row wins); {} if there is no file."""
        if not self.path.exists():
            return {}
        rows: dict[tuple, dict] = {}
        with open(self.path, newline="") as fh:
            reader = csv.reader(fh)
            try:
                header = next(reader)
            except StopIteration:
                return {}
            if tuple(header) != self.header:
                raise ValueError(f"{self.path} has columns {header}, this sweep writes {list(self.header)}; "
                                 f"use another results file or overwrite=True")
            for values in reader:
                if len(values) != len(self.header):
                    continue   # truncated line from an interrupted write
                row = dict(zip(self.header, values))
                if row["status"] not in (STATUS_OK, STATUS_FAILED):
                    continue
                rows[tuple(row[f] for f in self.point_fields)] = row
        return rows

    def check_meta(self) -> None:
        """Raise ValueError if the file was written by a differently configured study."""
        if not self.meta_path.exists():
            return
        old = json.loads(self.meta_path.read_text())
        if old != json.loads(json.dumps(self.meta)):
            changed = sorted(k for k in set(old) | set(self.meta) if old.get(k) != self.meta.get(k))
            raise ValueError(f"{self.path} was written by a study with different settings "
                             f"(differing: {changed}); use another results file or overwrite=True")

    # -- writing -------------------------------------------------------------------------------
    def start(self, overwrite: bool) -> None:
        """Create the file (header + sidecar) unless it exists and is being resumed."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if overwrite or not self.path.exists() or self.path.stat().st_size == 0:
            with open(self.path, "w", newline="") as fh:
                csv.writer(fh).writerow(self.header)
                _sync(fh)
        elif not self._ends_with_newline():
            with open(self.path, "a", newline="") as fh:   # close a truncated last line
                fh.write("\n")
                _sync(fh)
        self.meta_path.write_text(json.dumps(self.meta, indent=1, sort_keys=True))

    def _ends_with_newline(self) -> bool:
        with open(self.path, "rb") as fh:
            fh.seek(-1, os.SEEK_END)
            return fh.read(1) == b"\n"

    def append(self, row: Mapping) -> None:
        """Append one row and force it to disk."""
        with open(self.path, "a", newline="") as fh:
            csv.writer(fh).writerow([_fmt(row.get(c, "")) for c in self.header])
            _sync(fh)

    def compact(self, keys_in_order: Iterable[tuple], rows: Mapping[tuple, dict]) -> None:
        """Rewrite the file with one row per point in point order (atomic replace)."""
        tmp = self.path.with_name(self.path.name + ".tmp")
        with open(tmp, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(self.header)
            for k in keys_in_order:
                if k in rows:
                    w.writerow([rows[k].get(c, "") for c in self.header])
            _sync(fh)
        os.replace(tmp, self.path)


def _sync(fh) -> None:
    fh.flush()
    os.fsync(fh.fileno())


def run_sweep(func: Callable, points: Sequence[Mapping], path, *, columns: Sequence[str],
              meta: Mapping | None = None, shared: Mapping | None = None, scheduler=None,
              n_workers: int | None = None, retries: int = 1, resume: bool = True,
              overwrite: bool = False, progress: bool = True, desc: str = "sweep",
              on_result: Callable[[dict], None] | None = None) -> SweepReport:
    """Evaluate ``func(point, **shared)`` for every point; write each result as it arrives.

    Parameters
    ----------
    func : callable
        Importable (module-level) function returning a mapping of result columns; it raises on
        failure. Must be deterministic for resumed and parallel tables to match serial ones.
    points : sequence of dict
        The sweep points; all share the same keys (the point fields, first columns of the table).
    path : path
        Results CSV (a ``.meta.json`` sidecar records ``meta``).
    columns : sequence of str
        Result columns, in table order; values missing from a result are left empty.
    meta : mapping, optional
        JSON-serializable description of the study; resuming a file written with other ``meta``
        is refused, so a table never mixes two configurations.
    shared : mapping, optional
        Keyword arguments passed to every call (scattered once to the workers).
    scheduler, n_workers, retries
        See :class:`tasks.TaskRunner`.
    resume : bool
        Reuse the rows already in ``path`` (points with status ok); failed points are recomputed.
    overwrite : bool
        Start a fresh file (discarding existing rows).
    progress : bool
        Show a progress bar.
    on_result : callable, optional
        Called with each new row after it has been written (in this process).

    Returns
    -------
    SweepReport
    """
    t_start = time.perf_counter()
    points = [dict(p) for p in points]
    if not points:
        raise ValueError("points must not be empty")
    fields = tuple(points[0])
    for p in points:
        if tuple(p) != fields:
            raise ValueError(f"every point needs the fields {fields}, got {tuple(p)}")
    check_retries(retries)
    keys = [point_key(p, fields) for p in points]
    if len(set(keys)) != len(keys):
        raise ValueError("points must be distinct")
    runner = TaskRunner(scheduler, n_workers)       # validates scheduler and n_workers first
    results = ResultsFile(path, fields, columns, meta)
    if overwrite:
        existing = {}
    else:
        results.check_meta()
        existing = results.read()
        if existing and not resume:
            raise ValueError(f"{path} already holds results; pass resume=True or overwrite=True")
    done = {k: r for k, r in existing.items() if r["status"] == STATUS_OK}
    todo = [p for k, p in zip(keys, points) if k not in done]
    rows = dict(existing)
    computed: list[dict] = []

    def record(outcome: TaskOutcome) -> None:
        point = todo[outcome.index]
        row = {**point, **(outcome.value or {})}
        row["status"] = STATUS_OK if outcome.ok else STATUS_FAILED
        row["attempts"] = outcome.attempts
        row["error"] = "" if outcome.ok else outcome.error
        if outcome.ok:
            row["wall_s"], row["worker"] = outcome.wall_s, outcome.worker
        results.append(row)
        text_row = {c: _fmt(row.get(c, "")) for c in results.header}
        rows[point_key(point, fields)] = text_row
        computed.append(point)
        if on_result is not None:
            on_result(text_row)

    n_used = 1
    t_compute = time.perf_counter()
    with runner:
        results.start(overwrite=overwrite)
        n_used = runner.n_workers
        t_compute = time.perf_counter()
        if todo:
            runner.run(func, todo, shared=shared, retries=retries, on_outcome=record,
                       progress=progress, desc=desc, unit="point")
    compute_time = time.perf_counter() - t_compute
    results.compact(keys, rows)
    table = [{c: (_parse(v) if v != "" else math.nan) if c in results.columns or c in fields or c in ("wall_s", "attempts") else v
              for c, v in rows[k].items()} for k in keys if k in rows]
    failed = [r for r in table if r["status"] == STATUS_FAILED]
    reused = [p for k, p in zip(keys, points) if k in done]
    return SweepReport(table, computed, reused, failed, results.path, time.perf_counter() - t_start,
                       compute_time, n_used)
