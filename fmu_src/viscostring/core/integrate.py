"""Time integration of the Galerkin model: fixed-step classical RK4 (the paper's method) with the
hereditary update evaluated consistently at every stage, ETDRK4 for differential laws, and an
error-controlled adaptive option; on numpy or on the compiled kernel (``backend``).

Inside a step from tau_R the hereditary memory is frozen at tau_R; each stage evaluates the
material's one-step update from tau_R to the stage time with the stage strain (docs/model.md section 4);
after the step the memory is committed with the final strain. Steps land exactly on requested
times, so a co-simulation master can ask for any communication point. The memory goes through the
model (``init_history``, ``stage_memory``, ``commit``, ...), which serves both frames of the
hereditary law (``StringModel(frame=...)``, docs/material_frame.md).

The numpy code here is the readable specification; ``core/kernel/vs_kernel.c`` does the same
fixed-step work in C on the same state arrays (tests hold the two to 1e-13).
"""

from __future__ import annotations

import ast
import io
import logging
import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from . import kernel
from . import truncation as _truncation
from .kernel import KernelUnavailableError
from .material_frame import RK4_REAL_STABILITY, check_speed, record_reserve
from .model import StringModel
from .parameters import check_finite, check_positive
from .truncation import (ESTIMATE_SIZE, NOISE_FLOOR, TruncationEstimate, TruncationMonitor, estimate_from_array,
                         estimate_to_array)

METHODS = ("rk4", "adaptive", "etdrk4")
#: ``backend`` values of Stepper and simulate.
BACKENDS = ("auto", "numpy", "c")
_KERNEL_OK = kernel.OK

#: ETDRK4 coefficients phi(z), z = d L (real, <= 0): Taylor series (Horner, fixed terms) for
#: |z| <= _ETD_SERIES_RADIUS, closed forms beyond. 30 terms truncate below 1e-24 at |z| = 2; the
#: rounding error is about one unit of d * eps on either side of the switch (checked against exact
#: rational series in tests/test_integrate.py). The contour mean of Kassam & Trefethen (a circle of
#: radius 1 around z) lost up to 5e-14 near z = -1, where the circle passes close to the origin,
#: and lam d = 1 is the automatic ETDRK4 step.
_ETD_SERIES_RADIUS = 2.0
_ETD_SERIES_TERMS = 30


def _etd_series_tables():
    """Taylor coefficients of f1/d, f2/d, f3/d: (j+1)^2, (j+1), (1-j) over (j+3)!, j = 0.. ; the
    factorial by repeated products so that the compiled kernel reproduces every bit."""
    tables = np.empty((3, _ETD_SERIES_TERMS))
    fact = 6.0
    for j in range(_ETD_SERIES_TERMS):
        if j > 0:
            fact *= j + 3
        tables[:, j] = ((j + 1) * (j + 1) / fact, (j + 1) / fact, (1 - j) / fact)
    return tables


_ETD_SERIES = _etd_series_tables()


def etd_weights(z: np.ndarray):
    """ETDRK4 (Cox & Matthews 2002) weights over d for the linear rates z = d L, elementwise:
    Q = (e^(z/2) - 1)/z, f1 = (-4 - z + e^z (4 - 3z + z^2))/z^3, f2 = (2 + z + e^z (z - 2))/z^3,
    f3 = (-4 - 3z - z^2 + e^z (4 - z))/z^3 (limits 1/2, 1/6, 1/6, 1/6 at z = 0, where ETDRK4 is
    classical RK4). Returns (Q, f1, f2, f3), each shaped like z."""
    z = np.asarray(z, float)
    near = np.abs(z) <= _ETD_SERIES_RADIUS
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        q = np.where(z == 0.0, 0.5, np.expm1(0.5 * z) / z)
        e, z3 = np.exp(z), z * z * z
        closed = ((-4.0 - z + e * (4.0 - 3.0 * z + z * z)) / z3, (2.0 + z + e * (-2.0 + z)) / z3,
                  (-4.0 - 3.0 * z - z * z + e * (4.0 - z)) / z3)
    out = [q]
    for table, far in zip(_ETD_SERIES, closed):
        series = np.zeros_like(z)
        for coefficient in table[::-1]:
            series = series * z + coefficient
        out.append(np.where(near, series, far))
    return tuple(out)

