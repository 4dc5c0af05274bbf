"""Fixed-step co-simulation master on fmpy's FMU2Slave.

The master (:class:`Master`):

- loads every FMU once (one extraction per distinct file, one instance per component);
- initializes: start values in initialization mode, then output -> input exchange repeated until
  the connected values stop changing (a consistent initial exchange, so the first step already
  sees the partners' initial outputs), then exits initialization mode;
- steps with a fixed communication step h: Gauss-Seidel (components step in list order, each
  sees the newest outputs of those before it) or Jacobi (all step on the outputs at t_k). Every
  input is held over the step (zero-order hold), so both schemes are first order in h;
- records chosen outputs at every communication point;
- stops at the first FMU call that fails, raising :class:`CosimError` with the component, the
  FMI function, the time and the FMU's last log messages.
"""

from __future__ import annotations

import logging
import math
import os
import shutil
import tempfile
from ctypes import byref
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Mapping, Sequence

import numpy as np

from .ssp import read_ssp
from .system import SCHEMES, ComponentSpec, SystemSpec, as_bool, as_float, as_int, split_name

log = logging.getLogger(__name__)

#: Initial exchange: largest number of output -> input passes before giving up, and the relative
#: change of every connected value below which the exchange counts as consistent. The loop ends
#: after as many passes as the longest chain of direct feedthrough, at most one per component.
MAX_INIT_PASSES = 32
INIT_RTOL = 1e-12

#: Relative slack when checking that the run is a whole number of communication steps.
STEP_COUNT_RTOL = 1e-9

#: How many of an FMU's last log messages a CosimError quotes.
ERROR_LOG_LINES = 8


class CosimError(RuntimeError):
    """An FMU call failed during co-simulation.

    Attributes
    ----------
    component : str
        Instance name of the failing component.
    function : str
        FMI function that failed (e.g. ``fmi2DoStep``).
    time : float
        Communication point [s] at which the call was made.
    messages : list of str
        The FMU's last log messages.
    """

    def __init__(self, component: str, function: str, time: float, status: str, messages: Sequence[str]):
        self.component = component
        self.function = function
        self.time = time
        self.status = status
        self.messages = list(messages)
        text = f"component '{component}' failed in {function} at t={time:.9g} s (status {status})"
        if self.messages:
            text += ": " + " | ".join(self.messages)
        super().__init__(text)


@dataclass
class CosimResult:
    """Recorded outputs: ``time`` [s], shape (K,), and ``values[name]``, shape (K,), per
    recorded ``"component.variable"``; ``messages[component]``: the FMU's last log messages."""

    time: np.ndarray
    values: dict
    messages: dict = field(default_factory=dict)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.values[name]


#: Log labels of messages that report a failure (quoted first in a CosimError).
_FAILURE_LABELS = ("[DISCARD]", "[ERROR]", "[FATAL]")

#: Log buffers of the live instances by instance name (see _Instance.logger).
_LOGS: dict[str, list] = {}


class _Instance:
    """One loaded FMU instance with its variable table and log."""

    def __init__(self, spec: ComponentSpec, unzipdir: str, model_description):
        from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                               fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
        from fmpy import calloc, free
        self.name = spec.name
        self.spec = spec
        self.md = model_description
        if model_description.coSimulation is None:
            raise ValueError(f"component {spec.name!r}: {spec.source} does not support co-simulation")
        self.variables = {v.name: v for v in model_description.modelVariables}
        self.messages: list[str] = []

        _LOGS[self.name] = self.messages

        def logger(env, instance_name, status, category, message):
            # pythonfmu keeps one logger per process (the last instance's), so route the message
            # by the instance name it carries rather than by this closure.
            name = instance_name.decode("utf-8", "replace") if instance_name else self.name
            text = message.decode("utf-8", "replace") if message else ""
            label = ("OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING")[status] if 0 <= status <= 5 else str(status)
            target = _LOGS.get(name, self.messages)
            target.append(f"[{label}] {text}")
            del target[:-4 * ERROR_LOG_LINES]
            # FMU warnings (e.g. supercritical speed) stay in the buffer and go to INFO: a sweep
            # would repeat them for every point; failures (Discard and worse) go to WARNING.
            if status >= 2:
                log.warning("%s: [%s] %s", name, label, text)
            elif status == 1:
                log.info("%s: [%s] %s", name, label, text)

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(logger)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        try:
            from fmpy.logging import addLoggerProxy
            addLoggerProxy(byref(cb))
        except Exception as exc:  # pragma: no cover - platform without the proxy library
            log.warning("fmpy logger proxy unavailable (%s); FMU messages may be unformatted", exc)
        self._logger = logger          # keep the callbacks alive as long as the instance
        self._callbacks = cb
        self.fmu = FMU2Slave(guid=model_description.guid, unzipDirectory=unzipdir,
                             modelIdentifier=model_description.coSimulation.modelIdentifier,
                             instanceName=spec.name)
        self.fmu.instantiate(callbacks=cb, loggingOn=True)
        self.instantiated = True

    def variable(self, name: str, causalities: Iterable[str] | None = None):
        try:
            v = self.variables[name]
        except KeyError:
            raise ValueError(f"component {self.name!r} has no variable {name!r}") from None
        if causalities is not None and v.causality not in causalities:
            raise ValueError(f"{self.name}.{name} has causality {v.causality!r}, expected one of "
                             f"{tuple(causalities)}")
        return v

    def set_start_values(self, values: Mapping[str, object]) -> None:
        for name, value in values.items():
            v = self.variable(name)
            if v.causality not in ("parameter", "input") and v.initial not in ("exact", "approx"):
                raise ValueError(f"{self.name}.{name} (causality {v.causality}) cannot be given a start value")
            vr = [v.valueReference]
            if v.type == "Real":
                self.fmu.setReal(vr, [as_float(f"{self.name}.{name}", value)])
            elif v.type in ("Integer", "Enumeration"):
                self.fmu.setInteger(vr, [as_int(f"{self.name}.{name}", value)])
            elif v.type == "Boolean":
                self.fmu.setBoolean(vr, [as_bool(f"{self.name}.{name}", value)])
            elif v.type == "String":
                self.fmu.setString(vr, [str(value).encode("utf-8")])
            else:
                raise ValueError(f"{self.name}.{name}: unsupported type {v.type}")


