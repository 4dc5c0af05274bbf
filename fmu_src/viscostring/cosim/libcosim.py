"""Run an SSP system under libcosim (the Open Simulation Platform's co-simulation library, through
libcosimpy): a third-party FMI host to check the project's SSP files and FMUs against.

libcosim reads the SSP's components, connections and parameter bindings itself; this module only
sets extra start values, steps with a fixed communication step and records chosen outputs. It
needs the optional dependency ``libcosimpy`` (``pip install libcosimpy``; in the ``test`` extra).
pythonfmu FMUs load in this process because it already holds libpython; a C host would need
LD_PRELOAD (see the README). libcosim writes the FMUs' log messages to stderr.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field
from typing import Iterable, Mapping

import numpy as np

#: libcosim counts time in integer nanoseconds.
NANOSECONDS = 1_000_000_000
#: libcosim's variable type code of an Integer (CosimVariableType.INTEGER).
INTEGER = 1
LOG_LEVELS = ("trace", "debug", "info", "warning", "error", "fatal")


class LibcosimError(RuntimeError):
    """libcosim refused the system or a step failed."""


@dataclass
class LibcosimResult:
    """Recorded outputs of a libcosim run.

    Attributes
    ----------
    time : ndarray, shape (K,)
        Communication points [s] after each step (h, 2h, ..., stop_time).
    values : dict of str to ndarray, shape (K,)
        ``"component.variable"`` -> its value at each time.
    steps : int
        Communication steps taken.
    wall_after_init : float
        Wall time [s] of all steps after the first one (the first includes initialization).
    """

    time: np.ndarray
    values: dict = field(default_factory=dict)
    steps: int = 0
    wall_after_init: float = math.nan

    def __getitem__(self, name: str) -> np.ndarray:
        return self.values[name]


def _import():
    try:
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
        from libcosimpy.CosimObserver import CosimObserver
    except ImportError:
        raise LibcosimError("libcosimpy is not installed: pip install libcosimpy (or the test "
                            "extra, pip install -e '.[test]')") from None
    return CosimExecution, CosimLogLevel, log_output_level, CosimObserver


def _ns(seconds: float, name: str) -> int:
    if not (isinstance(seconds, (int, float)) and math.isfinite(seconds) and seconds > 0):
        raise ValueError(f"{name} must be a finite time > 0 s, got {seconds!r}")
    ns = round(seconds * NANOSECONDS)
    if ns <= 0 or abs(ns - seconds * NANOSECONDS) > 1e-6 * NANOSECONDS * seconds:
        raise ValueError(f"{name} = {seconds!r} s is not a whole number of nanoseconds")
    return ns


def run_ssp(path: str | os.PathLike, stop_time: float, step: float,
            record: Iterable[str] = (), parameters: Mapping[str, float] | None = None,
            log_level: str = "warning") -> LibcosimResult:
    """Simulate the SSP at ``path`` from 0 to ``stop_time`` with communication step ``step`` [s].

    Parameters
    ----------
    path : path
        An SSP archive or its SystemStructure.ssd.
    stop_time, step : float
        Stop time and fixed communication step [s]; stop_time must be a whole number of steps.
    record : iterable of str
        ``"component.variable"`` names of Real variables to record at every communication point.
    parameters : mapping, optional
        ``"component.variable"`` -> start value (Real or Integer), set before the first step.
    log_level : str
        libcosim's log level on stderr, one of LOG_LEVELS.
    """
    CosimExecution, CosimLogLevel, log_output_level, CosimObserver = _import()
    if log_level not in LOG_LEVELS:
        raise ValueError(f"log_level must be one of {LOG_LEVELS}, got {log_level!r}")
    h = _ns(step, "step")
    n_steps = round(_ns(stop_time, "stop_time") / h)
    if n_steps * h != _ns(stop_time, "stop_time"):
        raise ValueError(f"stop_time = {stop_time!r} s is not a whole number of steps of {step!r} s")
    log_output_level(getattr(CosimLogLevel, log_level.upper()))
    ex = CosimExecution.from_ssp_file(str(path), step_size=h)
    if ex is None:
        raise LibcosimError(f"libcosim could not load {str(path)!r} (see its log on stderr)")
    index = {s.name.decode(): s.index for s in ex.slave_infos()}
    variables = {}
    for comp, idx in index.items():
        for v in ex.slave_variables(idx):
            variables[f"{comp}.{v.name.decode()}"] = (idx, v.reference, v.type)
    for name, value in (parameters or {}).items():
        if name not in variables:
            raise ValueError(f"parameter {name!r} is not a variable of the system")
        idx, ref, vtype = variables[name]
        if int(vtype) == INTEGER:
            ex.integer_initial_value(idx, ref, int(value))
        else:
            ex.real_initial_value(idx, ref, float(value))
    wanted = list(record)
    for name in wanted:
        if name not in variables:
            raise ValueError(f"record name {name!r} is not a variable of the system")
    observer = CosimObserver.create_last_value()
    ex.add_observer(observer)
    by_slave: dict[int, list] = {}
    for k, name in enumerate(wanted):
        idx, ref, _ = variables[name]
        by_slave.setdefault(idx, []).append((k, ref))
    out = np.full((n_steps, len(wanted)), np.nan)

    def sample(row):
        for idx, items in by_slave.items():
            vals = observer.last_real_values(idx, [ref for _, ref in items])
            for (k, _), v in zip(items, vals):
                out[row, k] = v

    if not ex.step(1):
        raise LibcosimError("libcosim: the first step (initialization) failed (see stderr)")
    sample(0)
    start = time.perf_counter()
    for row in range(1, n_steps):
        if not ex.step(1):
            raise LibcosimError(f"libcosim: step {row + 1} (t = {(row + 1) * step:.6g} s) failed "
                                f"(see stderr)")
        if wanted:
            sample(row)
    wall = time.perf_counter() - start
    t = np.arange(1, n_steps + 1) * (h / NANOSECONDS)
    return LibcosimResult(t, {name: out[:, k] for k, name in enumerate(wanted)}, n_steps, wall)