#: Accuracy target of the automatic step: fraction of a period of the fastest linear mode.
STEPS_PER_RADIAN = 10.0
#: Differential laws: the automatic step keeps lam_max * d below this (RK4 is stable to 2.78).
STIFF_STEP_FACTOR = 0.5
#: Margin on the linear top frequency N pi for nonlinear stiffening at moderate amplitude.
STIFFENING_MARGIN = 1.5
#: Largest automatic step in tau.
MAX_AUTO_STEP = 0.02
#: ETDRK4 (the default for differential laws) keeps lam_max * d below this. Its error is set by
#: lam d (stiff order reduction; x11-13 per doubling of lam d near 1, whatever N), so the limit is
#: an accuracy limit, not a stability one. Measured (benchmarks/bench_default_step.py, Fig. 4
#: case, tau <= 10, max error of f relative to max |f|): at lam d = 1 the error is 2.7e-6 to
#: 3.1e-6 for k3 = 1000 and 2.7e-7 to 3.3e-7 for k3 = 1e4 (N = 4, 8, 16), against 2.6e-6 to
#: 9.4e-6 and 9.6e-7 to 1.6e-6 for the integral law at its automatic step; at lam d = 2 it is
#: 3e-5. RK4 needs lam d <= STIFF_STEP_FACTOR = 0.5 for stability.
ETD_STIFF_FACTOR = 1.0
#: Initial layer: the strain jumps at tau0 while the hereditary memory starts empty, so the stress
#: relaxes like exp(-lam tau) during the first 1/lam. Fixed-step runs grade their first steps
#: geometrically from LAYER_FIRST_STEP / lam_max, doubling up to max_step. Measured (Fig. 4 case,
#: N = 4, tau <= 10): the error of the integral law at d = 0.04 falls from 7.0e-6 to 7.5e-7.
LAYER_FIRST_STEP = 0.05
#: Grading is used only when lam_max * max_step exceeds this (otherwise the layer is resolved).
LAYER_THRESHOLD = 0.5
#: Relative slack when deciding how many fixed steps fit into an interval.
_STEP_SLACK = 1e-9

#: Default tolerance of the estimated truncation error (relative to the peak amplitude, step h of
#: ``core.truncation``) above which ``simulate`` warns.
CONVERGENCE_TOLERANCE = 1e-3
#: The Stepper updates its truncation monitor after a step that ends at least this long (in tau)
#: after the last update (the monitor integrates the drift by the trapezoid rule, its rate
#: oscillates at twice the vibration frequency: 0.1 resolves periods down to ~1), and at the end
#: of every advance_to. vs_truncation.h: VS_TRUNC_UPDATE_INTERVAL.
TRUNCATION_INTERVAL = 0.1

#: Where the peak-relative error and the regime sit in a flat estimate (truncation.ESTIMATE_FIELDS).
_PEAK_ERROR, _REGIME = _truncation.ESTIMATE_FIELDS.index("peak_error"), _truncation.ESTIMATE_FIELDS.index("regime")
_NOT_CONVERGING = float(_truncation.REGIMES.index("not converging"))

#: Adaptive controller: safety factor and bounds of the step-size change per step.
_SAFETY, _MIN_FACTOR, _MAX_FACTOR = 0.9, 0.2, 5.0


class NonFiniteStateError(FloatingPointError):
    """The state became NaN or infinite; no numbers are returned for it."""


class ConvergenceWarning(UserWarning):
    """The estimated truncation error in N exceeds the tolerance (docs/truncation.md)."""


def check_tolerance(name: str, value) -> float:
    """A convergence tolerance: finite, in (NOISE_FLOOR, 1]; ValueError naming ``name`` otherwise."""
    value = check_finite(name, value)
    if not (NOISE_FLOOR < value <= 1.0):
        raise ValueError(f"{name} must be in ({NOISE_FLOOR:g}, 1] (a relative error), got {value!r}")
    return value


def _is_differential(model: StringModel) -> bool:
    """True for laws with internal relaxation variables z' = lam (e - z) (ETDRK4 applies)."""
    return bool(model.material.n_internal) and getattr(model.material, "lam", None) is not None


def default_method(model: StringModel) -> str:
    """The documented default method of a model's law: "etdrk4" for differential laws (their
    stiff relaxation -lam z is integrated exactly, so no k3 step limit), "rk4" for all others."""
    return "etdrk4" if _is_differential(model) else "rk4"


def default_max_step(model: StringModel, method: str | None = None) -> float:
    """Automatic fixed step in tau for ``method`` (default: ``default_method(model)``).

    All methods resolve the fastest mode (N pi, with a margin for nonlinear stiffening) with
    STEPS_PER_RADIAN steps per radian. On a differential law RK4 (and the adaptive method's
    largest step) also keeps the stiff relaxation rate inside RK4's stability region with a
    margin (d <= STIFF_STEP_FACTOR / lam_max = 0.5 / lam_max); ETDRK4 is stable at any step and
    keeps d <= ETD_STIFF_FACTOR / lam_max = 1 / lam_max for accuracy (its error then matches the
    integral law's at that law's automatic step)."""
    if method is None:
        method = default_method(model)
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    omega = STIFFENING_MARGIN * model.n_modes * math.pi
    d = min(MAX_AUTO_STEP, 1.0 / (STEPS_PER_RADIAN * omega))
    if _is_differential(model):
        factor = ETD_STIFF_FACTOR if method == "etdrk4" else STIFF_STEP_FACTOR
        d = min(d, factor / float(np.max(model.material.lam)))
    return d


def _check_frame_rk4_step(model: StringModel, method: str, max_step: float) -> None:
    """RK4 on the material frame's differential law: its int z^2 relaxes at 2 lam, so a step beyond
    RK4's stability there would let that diagnostic (W) grow without bound while the motion looks
    right; refuse it (the automatic step keeps lam d <= STIFF_STEP_FACTOR)."""
    frame = model.frame_law
    if method != "rk4" or frame is None or frame.memory.integral:
        return
    limit = RK4_REAL_STABILITY / (2.0 * float(np.max(model.material.lam)))
    if max_step > limit:
        raise ValueError(f"max_step={max_step!r} is beyond RK4's stability for the material frame's int z^2 "
                         f"(it relaxes at 2 lam_max = {2.0 * float(np.max(model.material.lam)):g}): allowed range "
                         f"(0, {limit:.6g}]; or use method='etdrk4' (the default for this law)")


