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
import operator
from pathlib import Path

import numpy as np
from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Status
from pythonfmu import __version__ as PYTHONFMU_VERSION

from .. import __version__ as PACKAGE_VERSION
from . import state as state_codec
from .rules import TIME_RTOL
from .table import ModelInfo, Scalar, open_bounds
from .xml import model_description


_NAN = float("nan")
_INF = math.inf
#: Distinct output requests (value-reference lists) whose output spans are remembered.
_REQUEST_CACHE = 64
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
        # the per-step input check, done in C when every input is a Real without choices: each
        # value strictly inside its open bounds (table.open_bounds); otherwise, and to find the
        # message when it fails, the scalars' own checks
        self._fast_inputs = bool(self._inputs) and all(
            s.variable.type == "Real" and not s.variable.choices for s in self._inputs)
        if self._fast_inputs:
            refs = [s.value_reference for s in self._inputs]
            bounds = [open_bounds(s.variable) for s in self._inputs]
            self._input_values = operator.itemgetter(*refs) if len(refs) > 1 else (lambda v: (v[refs[0]],))
            self._input_lows = tuple(lo for lo, _ in bounds)
            self._input_highs = tuple(hi for _, hi in bounds)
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
        self._spans_of_request: dict[tuple, tuple] = {}   # getter's value references -> output spans
        self._all_spans = frozenset(range(len(self._output_spans)))
        self._fresh: set[int] = set()  # output spans computed since the outputs became stale
        self._computed = None          # the outputs() mapping of the current state
        self._plan_of, self._plan = None, []   # that mapping per output span: (lo, hi, is_array, value)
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
        """The start value; a Real is always held as a float (the getters return values as held)."""
        if s.variable.type == "Real":
            return _NAN if s.start is None else float(s.start)
        return 0 if s.start is None else s.start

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

    def outputs(self):
        """Current outputs by table name (arrays as sequences). A value may be a zero-argument
        callable: it is evaluated only when the host reads that output. Or, for outputs that
        cost little together, one callable ``write(values)`` that sets every output in the
        value list (by value reference) at once."""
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

    def warn_once(self, key: str, message) -> None:
        """Log a Warning the first time ``key`` is raised (until ``clear_warning(key)``).
        ``message``: the text, or a zero-argument callable that formats it (called only when
        the warning is logged)."""
        if key not in self._warned:
            self._warned.add(key)
            self.log(message() if callable(message) else message, Fmi2Status.warning)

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
            t, h, time = current_time, step_size, self.time
            # the common case in one test: running, a float step > 0 from the current time
            # (within TIME_RTOL * max(|time|, h)), inputs in range; anything else takes _do_step,
            # which finds and reports the problem
            if not (self._failure is None and self.phase == STEP and type(h) is float
                    and 0.0 < h < _INF and type(t) is float and -_INF < t < _INF
                    and abs(t - time) <= TIME_RTOL * (h if h > abs(time) else abs(time))
                    and (self._inputs_checked or self._inputs_in_range())):
                return self._do_step(t, h)
            return self._take_step(t, h)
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
        return self._take_step(t, h)

    def _take_step(self, t, h) -> bool:
        """The checked step: the subclass steps, or rejects with StepRejected."""
        try:
            self.step(t, h)
        except StepRejected as exc:
            return self._rejected(t, exc)
        self.time = t + h
        self._outputs_stale = True
        return True

    def _rejected(self, t, exc: StepRejected) -> bool:
        if exc.persistent:
            self._fail(f"doStep at t = {t!r} s failed: {exc}")
        else:
            self.log(f"doStep at t = {t!r} s rejected: {exc}", Fmi2Status.discard)
        return False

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

    def _inputs_in_range(self) -> bool:
        """True (and remembered until an input is set) when every input is in its range."""
        if self._fast_inputs:
            xs = self._input_values(self.values)
            ok = all(map(operator.gt, xs, self._input_lows)) and all(map(operator.lt, xs, self._input_highs))
        else:
            ok = self._check_inputs() is None
        self._inputs_checked = ok
        return ok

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
            self._computed = None
            if self.phase == STEP and self._failure is None and self._built_with is not None:
                write = self.outputs()
                if callable(write):                 # every output at once
                    write(self.values)
                    self._fresh = self._all_spans
                    return
            self._fresh = set()
        fresh = self._fresh
        if len(fresh) < len(self._output_spans):
            key = tuple(vrs)
            spans = self._spans_of_request.get(key)
            if spans is None:
                if len(self._spans_of_request) >= _REQUEST_CACHE:
                    self._spans_of_request.clear()
                span_of = self._span_of
                spans = self._spans_of_request[key] = tuple({span_of[vr] for vr in key if vr in span_of})
            needed = [i for i in spans if i not in fresh]
            if needed:
                self._refresh_outputs(needed)

    def _refresh_outputs(self, needed) -> None:
        if self._computed is None:
            if self.phase in (INSTANTIATED, INITIALIZATION):
                ok = self._ensure_built()   # initial unknowns from the current parameters
                self._outputs_stale = False
            else:
                ok = self._failure is None and self._built_with is not None
            computed = self.outputs() if ok else {}
            if callable(computed):              # writes every output at once
                computed(self.values)
                self._fresh = self._all_spans
                return
            if computed is not self._plan_of:   # the same mapping each step: plan it once
                self._plan_of = computed
                self._plan = [(lo, hi, is_array, computed.get(base, _NAN))
                              for base, lo, hi, is_array in self._output_spans]
            self._computed = computed
        values, plan = self.values, self._plan
        for index in needed:
            lo, hi, is_array, v = plan[index]
            if callable(v):
                v = v()
            if not is_array:
                values[lo] = float(v)
            elif type(v) is np.ndarray and v.shape == (hi - lo,) and v.dtype == np.float64:
                values[lo:hi] = v.tolist()
            elif np.ndim(v) == 0:
                values[lo:hi] = [float(v)] * (hi - lo)
            else:
                values[lo:hi] = np.asarray(v, float).tolist()
        fresh = self._fresh | set(needed)
        self._fresh = self._all_spans if len(fresh) == len(self._all_spans) else fresh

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
        try:                           # the per-step call: Real variables, outputs fresh (floats)
            if self._outputs_stale or self._fresh is not self._all_spans:
                self._ensure_outputs(vrs)
            if self._real.issuperset(vrs):
                return list(map(self.values.__getitem__, vrs))
        except Exception:
            pass                       # _get reports it
        return self._get(vrs, self._real, "Real", float, _NAN)

    def get_integer(self, vrs):
        return self._get(vrs, self._integer, "Integer", int, 0)

    def get_boolean(self, vrs):
        return self._get(vrs, frozenset(), "Boolean", bool, False)

    def get_string(self, vrs):
        return self._get(vrs, frozenset(), "String", str, "")

    def set_real(self, vrs, values):
        if self._input_refs.issuperset(vrs):       # the per-step call: inputs only
            try:
                store = self.values
                for vr, value in zip(vrs, values):
                    store[vr] = float(value)
                self._inputs_checked = False
                return
            except Exception:
                pass                               # _set reports it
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