class Master:
    """Fixed-step co-simulation of a :class:`SystemSpec` (see the module docstring).

    Parameters
    ----------
    system : SystemSpec
    scheme : {"gauss-seidel", "jacobi"}, optional
        Overrides ``system.scheme``.

    Use as a context manager, or call :meth:`close`; :func:`simulate` does both.
    """

    def __init__(self, system: SystemSpec, scheme: str | None = None):
        from fmpy import extract, read_model_description
        system.validate()
        self.system = system
        self.scheme = system.scheme if scheme is None else scheme
        if self.scheme not in SCHEMES:
            raise ValueError(f"scheme must be one of {SCHEMES}, got {self.scheme!r}")
        self.time = float(system.start_time)
        self._tmp = tempfile.mkdtemp(prefix="viscostring_cosim_")
        self.instances: list[_Instance] = []
        self._initialized = False
        try:
            unzipped: dict[str, tuple[str, object]] = {}
            for comp in system.components:
                path = self._resolve(comp.source)
                if path not in unzipped:
                    target = os.path.join(self._tmp, f"fmu{len(unzipped)}")
                    extract(path, target)
                    unzipped[path] = (target, read_model_description(path, validate=False))
                unzipdir, md = unzipped[path]
                self.instances.append(_Instance(comp, unzipdir, md))
            self._by_name = {inst.name: inst for inst in self.instances}
            self._build_connections()
        except BaseException:
            self.close()
            raise

    # -- setup ---------------------------------------------------------------------------------
    def _resolve(self, source: str) -> str:
        p = Path(source)
        if not p.is_absolute() and self.system.base_dir is not None:
            p = Path(self.system.base_dir) / p
        if not p.is_file():
            raise FileNotFoundError(f"FMU {source!r} not found (looked at {p})")
        return str(p.resolve())

    def _build_connections(self) -> None:
        """Per component: the output VRs to read after each step and the input VRs to set before it."""
        self._out_vrs = {inst.name: [] for inst in self.instances}   # (vr, key)
        self._in_links = {inst.name: [] for inst in self.instances}  # (vr, source key, factor, offset)
        self._recorded: list[str] = []
        for con in self.system.connections:
            src = self._by_name[con.start[0]].variable(con.start[1], ("output", "calculatedParameter", "parameter", "local"))
            dst = self._by_name[con.end[0]].variable(con.end[1], ("input",))
            for end, v in ((con.start, src), (con.end, dst)):
                if v.type != "Real":
                    raise ValueError(f"connection {con}: only Real variables can be connected, "
                                     f"{end[0]}.{end[1]} is {v.type}")
            self._watch(con.start[0], con.start[1])
            self._in_links[con.end[0]].append((dst.valueReference, f"{con.start[0]}.{con.start[1]}",
                                               float(con.factor), float(con.offset)))
        self.values: dict[str, float] = {}

    def _watch(self, comp: str, var: str) -> str:
        key = f"{comp}.{var}"
        inst = self._by_name[comp]
        v = inst.variable(var)
        if v.type != "Real":
            raise ValueError(f"only Real variables can be recorded or connected, {key} is {v.type}")
        if all(k != key for _, k in self._out_vrs[comp]):
            self._out_vrs[comp].append((v.valueReference, key))
        return key

    # -- guarded FMI calls -----------------------------------------------------------------------
    def _call(self, inst: _Instance, fname: str, fn, *args):
        """``fn(*args)``; an FMI status above Warning becomes a CosimError for ``inst``."""
        from fmpy.fmi1 import FMICallException
        try:
            return fn(*args)
        except FMICallException as exc:
            status = ("ok", "warning", "discard", "error", "fatal", "pending")[exc.status] \
                if 0 <= exc.status <= 5 else str(exc.status)
            # The failing FMU's own failure messages first, then (a failure often propagates: an
            # FMU with bad parameters outputs NaN and its partner fails first on the NaN input)
            # the other FMUs' errors, so the cause is visible; warnings last.
            own = inst.messages[-ERROR_LOG_LINES:]
            messages = [m for m in own if m.startswith(_FAILURE_LABELS)]
            for other in self.instances:
                if other is not inst:
                    errors = [m for m in other.messages if m.startswith(("[ERROR]", "[FATAL]"))]
                    messages += [f"(also {other.name}: {m})" for m in errors[-2:]]
            messages += [m for m in own if m.startswith("[WARNING]")]
            raise CosimError(inst.name, exc.function or fname, self.time, status, messages) from exc

    def _read_outputs(self, inst: _Instance) -> None:
        pairs = self._out_vrs[inst.name]
        if not pairs:
            return
        vals = self._call(inst, "fmi2GetReal", inst.fmu.getReal, [vr for vr, _ in pairs])
        for (_, key), val in zip(pairs, vals):
            self.values[key] = float(val)

    def _write_inputs(self, inst: _Instance) -> list[float]:
        links = self._in_links[inst.name]
        if not links:
            return []
        vals = [factor * self.values[key] + offset for _, key, factor, offset in links]
        self._call(inst, "fmi2SetReal", inst.fmu.setReal, [vr for vr, _, _, _ in links], vals)
        return vals

    # -- public API ------------------------------------------------------------------------------
    def record(self, names: Iterable[str]) -> list[str]:
        """Register ``"component.variable"`` outputs to record; returns the keys."""
        keys = []
        for name in names:
            comp, var = split_name(name)
            if comp not in self._by_name:
                raise ValueError(f"cannot record {name!r}: no component {comp!r}")
            keys.append(self._watch(comp, var))
        return keys

    def initialize(self, stop_time: float | None = None) -> None:
        """Set start values, exchange until consistent, leave initialization mode (see module doc)."""
        t0 = self.time
        for inst in self.instances:
            self._call(inst, "fmi2SetupExperiment", inst.fmu.setupExperiment, None, t0, stop_time)
            self._call(inst, "fmi2SetXXX", inst.set_start_values, inst.spec.parameters)
        for inst in self.instances:
            self._call(inst, "fmi2EnterInitializationMode", inst.fmu.enterInitializationMode)
        self._initial_exchange()
        for inst in self.instances:
            self._call(inst, "fmi2ExitInitializationMode", inst.fmu.exitInitializationMode)
        for inst in self.instances:
            self._read_outputs(inst)
        for inst in self.instances:
            self._write_inputs(inst)
        self._initialized = True

    def _initial_exchange(self) -> None:
        previous = None
        passes = min(MAX_INIT_PASSES, len(self.instances) + 1)
        for _ in range(passes):
            for inst in self.instances:
                self._read_outputs(inst)
            current = {}
            for inst in self.instances:
                for (vr, key, f, o), val in zip(self._in_links[inst.name], self._write_inputs(inst)):
                    current[(inst.name, vr)] = val
            if previous is not None and all(_settled(current[k], previous[k]) for k in current):
                return
            previous = current
        for inst in self.instances:
            self._read_outputs(inst)
        bad = [f"{k[0]}[vr={k[1]}]" for k in current if not _settled(current[k], previous[k])]
        if bad:
            raise RuntimeError(f"initial exchange did not settle after {passes} passes (algebraic loop?): "
                               f"inputs still changing: {bad}")

    def step(self, h: float) -> None:
        """One communication step of size ``h`` [s] from the current time; advances ``time``."""
        if not self._initialized:
            raise RuntimeError("call initialize() before step()")
        if not (h > 0.0 and math.isfinite(h)):
            raise ValueError(f"communication step h must be finite and > 0, got {h!r}")
        t = self.time
        if self.scheme == "jacobi":
            for inst in self.instances:
                self._write_inputs(inst)
            for inst in self.instances:
                self._call(inst, "fmi2DoStep", inst.fmu.doStep, t, h)
            for inst in self.instances:
                self._read_outputs(inst)
        else:
            for inst in self.instances:
                self._write_inputs(inst)
                self._call(inst, "fmi2DoStep", inst.fmu.doStep, t, h)
                self._read_outputs(inst)
        self.time = t + h

    def run(self, stop_time: float, step: float, record: Iterable[str] = (), progress: bool = False,
            desc: str | None = None) -> CosimResult:
        """Initialize (if needed) and step to ``stop_time``; record outputs at every point.

        ``stop_time - start`` must be a whole number of steps ``step`` (relative slack
        STEP_COUNT_RTOL); communication points are start + k * step (no accumulated round-off).
        """
        keys = self.record(record)
        if self._initialized:      # outputs registered after initialize() have no value yet
            for inst in self.instances:
                self._read_outputs(inst)
        t0 = self.time
        if not (step > 0.0 and math.isfinite(step)):
            raise ValueError(f"step must be finite and > 0, got {step!r}")
        span = float(stop_time) - t0
        n_float = span / step
        n = int(round(n_float))
        if n < 1 or abs(n - n_float) > STEP_COUNT_RTOL * max(1.0, n_float):
            raise ValueError(f"stop_time - start_time = {span!r} s must be a positive whole number of "
                             f"communication steps of {step!r} s (got {n_float:.6g} steps)")
        if not self._initialized:
            self.initialize(stop_time=stop_time)
        times = t0 + step * np.arange(n + 1)
        rec = np.empty((n + 1, len(keys)))
        rec[0] = [self.values[k] for k in keys]
        bar = _progress_bar(n, desc or self.system.name) if progress else None
        try:
            for k in range(n):
                self.step(times[k + 1] - times[k])
                self.time = float(times[k + 1])       # the exact grid point, no accumulated round-off
                rec[k + 1] = [self.values[key] for key in keys]
                if bar is not None:
                    bar.update(1)
        finally:
            if bar is not None:
                bar.close()
        # the instances' own message lists, not copies: what they log at fmi2Terminate (the string
        # FMU's warning of an excursion still open at the end) joins them when the master closes
        return CosimResult(times, {key: rec[:, i].copy() for i, key in enumerate(keys)},
                           {inst.name: inst.messages for inst in self.instances})

    def close(self) -> None:
        """Terminate and free every instance, remove the extracted files (idempotent)."""
        for inst in getattr(self, "instances", []):
            if getattr(inst, "instantiated", False):
                try:
                    if self._initialized:
                        inst.fmu.terminate()
                except Exception as exc:  # a failed FMU may refuse to terminate
                    log.debug("terminate of %s failed: %s", inst.name, exc)
                try:
                    inst.fmu.freeInstance()
                except Exception as exc:
                    log.debug("freeInstance of %s failed: %s", inst.name, exc)
                inst.instantiated = False
        self._initialized = False
        if getattr(self, "_tmp", None):
            shutil.rmtree(self._tmp, ignore_errors=True)
            self._tmp = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _settled(a: float, b: float) -> bool:
    """Two passes of the initial exchange agree (NaN from a failed FMU counts as settled: the
    first step then reports that FMU's failure)."""
    if math.isnan(a) and math.isnan(b):
        return True
    return abs(a - b) <= INIT_RTOL * max(1.0, abs(b))