_LOG = logging.getLogger("viscostring")
_notice_given = False


def _notice_kernel_missing() -> None:
    """One line on the log (stderr by default), once per process."""
    global _notice_given
    if not _notice_given:
        _notice_given = True
        _LOG.warning("viscostring: compiled kernel not available (%s); running on numpy",
                     kernel.unavailable_reason())


def resolve_backend(backend: str, model: StringModel, method: str, library=None) -> str:
    """The backend that runs ``model`` with ``method``: "numpy" or "c".

    "numpy" is always numpy. "c" is the compiled kernel, or an error: KernelUnavailableError
    when the kernel is not built or cannot load (with the reason), ValueError when it does not
    cover the model (see ``viscostring.core.kernel.coverage_gap``). "auto" takes the kernel when
    it is available and covers the model and method, numpy otherwise; a missing kernel is
    reported once per process by a one-line log notice. ``library``: a library from
    ``kernel.load_library`` that replaces the package's own (it is available by construction)."""
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if backend == "numpy":
        return "numpy"
    gap = kernel.coverage_gap(model, method)
    available = library is not None or kernel.available()
    if backend == "c":
        if not available:
            raise KernelUnavailableError(f"backend='c' needs the compiled kernel, which is not available: "
                                         f"{kernel.unavailable_reason()}")
        if gap is not None:
            raise ValueError(f"backend='c' does not cover this model: {gap}; use backend='numpy' or 'auto'")
        return "c"
    if gap is not None:
        return "numpy"
    if not available:
        _notice_kernel_missing()
        return "numpy"
    return "c"


@dataclass
class StepperState:
    """A deep copy of everything a Stepper needs to continue (FMU get/set/serialize state)."""

    tau: float
    y: np.ndarray
    e_ref: np.ndarray
    history: object
    excitation: tuple | None
    signature: dict = field(default_factory=dict)
    step_hint: float = 0.0
    layer_step: float = 0.0
    #: The truncation monitor's memory (core.truncation.MEMORY_FIELDS), None when not monitored.
    truncation: np.ndarray | None = None

    def copy(self) -> "StepperState":
        hist = self.history
        if hist is not None:
            hist = hist.copy()
        return StepperState(self.tau, self.y.copy(), self.e_ref.copy(), hist, self.excitation,
                            dict(self.signature), self.step_hint, self.layer_step,
                            None if self.truncation is None else self.truncation.copy())

    def to_bytes(self) -> bytes:
        """Binary encoding (numpy .npz): restores in another process with from_bytes."""
        arrays = {"tau": np.array(self.tau), "y": self.y, "e_ref": self.e_ref,
                  "step_hint": np.array(self.step_hint), "layer_step": np.array(self.layer_step),
                  "signature": np.array(repr(sorted(self.signature.items())))}
        if self.excitation is not None:
            arrays["excitation"] = np.asarray(self.excitation, float)
        if self.truncation is not None:
            arrays["truncation"] = np.asarray(self.truncation, float)
        hist = self.history
        if isinstance(hist, np.ndarray):
            arrays["history"] = hist
        elif hist is not None:  # full kernel history
            arrays["kernel_times"] = hist.times[:hist.count]
            arrays["kernel_strains"] = hist.strains[:hist.count]
        buf = io.BytesIO()
        np.savez(buf, **arrays)
        return buf.getvalue()

    @classmethod
    def from_bytes(cls, blob: bytes) -> "StepperState":
        """Inverse of to_bytes (blobs written before the truncation monitor existed restore with
        ``truncation = None``: the stepper then starts a fresh monitor at the restored state)."""
        from .materials import _KernelHistory
        with np.load(io.BytesIO(bytes(blob)), allow_pickle=False) as data:
            hist = None
            if "history" in data:
                hist = data["history"].copy()
            elif "kernel_times" in data:
                times, strains = data["kernel_times"], data["kernel_strains"]
                hist = _KernelHistory(strains[0], capacity=max(1024, 2 * times.size))
                hist.times[:times.size] = times
                hist.strains[:times.size] = strains
                hist.count = times.size
            exc = tuple(float(v) for v in data["excitation"]) if "excitation" in data else None
            sig = dict(ast.literal_eval(str(data["signature"])))
            trunc = data["truncation"].copy() if "truncation" in data else None
            return cls(float(data["tau"]), data["y"].copy(), data["e_ref"].copy(), hist, exc, sig,
                       float(data["step_hint"]), float(data["layer_step"]), trunc)


def _as_modal(name: str, value, n: int) -> np.ndarray:
    arr = np.zeros(n)
    if value is None:
        return arr
    v = np.atleast_1d(np.asarray(value, dtype=float))
    if v.ndim != 1 or v.size > n:
        raise ValueError(f"{name} must be a 1-d array of at most n_modes={n} values, got shape {v.shape}")
    if not np.all(np.isfinite(v)):
        raise ValueError(f"{name} must be finite, got {v.tolist()!r}")
    arr[:v.size] = v
    return arr


