"""Base class of the table-driven pythonfmu slaves: variable access, checks, statuses, FMU state.

What pythonfmu 0.7 does with the Python side (read in its C++ wrapper, PySlaveInstance.cpp and
fmi2.cpp) and what this class does about it:

* Any Python exception in a callback becomes fmi2Fatal, and the wrapper releases the instance's
  Python objects on the way out (later calls touch freed memory). So no callback here lets an
  exception escape: each catches, logs and degrades (NaN, ignored value, rejected step).
* ``do_step`` can only report fmi2OK (truthy) or fmi2Discard (falsy); Error is not reachable
  without the Fatal path. Failing steps therefore return Discard; the log message carries the
  real severity (Discard for a rejected step, Error for a persistent failure).
* ``exit_initialization_mode`` cannot fail safely either: a bad parameter found there is logged
  and makes every later ``do_step`` fail (and every output NaN).
* Log messages queued with ``self.log`` are flushed after each call, and only when the instance
  was created with loggingOn (or fmi2SetDebugLogging enabled it).
* The stock FMU state keeps references and encodes JSON; here a state is an immutable binary
  snapshot (``state.pack``), so a state restored twice replays identically and serializes as is.

A subclass sets ``info`` (its ModelInfo) and implements ``build``, ``step``, ``outputs``,
``save_solver`` and ``load_solver``; it holds no FMI logic.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Status
from pythonfmu import __version__ as PYTHONFMU_VERSION

from .. import __version__ as PACKAGE_VERSION
from . import state as state_codec
from .rules import TIME_RTOL
from .table import ModelInfo, Scalar
from .xml import model_description


_NAN = float("nan")
#: Phases of the FMI 2.0 co-simulation state machine as seen by the slave.
INSTANTIATED, INITIALIZATION, STEP, TERMINATED = "instantiated", "initialization", "step", "terminated"


class StepRejected(Exception):
    """Raised by ``TableSlave.step``: the step is refused (status Discard) with this message.

    ``persistent=True`` means the instance cannot continue (every later step fails until an
    earlier FMU state is restored); the message is then logged with status Error.
    """

    def __init__(self, message: str, persistent: bool = False):
        super().__init__(message)
        self.persistent = persistent


class TableSlave(Fmi2Slave):
    """pythonfmu slave whose variables, checks and modelDescription come from ``info``."""

    info: ModelInfo = None

    # -- construction ---------------------------------------------------------------------------
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        info = type(self).info
        self.modelName = info.model_name
        self.description = info.description
        self.log_categories = dict(info.log_categories)
        self._failure: str | None = None
        try:
            self.config = self._read_config()
        except Exception as exc:   # unreadable build configuration: run with defaults, refuse steps
            self.config = info.resolve_config()
            self._fail(f"cannot read the build configuration {info.config_file!r} in the "
                       f"resources folder: {exc}")
        self.scalars: list[Scalar] = info.expand(self.config)
        self.values: list = [self._initial_value(s) for s in self.scalars]
        self._index = {s.name: s.value_reference for s in self.scalars}
        self._real = frozenset(s.value_reference for s in self.scalars if s.variable.type == "Real")
        self._integer = frozenset(s.value_reference for s in self.scalars if s.variable.type == "Integer")
        self._inputs = [s for s in self.scalars if s.variable.causality == "input"]
        self._input_refs = frozenset(s.value_reference for s in self._inputs)
        self._param_refs = frozenset(s.value_reference for s in self.scalars
                                     if s.variable.causality == "parameter")
        self._param_order = sorted(self._param_refs)
        # outputs as (base name, first vr, end vr, is array): an array's elements are contiguous
        spans: dict[str, list[int]] = {}
        for s in self.scalars:
            if s.variable.causality == "output":
                spans.setdefault(s.variable.name, []).append(s.value_reference)
        is_array = {v.name: v.is_array for v in info.variables}
        self._output_spans = [(base, refs[0], refs[-1] + 1, is_array[base])
                              for base, refs in spans.items()]
        self._span_of = {vr: i for i, (_, lo, hi, _) in enumerate(self._output_spans)
                         for vr in range(lo, hi)}
        self._fresh: set[int] = set()  # output spans computed since the outputs became stale
        self._computed = None          # the outputs() mapping of the current state
        self.time = 0.0
        self.phase = INSTANTIATED
        self._built_with = None        # parameter values the solver was built from
        self._inputs_checked = False   # inputs unchanged since the last successful check
        self._outputs_stale = True
        self._warned: set[str] = set()

    def _read_config(self) -> dict:
        path = Path(self.resources or ".") / self.info.config_file
        options = json.loads(path.read_text()) if path.is_file() else {}
        return self.info.resolve_config(options)

    @staticmethod
    def _initial_value(s: Scalar):
        if s.start is not None:
            return s.start
        return _NAN if s.variable.type == "Real" else 0

    def to_xml(self, model_options=None):
        """The complete modelDescription from the table (pythonfmu's own lacks units and
        InitialUnknowns)."""
        return model_description(self.info, self.config, guid=str(self.guid),
                                 generation_tool=f"viscostring {PACKAGE_VERSION} "
                                                 f"(PythonFMU {PYTHONFMU_VERSION})")

    # -- hooks for subclasses -------------------------------------------------------------------
    def build(self, start_time: float) -> None:
        """Create the solver from the current parameter values (``self.value(name)``).
        Raise ValueError with a message naming the parameter, its value and range."""
        raise NotImplementedError

    def step(self, current_time: float, step_size: float) -> None:
        """Advance the solver to current_time + step_size (inputs already checked).
        Raise StepRejected to refuse the step."""
        raise NotImplementedError

    def outputs(self) -> dict:
        """Current outputs by table name (arrays as sequences). A value may be a zero-argument
        callable: it is evaluated only when the host reads that output."""
        raise NotImplementedError

    def save_solver(self) -> bytes:
        """Binary snapshot of the solver state (deep copy)."""
        raise NotImplementedError

    def load_solver(self, blob: bytes) -> None:
        """Restore a snapshot from ``save_solver`` into the freshly built solver."""
        raise NotImplementedError

    # -- helpers for subclasses -----------------------------------------------------------------
    def value(self, name: str):
        """Current value of a scalar variable by FMI name."""
        return self.values[self._index[name]]

    def array(self, base: str) -> np.ndarray:
        """Values of the array variable ``base`` (``base[1]..base[n]``) as float64."""
        v = next(v for v in self.info.variables if v.name == base)
        n = self.config[v.size]
        return np.array([self.values[self._index[f"{base}[{i}]"]] for i in range(1, n + 1)], float)

    def parameter_values(self) -> dict:
        """Every parameter by table name: scalars as values, arrays as float64 arrays."""
        return {v.name: self.array(v.name) if v.is_array else self.value(v.name)
                for v in self.info.variables if v.causality == "parameter"}

    def warn_once(self, key: str, message: str) -> None:
        """Log a Warning the first time ``key`` is raised (until ``clear_warning(key)``)."""
        if key not in self._warned:
            self._warned.add(key)
            self.log(message, Fmi2Status.warning)

    def clear_warning(self, key: str) -> None:
        self._warned.discard(key)

    def _fail(self, message: str) -> None:
        """Persistent failure: log with status Error; later steps fail, outputs become NaN."""
        self._failure = message
        self._outputs_stale = True
        self.log(message, Fmi2Status.error)

    def _error(self, message: str) -> None:
        self.log(message, Fmi2Status.error)

    # -- FMI calls ------------------------------------------------------------------------------
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        try:
            if not (isinstance(start_time, (int, float)) and math.isfinite(start_time)):
                self._fail(f"fmi2SetupExperiment: startTime = {start_time!r} s is not allowed "
                           f"(allowed range: finite)")
                return
            self.time = float(start_time)
            self._built_with = None
        except Exception as exc:  # never let an exception reach the wrapper
            self._fail(f"fmi2SetupExperiment: internal error {type(exc).__name__}: {exc}")

    def enter_initialization_mode(self):
        self.phase = INITIALIZATION

    def exit_initialization_mode(self):
        try:
            self._ensure_built()
        except Exception as exc:
            self._fail(f"fmi2ExitInitializationMode: internal error {type(exc).__name__}: {exc}")
        self.phase = STEP

    def terminate(self):
        self.phase = TERMINATED

    def do_step(self, current_time, step_size):
        try:
            return self._do_step(current_time, step_size)
        except Exception as exc:  # an unexpected error leaves the solver state unknown
            self._fail(f"doStep at t = {current_time!r} s: internal error "
                       f"{type(exc).__name__}: {exc}; no further steps are possible")
            return False

    def _do_step(self, t, h) -> bool:
        if self._failure is not None:
            self._error(f"doStep at t = {t!r} s rejected: {self._failure}")
            return False
        if self.phase != STEP:
            self._error(f"doStep at t = {t!r} s rejected: the FMU is in the {self.phase} phase "
                        f"(doStep is allowed after fmi2ExitInitializationMode, before fmi2Terminate)")
            return False
        problem = self._check_step(t, h)
        if problem is None and not self._inputs_checked:
            problem = self._check_inputs()
        if problem is not None:
            self.log(f"doStep at t = {t!r} s rejected: {problem}", Fmi2Status.discard)
            return False
        try:
            self.step(t, h)
        except StepRejected as exc:
            if exc.persistent:
                self._fail(f"doStep at t = {t!r} s failed: {exc}")
            else:
                self.log(f"doStep at t = {t!r} s rejected: {exc}", Fmi2Status.discard)
            return False
        self.time = t + h
        self._outputs_stale = True
        return True

    def _check_step(self, t, h) -> str | None:
        if not (isinstance(h, float) and math.isfinite(h) and h > 0.0):
            return f"communicationStepSize = {h!r} s is not allowed (allowed range: finite, (0, inf))"
        if not (isinstance(t, float) and math.isfinite(t)):
            return f"currentCommunicationPoint = {t!r} s is not finite"
        tol = TIME_RTOL * max(abs(self.time), h)
        if abs(t - self.time) > tol:
            return (f"currentCommunicationPoint = {t!r} s does not match the FMU's current time "
                    f"{self.time!r} s (allowed: within {tol:.3g} s); restore an FMU state to "
                    f"go back in time")
        return None

    def _check_inputs(self) -> str | None:
        for s in self._inputs:
            problem = s.check(self.values[s.value_reference])
            if problem is not None:
                return problem
        self._inputs_checked = True
        return None

    def _ensure_built(self) -> bool:
        """Build the solver if the parameters changed since the last build; False on failure."""
        params = np.array([self.values[vr] for vr in self._param_order], float).tobytes()
        if self._built_with == params:
            return self._failure is None
        self._built_with = params
        self._outputs_stale = True
        self._warned.clear()
        for vr in self._param_order:
            problem = self.scalars[vr].check(self.values[vr])
            if problem is not None:
                self._fail(f"invalid parameter: {problem}")
                return False
        try:
            self.build(self.time)
        except ValueError as exc:
            self._fail(f"invalid parameters: {exc}")
            return False
        if self._failure is not None and self._failure.startswith("invalid parameter"):
            self._failure = None   # corrected parameters clear an earlier parameter failure
        return self._failure is None

    # -- variable access ------------------------------------------------------------------------
    def _ensure_outputs(self, vrs) -> None:
        """Compute the outputs among ``vrs`` that are stale (only those: outputs are lazy)."""
        if self._outputs_stale:
            self._outputs_stale = False
            self._fresh = set()
            self._computed = None
        if len(self._fresh) < len(self._output_spans):
            span_of = self._span_of
            needed = {span_of[vr] for vr in vrs if vr in span_of} - self._fresh
            if needed:
                self._refresh_outputs(needed)

    def _refresh_outputs(self, needed) -> None:
        if self._computed is None:
            if self.phase in (INSTANTIATED, INITIALIZATION):
                ok = self._ensure_built()   # initial unknowns from the current parameters
                self._outputs_stale = False
            else:
                ok = self._failure is None and self._built_with is not None
            self._computed = self.outputs() if ok else {}
        values = self.values
        for index in needed:
            base, lo, hi, is_array = self._output_spans[index]
            v = self._computed.get(base, _NAN)
            if callable(v):
                v = v()
            if not is_array:
                values[lo] = float(v)
            elif np.ndim(v) == 0:
                values[lo:hi] = [float(v)] * (hi - lo)
            else:
                values[lo:hi] = np.asarray(v, float).tolist()
            self._fresh.add(index)

    def _get(self, vrs, allowed: frozenset, kind: str, cast, fallback):
        try:
            self._ensure_outputs(vrs)
            if allowed.issuperset(vrs):
                values = self.values
                return [cast(values[vr]) for vr in vrs]
        except Exception as exc:
            self._error(f"fmi2Get{kind}: internal error {type(exc).__name__}: {exc}")
            return [fallback] * len(vrs)
        out = []
        for vr in vrs:
            if vr in allowed:
                out.append(cast(self.values[vr]))
            else:
                self._error(f"fmi2Get{kind}: valueReference {vr} is not of type {kind} in "
                            f"{self.info.model_name}")
                out.append(fallback)
        return out

    def _set(self, vrs, values, allowed: frozenset, kind: str, cast) -> None:
        try:
            for vr, value in zip(vrs, values):
                if vr not in allowed:
                    self._error(f"fmi2Set{kind}: valueReference {vr} is not of type {kind} in "
                                f"{self.info.model_name}; ignored")
                    continue
                if vr in self._input_refs:
                    self.values[vr] = cast(value)
                    self._inputs_checked = False
                    continue
                s = self.scalars[vr]
                if vr not in self._param_refs:
                    self._error(f"fmi2Set{kind}: {s.name} has causality {s.variable.causality} "
                                f"and cannot be set; value {value!r} ignored")
                elif s.variable.variability == "fixed" and self.phase not in (INSTANTIATED, INITIALIZATION):
                    self._error(f"fmi2Set{kind}: {s.name} is a fixed parameter and can only be set "
                                f"before fmi2ExitInitializationMode; value {value!r} ignored")
                else:
                    self.values[vr] = cast(value)
                    self._outputs_stale = True
        except Exception as exc:
            self._error(f"fmi2Set{kind}: internal error {type(exc).__name__}: {exc}")

    def get_real(self, vrs):
        return self._get(vrs, self._real, "Real", float, _NAN)

    def get_integer(self, vrs):
        return self._get(vrs, self._integer, "Integer", int, 0)

    def get_boolean(self, vrs):
        return self._get(vrs, frozenset(), "Boolean", bool, False)

    def get_string(self, vrs):
        return self._get(vrs, frozenset(), "String", str, "")

    def set_real(self, vrs, values):
        self._set(vrs, values, self._real, "Real", float)

    def set_integer(self, vrs, values):
        self._set(vrs, values, self._integer, "Integer", int)

    def set_boolean(self, vrs, values):
        self._set(vrs, values, frozenset(), "Boolean", bool)

    def set_string(self, vrs, values):
        self._set(vrs, values, frozenset(), "String", str)

    # -- FMU state --------------------------------------------------------------------------------
    def _layout(self) -> str:
        return f"{self.info.model_name}:{len(self.scalars)}:" + ",".join(s.name for s in self.scalars)

    def _get_fmu_state(self):
        try:
            built = self._built_with is not None and self._failure is None
            return state_codec.pack({
                "layout": self._layout(),
                "values": np.array(self.values, float),
                "time": self.time,
                "phase": self.phase,
                "failure": "" if self._failure is None else self._failure,
                "warned": "\n".join(sorted(self._warned)),
                "solver": self.save_solver() if built else b"",
            })
        except Exception as exc:
            self._error(f"fmi2GetFMUstate: internal error {type(exc).__name__}: {exc}; "
                        f"the returned state cannot be restored")
            return b""

    def _set_fmu_state(self, state):
        try:
            entries = state_codec.unpack(state)
            if entries.get("layout") != self._layout():
                raise state_codec.StateFormatError(
                    "the state belongs to a different model or build (variables differ)")
            values = entries["values"]
            self.values = [float(x) if vr in self._real else int(x) for vr, x in enumerate(values.tolist())]
            self.time = float(entries["time"][0])
            self.phase = entries["phase"]
            self._failure = entries["failure"] or None
            self._warned = set(filter(None, entries["warned"].split("\n")))
            self._inputs_checked = False
            self._outputs_stale = True
            if entries["solver"]:
                warned = set(self._warned)
                if self._ensure_built():
                    self.load_solver(entries["solver"])
                self._warned = warned
        except Exception as exc:
            self._fail(f"fmi2SetFMUstate: cannot restore the state ({type(exc).__name__}: {exc})")

    @staticmethod
    def _fmu_state_to_bytes(state) -> bytes:
        return bytes(state) if isinstance(state, (bytes, bytearray)) else b""

    @staticmethod
    def _fmu_state_from_bytes(state) -> bytes:
        return bytes(state) if isinstance(state, (bytes, bytearray)) else b""