def _progress_bar(total: int, desc: str):
    from tqdm.auto import tqdm
    return tqdm(total=total, desc=desc, unit="step", mininterval=0.5, leave=False)


def simulate(system: SystemSpec | str | os.PathLike, stop_time: float | None = None,
             step: float | None = None, record: Iterable[str] = (), scheme: str | None = None,
             parameters: Mapping[str, object] | None = None, progress: bool = False) -> CosimResult:
    """Co-simulate ``system`` (a SystemSpec or an .ssp path) and return the recorded outputs.

    Parameters
    ----------
    system : SystemSpec or path
    stop_time, step : float, optional
        Stop time and communication step [s]; default: the system's default experiment.
    record : iterable of str
        ``"component.variable"`` outputs to record.
    scheme : {"gauss-seidel", "jacobi"}, optional
        Default: the system's scheme.
    parameters : mapping, optional
        Start-value overrides, ``{"component.variable": value}``.
    progress : bool
        Show a tqdm progress bar.
    """
    if not isinstance(system, SystemSpec):
        system = read_ssp(system)
    if parameters:
        system = system.with_parameters(parameters)
    stop_time = system.stop_time if stop_time is None else stop_time
    step = system.step if step is None else step
    if stop_time is None or step is None:
        raise ValueError("stop_time and step must be given (the system has no default experiment)")
    with Master(system, scheme=scheme) as master:
        return master.run(stop_time, step, record=record, progress=progress)