class Stepper:
    """Advance one Galerkin model in time.

    Parameters
    ----------
    model : StringModel
        The semi-discrete equations.
    f0, df0 : array_like, shape (<= N,)
        Initial modal amplitudes f_n(tau0) and rates df_n/dtau (missing entries are zero).
    tau0 : float
        Initial nondimensional time.
    max_step : float, optional
        Fixed step bound (methods "rk4", "etdrk4") or largest step (method "adaptive") in tau;
        default ``default_max_step(model, method)``.
    method : {"rk4", "adaptive", "etdrk4"}, optional
        Default ``default_method(model)``: "etdrk4" for differential laws, "rk4" otherwise.
        Fixed-step classical Runge-Kutta; step-doubling RK4 with error control; or the fixed-step
        exponential Runge-Kutta ETDRK4 (Cox & Matthews 2002), which treats the stiff relaxation
        -lam z of internal-variable (differential / Prony) laws exactly and reduces to classical
        RK4 for the other components: stable at any lam * d (no k3 step limit), fourth order
        while lam * d is moderate (measured x16 per halving at k3 = 10), with the usual stiff
        order reduction when lam * d >> 1 (x1.9-x7 per halving at k3 = 1000, d = 0.04-0.0025;
        there the integral law with the linear rule is the faster route to a given error).
    rtol, atol : float
        Tolerances of the adaptive method (per component of [f, f', z]).
    backend : {"auto", "numpy", "c"}
        Who steps: the numpy code in this module, the compiled kernel, or ("auto", the default)
        the kernel when it is available and covers the model and method (see
        ``resolve_backend``), numpy otherwise. Both use the same state arrays (``y``, ``e_ref``,
        ``history``) and the same step sequence; they agree to round-off.
    truncation : bool
        Keep a :class:`~viscostring.core.truncation.TruncationMonitor` of the truncation error in N
        (default): updated at tau0, after every step that ends at least TRUNCATION_INTERVAL after
        its last update (but the last step of a call) and at the end of every advance_to, on
        both backends by the same rule; its memory is part of the state (get_state/set_state).
        ``truncation`` (the property) is the estimate of the last update.
    library : ctypes library, optional
        The kernel library to use instead of the package's own (``kernel.load_library(path)``;
        the pythonfmu FMU passes the one it carries).
    """

    def __init__(self, model: StringModel, f0, df0=None, tau0: float = 0.0, max_step: float | None = None,
                 method: str | None = None, rtol: float = 1e-8, atol: float = 1e-11, backend: str = "auto",
                 truncation: bool = True, library=None):
        if not isinstance(model, StringModel):
            raise ValueError(f"model must be a StringModel, got {model!r}")
        if method is None:
            method = default_method(model)
        if method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {method!r}")
        if method == "etdrk4" and not (model.material.n_internal and hasattr(model.material, "lam")):
            raise ValueError(f"method 'etdrk4' needs a material with internal relaxation variables "
                             f"(a differential law), got {model.material.name!r}")
        self.model = model
        self.method = method
        n = model.n_modes
        f0 = _as_modal("f0", f0, n)
        df0 = _as_modal("df0", df0, n)
        self.max_step = default_max_step(model, method) if max_step is None else check_positive("max_step", max_step)
        _check_frame_rk4_step(model, method, self.max_step)
        self.rtol = check_positive("rtol", rtol)
        self.atol = check_positive("atol", atol)
        self.tau = check_finite("tau0", tau0)
        self.y = model.initial_state(f0, df0)
        self.e_ref, _ = model.strain(f0)
        self.history = model.init_history(self.e_ref, self.tau)
        self.n_steps = 0
        self.n_rejected = 0
        self._etd_cache = {}
        self._h = self.max_step   # adaptive step proposal
        self._layer = self._initial_layer_step()
        self.backend = resolve_backend(backend, model, method, library)
        self._kernel = (kernel.KernelStepper(model, method, self.max_step, lib=library)
                        if self.backend == "c" else None)
        self._monitor = TruncationMonitor(n) if truncation else None
        self._estimate_row = np.full(ESTIMATE_SIZE, np.nan)   # the kernel's last estimate
        self._estimate: TruncationEstimate | None = None
        self._target = self.tau
        if self._monitor is not None:
            self._observe()

    # -- state access --------------------------------------------------------------------------
    @property
    def f(self) -> np.ndarray:
        """Modal amplitudes f_n (copy), shape (N,)."""
        return self.y[:self.model.n_modes].copy()

    @property
    def df(self) -> np.ndarray:
        """Modal rates df_n/dtau (copy), shape (N,)."""
        n = self.model.n_modes
        return self.y[n:2 * n].copy()

    def mean_stress(self) -> float:
        """Span-averaged perturbed stress s_bar (nondimensional sigma A / T0)."""
        if self._kernel is not None:
            return self._kernel.diagnostic(self, kernel.DIAG_MEAN_STRESS)
        return self.model.mean_stress(self.y, self.history)

    @property
    def truncation(self) -> TruncationEstimate | None:
        """The truncation-error estimate of the last monitor update (docs/truncation.md); None
        for a stepper built with ``truncation=False``."""
        if self._monitor is None:
            return None
        if self._estimate is None:
            if np.isnan(self._estimate_row[0]) or self._monitor.memory_view()[1] != self.tau:
                self._observe()      # the kernel's update fills the row, numpy's the estimate
            if self._estimate is None:
                self._estimate = estimate_from_array(self._estimate_row)
        return self._estimate

    def truncation_summary(self) -> tuple[float, bool]:
        """(peak_error, whether the regime is "not converging") of the last monitor update: what a
        per-step check needs, without building the estimate on the kernel backend."""
        row = self._estimate_row
        if (self._estimate is None and self._kernel is not None and row[0] == row[0]
                and self._monitor.memory_view()[1] == self.tau):
            return float(row[_PEAK_ERROR]), row[_REGIME] == _NOT_CONVERGING
        est = self.truncation
        return est.peak_error, est.regime == "not converging"

    @property
    def truncation_monitor(self) -> TruncationMonitor | None:
        """The monitor itself (its memory, the crossing rule)."""
        return self._monitor

    def _observe(self) -> None:
        """One monitor update at the current state (at the same time as the last update it leaves
        the memory as it is)."""
        if self._kernel is not None:
            c, dc, tension = self.model.excitation.at(self.tau)
            sigma = self._kernel.end_stress(self)
            n = self.model.n_modes
            self._kernel.truncation_update(self._monitor.memory_view(), self.tau, self.y[:n], self.y[n:2 * n],
                                           c, dc, tension, sigma, self._estimate_row)
            self._estimate = None
        else:
            self._estimate = self._monitor.observe(self)

    def energy(self) -> float:
        """W (H for the elastic law) at the current time."""
        if self._kernel is not None:
            return self._kernel.diagnostic(self, kernel.DIAG_ENERGY)
        return self.model.energy(self.tau, self.y, self.history)

    def get_state(self) -> StepperState:
        """Deep copy of the full state."""
        exc = self.model.excitation
        exc_state = tuple(exc.get_state()) if hasattr(exc, "get_state") else None
        hist = self.model.copy_history(self.history, compact=True)
        return StepperState(self.tau, self.y.copy(), self.e_ref.copy(), hist, exc_state,
                            self.model.signature(), self._h, self._layer,
                            None if self._monitor is None else self._monitor.memory())

    def set_state(self, state: StepperState) -> None:
        """Restore a state from get_state or StepperState.from_bytes (deep-copied again)."""
        sig = self.model.signature()
        if state.signature and state.signature != sig:
            raise ValueError(f"state does not belong to this model: state {state.signature}, model {sig}")
        if state.y.shape != self.y.shape:
            raise ValueError(f"state vector has shape {state.y.shape}, model needs {self.y.shape}")
        self.model.check_history(state.history, float(state.tau))
        self.tau = float(state.tau)
        self.y = state.y.copy()
        self.e_ref = state.e_ref.copy()
        self.history = self.model.copy_history(state.history)
        self._h = state.step_hint or self.max_step
        self._layer = float(state.layer_step)
        exc = self.model.excitation
        if state.excitation is not None and hasattr(exc, "set_state"):
            exc.set_state(state.excitation)
        self._target = self.tau
        if self._monitor is not None:
            self._estimate, self._estimate_row[:] = None, np.nan
            if state.truncation is None:          # a state saved without a monitor: start one here
                self._monitor.reset()
            else:
                self._monitor.set_memory(state.truncation)

    # -- stepping ------------------------------------------------------------------------------
    def advance_to(self, tau_target: float) -> None:
        """Integrate to exactly ``tau_target`` (>= current tau).

        Raises
        ------
        NonFiniteStateError
            If the state becomes NaN or infinite; the stepper keeps the last finite state.
        """
        if not (type(tau_target) is float and math.isfinite(tau_target)):   # fast path: per-step calls
            tau_target = check_finite("tau_target", tau_target)
        span = tau_target - self.tau
        if span < 0.0:
            raise ValueError(f"tau_target must be >= the current time {self.tau!r}, got {tau_target!r}")
        if span == 0.0:
            return
        self._target = tau_target
        if self._kernel is not None:
            self._reserve_record(span, 1)
            if self._monitor is None:
                status, tau_fail = self._kernel.advance(self, tau_target)
            else:
                status, tau_fail = self._kernel.advance(self, tau_target, self._monitor.memory_view(),
                                                        self._estimate_row)
                self._estimate = None
            if status != _KERNEL_OK:
                self._kernel_failure(status, tau_fail)
            return
        if self.method == "adaptive":
            self._advance_adaptive(tau_target)
        else:
            self._advance_fixed(tau_target, span)
        self.tau = tau_target
        if self._monitor is not None and (not self._monitor.started or self._monitor.memory_view()[1] != self.tau):
            self._observe()

    def _reserve_record(self, span: float, n_targets: int) -> None:
        """Material frame on the kernel: room in the inflow record for every entry a call over
        ``span`` with ``n_targets`` target times can add (numpy grows the record itself)."""
        frame = self.model.frame_law
        if frame is not None:
            extra = record_reserve(frame.memory.lam_min, self.max_step, span, n_targets)
            self.history = frame.memory.reserve(self.history, extra)

    def _kernel_failure(self, status: int, tau_fail: float):
        """Raise what the numpy path raises for the kernel's status."""
        if status == kernel.NONFINITE_STATE:
            raise NonFiniteStateError(f"state became non-finite at tau={tau_fail:.6g} "
                                      f"(last finite state kept at tau={self.tau:.6g})")
        if status == kernel.ERR_SPEED:
            check_speed(self.model.excitation.at(tau_fail)[0], tau_fail)
            raise ValueError(f"the material frame needs a transport speed c >= 0 (allowed range [0, 1)) "
                             f"and a step shorter than the transit time 1 / c; the kernel stopped at "
                             f"tau={tau_fail!r}")
        if status == kernel.ERR_ARGUMENT:
            raise ValueError(f"the compiled kernel rejected the inputs or state: {kernel.status_message(status)}")
        raise kernel.KernelError(f"the compiled kernel failed: {kernel.status_message(status)}")

    def _initial_layer_step(self) -> float:
        """First graded step, or 0 when the initial layer needs no grading."""
        lam = getattr(self.model.material, "lam", None)
        if self.method == "adaptive" or lam is None:
            return 0.0
        lam_max = float(np.max(lam))
        if lam_max * self.max_step <= LAYER_THRESHOLD:
            return 0.0
        return LAYER_FIRST_STEP / lam_max

    def _advance_fixed(self, tau_target: float, span: float) -> None:
        step = self._etdrk4 if self.method == "etdrk4" else self._rk4
        while self._layer and span > 0.0:       # graded steps through the initial layer
            d = min(self._layer, span)
            if d >= span * (1.0 - _STEP_SLACK):
                d = span
            y_new, e_new = step(self.tau, self.y, self.history, self.e_ref, d)
            self._accept(self.tau, tau_target if d == span else self.tau + d, y_new, e_new, d)
            span = tau_target - self.tau
            self._layer = 0.0 if 2.0 * self._layer >= self.max_step else 2.0 * self._layer
        if span <= 0.0:
            return
        n = max(1, math.ceil(span / self.max_step * (1.0 - _STEP_SLACK)))
        d = span / n
        tau0 = self.tau
        for k in range(n):
            tau = tau0 + k * d
            y_new, e_new = step(tau, self.y, self.history, self.e_ref, d)
            self._accept(tau, tau + d, y_new, e_new, d)

    def _accept(self, tau_start, tau_new, y_new, e_new, d):
        """Take the step [tau_start, tau_start + d] that gave ``y_new``: commit the memory."""
        if not np.isfinite(y_new).all():
            raise NonFiniteStateError(f"state became non-finite at tau={tau_new:.6g} "
                                      f"(last finite state kept at tau={self.tau:.6g})")
        self.history = self.model.commit(self.history, tau_start, self.e_ref, e_new, y_new, d)
        self.y = y_new
        self.e_ref = e_new
        self.tau = tau_new
        self.n_steps += 1
        if (self._monitor is not None and tau_new - self._monitor.memory_view()[1] >= TRUNCATION_INTERVAL
                and self._target - tau_new > 0.5 * d):
            self._observe()

    def _rk4(self, tau, y, history, e_ref, d):
        model = self.model
        rhs = model.rhs
        h2 = 0.5 * d
        m0 = model.stage_memory(history, e_ref, 0.0, tau)
        m_half = model.stage_memory(history, e_ref, h2, tau)
        k1 = rhs(tau, y, m0)
        k2 = rhs(tau + h2, y + h2 * k1, m_half)
        k3 = rhs(tau + h2, y + h2 * k2, m_half)
        k4 = rhs(tau + d, y + d * k3, model.stage_memory(history, e_ref, d, tau))
        y_new = y + (d / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
        e_new, _ = self.model.strain(y_new[:self.model.n_modes])
        return y_new, e_new

    def _etd_coefficients(self, d):
        """ETDRK4 coefficients (E, E2, Q, f1, f2, f3) for the diagonal linear part L of the state."""
        coeffs = self._etd_cache.get(d)
        if coeffs is None:
            L = self.model.linear_rates()
            Q, f1, f2, f3 = (d * w for w in etd_weights(d * L))
            if len(self._etd_cache) > 8:
                self._etd_cache.clear()
            coeffs = self._etd_cache[d] = (L, np.exp(d * L), np.exp(0.5 * d * L), Q, f1, f2, f3)
        return coeffs

    def _etdrk4(self, tau, y, history, e_ref, d):
        L, E, E2, Q, f1, f2, f3 = self._etd_coefficients(d)
        model = self.model
        rhs = model.rhs
        h2 = 0.5 * d
        Nu = rhs(tau, y, model.stage_memory(history, e_ref, 0.0, tau)) - L * y
        a = E2 * y + Q * Nu
        m_half = model.stage_memory(history, e_ref, h2, tau)
        Na = rhs(tau + h2, a, m_half) - L * a
        b = E2 * y + Q * Na
        Nb = rhs(tau + h2, b, m_half) - L * b
        c = E2 * a + Q * (2.0 * Nb - Nu)
        Nc = rhs(tau + d, c, model.stage_memory(history, e_ref, d, tau)) - L * c
        y_new = E * y + f1 * Nu + 2.0 * f2 * (Na + Nb) + f3 * Nc
        e_new, _ = self.model.strain(y_new[:self.model.n_modes])
        return y_new, e_new

    def _advance_adaptive(self, tau_target: float) -> None:
        model = self.model
        order = model.material.order
        n_err = 2 * self.model.n_modes + self.model.n_internal   # dissipation tally excluded
        while self.tau < tau_target:
            remaining = tau_target - self.tau
            d = min(self._h, self.max_step, remaining)
            last = d >= remaining * (1.0 - _STEP_SLACK)
            if last:
                d = remaining
            # one full step against two half steps (the latter is kept)
            y_big, _ = self._rk4(self.tau, self.y, self.history, self.e_ref, d)
            y_half, e_half = self._rk4(self.tau, self.y, self.history, self.e_ref, 0.5 * d)
            hist_half = model.commit(model.copy_history(self.history), self.tau, self.e_ref, e_half, y_half,
                                     0.5 * d)
            y_two, e_two = self._rk4(self.tau + 0.5 * d, y_half, hist_half, e_half, 0.5 * d)
            scale = self.atol + self.rtol * np.maximum(np.abs(self.y[:n_err]), np.abs(y_two[:n_err]))
            err = float(np.sqrt(np.mean(((y_two[:n_err] - y_big[:n_err]) / scale) ** 2)))
            values = model.memory_values(self.history)
            if values is not None and values.size:
                err = max(err, self._history_error(y_big, y_two, hist_half, e_half, e_two, d))
            if not math.isfinite(err):
                raise NonFiniteStateError(f"state became non-finite near tau={self.tau:.6g}")
            factor = _MAX_FACTOR if err == 0.0 else min(_MAX_FACTOR, max(_MIN_FACTOR, _SAFETY * err ** (-1.0 / (order + 1))))
            if err <= 1.0:
                tau_new = tau_target if last else self.tau + d
                self.history = hist_half
                self.e_ref = e_half
                self._accept(self.tau + 0.5 * d, tau_new, y_two, e_two, 0.5 * d)
                if not last or factor < 1.0:
                    self._h = d * factor
            else:
                self.n_rejected += 1
                self._h = d * factor
                if self._h < 1e-14 * max(1.0, abs(self.tau)):
                    raise NonFiniteStateError(f"adaptive step underflow at tau={self.tau:.6g}")


    def _history_error(self, y_big, y_two, hist_half, e_half, e_two, d):
        """Scaled difference of the hereditary memory after one step and after two half steps.

        The memory is a state of its own: its local error enters f only one step later, so an
        estimate from f alone misses it (measured: global error 20x the tolerance without this).
        In the material frame the memory is the integral law's moments (``memory_values``)."""
        model = self.model
        e_big, _ = model.strain(y_big[:model.n_modes])
        h_big = model.commit(model.copy_history(self.history), self.tau, self.e_ref, e_big, y_big, d)
        h_two = model.commit(model.copy_history(hist_half), self.tau + 0.5 * d, e_half, e_two, y_two, 0.5 * d)
        v_big, v_two = model.memory_values(h_big), model.memory_values(h_two)
        size = max(float(np.abs(e_two).max()), float(np.abs(v_two).max()))
        scale = self.atol + self.rtol * size
        return float(np.sqrt(np.mean(((v_two - v_big) / scale) ** 2)))


@dataclass
class SimulationResult:
    """Output of ``simulate``.

    Attributes
    ----------
    tau : ndarray, shape (K,)
    f, df : ndarray, shape (K, N)
        Modal amplitudes and rates at tau.
    truncation_error : ndarray, shape (K,)
        Estimated truncation error in N, max_x |w_N - w| / max_x |w_N| at each output
        (docs/truncation.md; nan when the run was not monitored).
    energy : ndarray, shape (K,) or None
        W (H for elastic) at each output if requested.
    dissipated : ndarray, shape (K,) or None
        Accumulated dissipation if the model tracks it.
    converged : bool
        False when the estimated error, relative to the peak amplitude, exceeded the
        convergence tolerance at an output.
    n_steps : int
        Accepted steps.
    mean_stress : ndarray, shape (K,) or None
        Span-averaged perturbed stress s_bar (sigma A / T0) at each output if requested.
    backend : str
        "numpy" or "c": who stepped.
    truncation : TruncationRecord or None
        Every part of the estimate at each output (peak-relative error, tails, drift, decay
        rate, regime), the tolerance, the crossings and the predicted mode count.
    """

    tau: np.ndarray
    f: np.ndarray
    df: np.ndarray
    truncation_error: np.ndarray
    energy: np.ndarray | None
    dissipated: np.ndarray | None
    converged: bool
    n_steps: int
    mean_stress: np.ndarray | None = None
    backend: str = "numpy"
    truncation: _truncation.TruncationRecord | None = None


#: simulate on the kernel with a progress callback runs in about this many chunks of outputs
#: (one kernel call each, the callback after each).
PROGRESS_CHUNKS = 100


def simulate(model: StringModel, f0, df0=None, tau_eval=None, *, tau0: float = 0.0,
             max_step: float | None = None, method: str | None = None, rtol: float = 1e-8,
             atol: float = 1e-11, energy: bool = False, warn: bool = True,
             progress=None, backend: str = "auto", mean_stress: bool = False,
             convergence_tolerance: float = CONVERGENCE_TOLERANCE) -> SimulationResult:
    """Integrate ``model`` from ``tau0`` and record the state at ``tau_eval``.

    Parameters
    ----------
    model : StringModel
    f0, df0 : array_like
        Initial modal amplitudes and rates.
    tau_eval : array_like, shape (K,)
        Increasing output times >= tau0.
    max_step, method, rtol, atol
        See Stepper (``method`` defaults to ``default_method(model)``).
    energy : bool
        Also record W (H) at each output.
    warn : bool
        Emit a ConvergenceWarning per crossing of ``convergence_tolerance`` by the estimated
        truncation error (relative to the peak amplitude, docs/truncation.md): it states the
        error, when, and the mode count predicted to meet the tolerance, or why no mode count
        does and what helps.
    progress : callable, optional
        Called as progress(k, K) after output k (numpy: after each output; kernel: after each
        of about PROGRESS_CHUNKS chunks of outputs).
    backend : {"auto", "numpy", "c"}
        See Stepper. The kernel runs all outputs, the monitor and the recorded diagnostics in one
        call (one per chunk with a progress callback).
    mean_stress : bool
        Also record the span-averaged perturbed stress s_bar.
    convergence_tolerance : float
        Tolerance of the estimated truncation error, in (1e-13, 1] (default CONVERGENCE_TOLERANCE).
    """
    tol = check_tolerance("convergence_tolerance", convergence_tolerance)
    if tau_eval is None:
        raise ValueError("tau_eval must be given (increasing output times)")
    tau_eval = np.atleast_1d(np.asarray(tau_eval, float))
    if tau_eval.ndim != 1 or tau_eval.size == 0 or not np.all(np.isfinite(tau_eval)):
        raise ValueError("tau_eval must be a non-empty 1-d array of finite times")
    if np.any(np.diff(tau_eval) < 0) or tau_eval[0] < tau0:
        raise ValueError(f"tau_eval must increase and start at or after tau0={tau0!r}")
    st = Stepper(model, f0, df0, tau0=tau0, max_step=max_step, method=method, rtol=rtol, atol=atol,
                 backend=backend)
    K, N = tau_eval.size, model.n_modes
    f = np.empty((K, N))
    df = np.empty((K, N))
    rows = np.empty((K, ESTIMATE_SIZE))
    en = np.empty(K) if energy else None
    dis = np.empty(K) if model.track_dissipation else None
    stress = np.empty(K) if mean_stress else None
    if st.backend == "c":
        _run_kernel(st, tau_eval, f, df, rows, en, dis, stress, progress)
    else:
        for k, tk in enumerate(tau_eval):
            st.advance_to(tk)
            f[k] = st.y[:N]
            df[k] = st.y[N:2 * N]
            rows[k] = estimate_to_array(st.truncation)
            if energy:
                en[k] = st.energy()
            if dis is not None:
                dis[k] = model.dissipated(st.y)
            if stress is not None:
                stress[k] = st.mean_stress()
            if progress is not None:
                progress(k + 1, K)
    record = _truncation.TruncationRecord(tau_eval, rows, tol)
    if warn:
        for text in record.messages(local_strain=model.local):
            warnings.warn(text, ConvergenceWarning, stacklevel=2)
    return SimulationResult(tau_eval, f, df, record.error.copy(), en, dis, record.converged, st.n_steps, stress,
                            st.backend, record)


def _run_kernel(st: Stepper, tau_eval, f, df, rows, en, dis, stress, progress) -> None:
    """simulate's output loop on the compiled kernel: one vs_run_monitored per chunk of outputs."""
    K = tau_eval.size
    chunk = K if progress is None else max(1, -(-K // PROGRESS_CHUNKS))
    tau_eval = np.ascontiguousarray(tau_eval)
    outputs = {kernel.DIAG_ENERGY: en, kernel.DIAG_DISSIPATED: dis, kernel.DIAG_MEAN_STRESS: stress}
    memory = st.truncation_monitor.memory_view()
    for start in range(0, K, chunk):
        stop = min(K, start + chunk)
        st._reserve_record(float(tau_eval[stop - 1]) - st.tau, stop - start)
        diag = {code: arr[start:stop] for code, arr in outputs.items() if arr is not None}
        status, done, tau_fail = st._kernel.run_monitored(st, tau_eval[start:stop], f[start:stop], df[start:stop],
                                                          diag, memory, rows[start:stop])
        if status != kernel.OK:
            st._kernel_failure(status, tau_fail)
        if progress is not None:
            progress(stop, K)
    st._estimate_row[:] = rows[-1]
    st._estimate = None
