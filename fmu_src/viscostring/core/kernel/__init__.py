"""ctypes binding of the compiled step kernel (vs_kernel.c, vs_truncation.c): loading, coverage rule, and the runner behind ``Stepper(backend="c")``.

The kernel is a plain C99 shared library (no Python headers, no Python ABI tag), built by the
package install when a C compiler is present (setup.py, with the Extension of ``extension``) and
loaded here with ctypes. Without it the package runs on numpy; ``available()`` and
``unavailable_reason()`` say which is the case. The environment variable
``VISCOSTRING_KERNEL_LIBRARY`` names another library file to load (an empty value or a missing
file makes the kernel unavailable). ``load_library(path)`` loads and checks any other copy (the
pythonfmu FMU loads the one in its resources), which ``Stepper(..., library=...)`` then uses.
"""

import ctypes
import math
import os
import sys
from pathlib import Path

import numpy as np

from ..excitation import Constant, Harmonic, Held
from ..material_frame import INITIAL_RECORD_CAPACITY
from ..materials import Elastic, Prony, PronyDifferential, ThreeParameter, ThreeParameterDifferential
from ..model import StringModel, frame_kind
from ..truncation import ESTIMATE_FIELDS, MEMORY_SIZE
from .extension import LIBRARY_STEM, platform_folder  # noqa: F401  (re-exported)

#: Environment variable naming the kernel library to load instead of the one beside this module.
LIBRARY_ENV = "VISCOSTRING_KERNEL_LIBRARY"
#: The C sources (vs_kernel.c/.h, vs_frame.c/.h, vs_truncation.c/.h) beside this module, for builds
#: that link them.
SOURCE_DIR = Path(__file__).resolve().parent

# -- constants of vs_kernel.h (checked against the library: ABI version and struct sizes) ------
ABI_VERSION = 4
MAX_TERMS = 64
MAX_QUADRATURE_INTERVALS = 65536
STATUS = {0: "VS_OK", 1: "VS_ERR_NULL", 2: "VS_ERR_SIZE", 3: "VS_ERR_ARGUMENT", 4: "VS_ERR_UNSUPPORTED",
          5: "VS_ERR_TIME", 6: "VS_ERR_VERSION", 7: "VS_NONFINITE_STATE", 8: "VS_ERR_SPEED",
          9: "VS_ERR_CAPACITY"}
OK, ERR_ARGUMENT, NONFINITE_STATE, ERR_SPEED, ERR_CAPACITY = 0, 3, 7, 8, 9
LAW_ELASTIC, LAW_PRONY_INTEGRAL, LAW_PRONY_DIFFERENTIAL = 0, 1, 2
RULES = {"linear": 0, "lee-rogers": 1}
STRAINS = {"local": 0, "averaged": 1}
METHODS = {"rk4": 0, "etdrk4": 1}
INPUT_CONSTANT, INPUT_HELD, INPUT_HARMONIC = 0, 1, 2
DIAG_ENERGY, DIAG_MEAN_STRESS, DIAG_DISSIPATED, DIAG_COUNT = 0, 1, 2, 3
# vs_truncation.h: the estimate and the monitor's memory are arrays of doubles of these lengths
TRUNC_MEMORY_SIZE = MEMORY_SIZE
TRUNC_ESTIMATE_SIZE = len(ESTIMATE_FIELDS)

#: Laws the kernel implements, by exact type (a subclass may change the physics).
COVERED_MATERIALS = {Elastic: LAW_ELASTIC, Prony: LAW_PRONY_INTEGRAL, ThreeParameter: LAW_PRONY_INTEGRAL,
                     PronyDifferential: LAW_PRONY_DIFFERENTIAL,
                     ThreeParameterDifferential: LAW_PRONY_DIFFERENTIAL}
#: Excitations the kernel evaluates itself, by exact type.
COVERED_EXCITATIONS = (Constant, Harmonic, Held)


class KernelUnavailableError(RuntimeError):
    """The compiled kernel cannot be used (not built, not loadable, or incompatible)."""


class KernelError(RuntimeError):
    """The kernel refused a call that the Python side should have prevented (a binding bug)."""


# -- struct layouts of vs_kernel.h ----------------------------------------------------------------
_dp = ctypes.c_void_p


class _Spec(ctypes.Structure):
    _fields_ = [("abi_version", ctypes.c_int), ("n_modes", ctypes.c_int),
                ("quadrature_intervals", ctypes.c_int), ("strain", ctypes.c_int), ("law", ctypes.c_int),
                ("rule", ctypes.c_int), ("method", ctypes.c_int), ("track_dissipation", ctypes.c_int),
                ("n_terms", ctypes.c_int), ("k1", ctypes.c_double), ("g", _dp), ("lam", _dp),
                ("max_step", ctypes.c_double), ("slope_matrix", _dp), ("projection_matrix", _dp),
                ("weights", _dp),
                # material frame (vs_kernel.h: zero is the spatial frame)
                ("frame", ctypes.c_int), ("inflow_strain", ctypes.c_double), ("record_capacity", ctypes.c_size_t)]


class _Dims(ctypes.Structure):
    _fields_ = [("n_modes", ctypes.c_int), ("n_points", ctypes.c_int), ("n_terms", ctypes.c_int),
                ("state_size", ctypes.c_size_t), ("history_size", ctypes.c_size_t),
                ("work_bytes", ctypes.c_size_t)]


class _State(ctypes.Structure):
    _fields_ = [("tau", ctypes.c_double), ("layer_step", ctypes.c_double), ("step_hint", ctypes.c_double),
                ("y", _dp), ("e_ref", _dp), ("history", _dp), ("y_size", ctypes.c_size_t),
                ("e_ref_size", ctypes.c_size_t), ("history_size", ctypes.c_size_t)]


class _Inputs(ctypes.Structure):
    _fields_ = [("kind", ctypes.c_int), ("c", ctypes.c_double), ("dc", ctypes.c_double),
                ("tension", ctypes.c_double), ("tau_k", ctypes.c_double), ("b0", ctypes.c_double),
                ("b1", ctypes.c_double), ("omega0", ctypes.c_double), ("nu", ctypes.c_double),
                ("omega_f", ctypes.c_double)]


class _Report(ctypes.Structure):
    _fields_ = [("n_steps", ctypes.c_longlong), ("n_done", ctypes.c_size_t), ("tau_fail", ctypes.c_double)]


class _Record(ctypes.Structure):
    _fields_ = [("f", _dp), ("df", _dp), ("diag", _dp * DIAG_COUNT)]


class _Allocator(ctypes.Structure):
    _fields_ = [("allocate", _dp), ("release", _dp), ("context", _dp)]


_STRUCTS = (_Spec, _Dims, _State, _Inputs, _Report, _Record, _Allocator)   # VS_STRUCT_* order


class _TruncBasis(ctypes.Structure):
    _fields_ = [("n_modes", ctypes.c_int), ("pairs", ctypes.c_int), ("m0", ctypes.c_int),
                ("edges", ctypes.c_int * 4), ("h", ctypes.c_double), ("band_x", ctypes.c_double * 3),
                ("band_weight", ctypes.c_double * 3), ("band_mu_top", ctypes.c_double),
                ("sines", ctypes.c_double * 16), ("law", ctypes.c_double * 256)]


#: vs_trunc_struct_size codes: the basis struct, the memory and the estimate (double arrays).
_TRUNC_SIZES = (ctypes.sizeof(_TruncBasis), 8 * TRUNC_MEMORY_SIZE, 8 * TRUNC_ESTIMATE_SIZE)


# -- loading ----------------------------------------------------------------------------------------
def _library_path() -> Path | None:
    override = os.environ.get(LIBRARY_ENV)
    if override is not None:
        return Path(override) if override else None
    for suffix in (".dll",) if sys.platform == "win32" else (".so", ".dylib"):
        path = SOURCE_DIR / (LIBRARY_STEM + suffix)
        if path.is_file():
            return path
    return None


def _declare(lib) -> None:
    c_int, c_size, c_double, c_uint = ctypes.c_int, ctypes.c_size_t, ctypes.c_double, ctypes.c_uint
    signatures = {
        "vs_abi_version": (c_int, []),
        "vs_struct_size": (c_size, [c_int]),
        "vs_status_message": (ctypes.c_char_p, [c_int]),
        "vs_model_size": (c_int, [_dp, _dp]),
        "vs_model_init": (c_int, [_dp, _dp, c_size, _dp]),
        "vs_model_dims": (c_int, [_dp, _dp]),
        "vs_state_init": (c_int, [_dp, _dp, _dp, c_double, _dp]),
        "vs_advance": (c_int, [_dp, _dp, _dp, c_double, _dp, c_size, _dp]),
        "vs_run": (c_int, [_dp, _dp, _dp, _dp, c_size, _dp, _dp, c_size, _dp]),
        "vs_diagnose": (c_int, [_dp, _dp, _dp, c_uint, _dp, c_size, _dp]),
        "vs_frame_record_capacity": (c_int, [_dp, c_double, c_double, _dp]),
        "vs_trunc_struct_size": (c_size, [c_int]),
        "vs_trunc_basis_init": (c_int, [_dp, c_int]),
        "vs_trunc_memory_reset": (c_int, [_dp]),
        "vs_trunc_estimate_state": (c_int, [_dp, _dp, _dp] + [c_double] * 5 + [_dp]),
        "vs_trunc_update": (c_int, [_dp, _dp, c_double, _dp, _dp] + [c_double] * 5 + [_dp]),
        "vs_trunc_extrapolated": (c_double, [_dp, c_int, c_double]),
        "vs_trunc_modes_needed": (c_int, [_dp, c_double, c_double, _dp]),
        "vs_trunc_crossing": (c_int, [_dp, _dp, c_double, _dp]),
        "vs_end_stress": (c_int, [_dp, _dp, _dp, c_size, _dp]),
        "vs_advance_monitored": (c_int, [_dp, _dp, _dp, _dp, _dp, c_double, _dp, c_size, _dp, _dp]),
        "vs_run_monitored": (c_int, [_dp, _dp, _dp, _dp, _dp, _dp, c_size, _dp, _dp, _dp, c_size, _dp]),
    }
    for name, (restype, argtypes) in signatures.items():
        fn = getattr(lib, name)
        fn.restype = restype
        fn.argtypes = argtypes


def _open(path: Path):
    """(library, None) or (None, reason) for the library file at ``path``."""
    try:
        lib = ctypes.CDLL(str(path))
        _declare(lib)
    except (OSError, AttributeError) as exc:
        return None, f"{path} cannot be loaded: {exc}"
    if lib.vs_abi_version() != ABI_VERSION:
        return None, f"{path} has ABI version {lib.vs_abi_version()}, this binding needs {ABI_VERSION}"
    for code, struct in enumerate(_STRUCTS):
        if lib.vs_struct_size(code) != ctypes.sizeof(struct):
            return None, f"{path}: struct {struct.__name__} layout differs from the binding's"
    for code, size in enumerate(_TRUNC_SIZES):
        if lib.vs_trunc_struct_size(code) != size:
            return None, f"{path}: truncation struct {code} has another size than the binding's"
    return lib, None


def _load():
    """(library, None) or (None, reason): the package's own library (or the override)."""
    path = _library_path()
    if path is None:
        if os.environ.get(LIBRARY_ENV) == "":
            return None, f"switched off ({LIBRARY_ENV} is empty)"
        return None, (f"the library {LIBRARY_STEM} was not built next to {SOURCE_DIR} (no C compiler "
                      f"when the package was installed?)")
    return _open(path)


#: Libraries loaded by load_library, by resolved path: (library, None) or (None, reason).
_OPENED: dict[str, tuple] = {}


def load_library(path: str | os.PathLike):
    """Load and check the kernel library at ``path`` (once per process and path).

    Returns the ctypes library for ``Stepper(..., library=...)``; raises KernelUnavailableError
    saying why it cannot be used (missing, not loadable here, another ABI version or layout)."""
    path = Path(path).resolve()
    key = str(path)
    if key not in _OPENED:
        _OPENED[key] = _open(path) if path.is_file() else (None, f"{path} does not exist")
    lib, reason = _OPENED[key]
    if lib is None:
        raise KernelUnavailableError(reason)
    return lib


_LIB, _REASON = _load()


def available() -> bool:
    """True when the compiled kernel is loaded."""
    return _LIB is not None


def unavailable_reason() -> str | None:
    """Why the kernel is not available (None when it is)."""
    return _REASON


def library():
    """The loaded ctypes library; KernelUnavailableError saying why not."""
    if _LIB is None:
        raise KernelUnavailableError(f"the compiled kernel is not available: {_REASON}")
    return _LIB


def status_message(status: int) -> str:
    """The kernel's description of a status code."""
    text = library().vs_status_message(int(status)).decode()
    return f"{STATUS.get(status, status)}: {text}"


# -- coverage ---------------------------------------------------------------------------------------
def coverage_gap(model: StringModel, method: str) -> str | None:
    """Why the kernel does not cover this model and method, or None when it does.

    Covered: the elastic, Prony / three-parameter integral (both recursion rules) and Prony /
    three-parameter differential laws (exact types, at most MAX_TERMS terms), local and
    span-averaged strain, both frames, Constant, Harmonic and Held excitations, methods "rk4" and
    "etdrk4".
    Not covered (numpy only): HereditaryKernel and other laws, Function and other excitations,
    the adaptive method."""
    if method not in METHODS:
        return f"method {method!r} is numpy-only (the kernel has {', '.join(METHODS)})"
    mat = model.material
    if type(mat) not in COVERED_MATERIALS:
        return f"material {type(mat).__name__} ({mat.name!r}) is numpy-only"
    if COVERED_MATERIALS[type(mat)] != LAW_ELASTIC and mat.g.size > MAX_TERMS:
        return f"material has {mat.g.size} Prony terms, the kernel at most {MAX_TERMS}"
    if type(model.excitation) not in COVERED_EXCITATIONS:
        return f"excitation {type(model.excitation).__name__} is numpy-only (the kernel evaluates " \
               f"{', '.join(c.__name__ for c in COVERED_EXCITATIONS)})"
    if model.basis.quadrature_intervals > MAX_QUADRATURE_INTERVALS:
        return f"quadrature_intervals {model.basis.quadrature_intervals} above {MAX_QUADRATURE_INTERVALS}"
    return None


def _address(arr: np.ndarray | None) -> int | None:
    return None if arr is None else arr.ctypes.data


def model_spec(model: StringModel, method: str, max_step: float, keep: list, basis: bool = True) -> _Spec:
    """The vs_model_spec of a covered model; arrays it points to are appended to ``keep``.
    ``basis``: pass numpy's quadrature matrices (False: the kernel computes its own)."""
    mat = model.material
    law = COVERED_MATERIALS[type(mat)]
    spec = _Spec(abi_version=ABI_VERSION, n_modes=model.n_modes,
                 quadrature_intervals=model.basis.quadrature_intervals, strain=STRAINS[model.strain_kind],
                 law=law, rule=RULES[getattr(mat, "scheme", "linear")], method=METHODS[method],
                 track_dissipation=int(model.track_dissipation), k1=float(mat.k1), max_step=float(max_step),
                 frame=frame_kind(model.frame).code, inflow_strain=float(model.inflow_strain),
                 record_capacity=INITIAL_RECORD_CAPACITY)
    if law != LAW_ELASTIC:
        g, lam = (np.ascontiguousarray(a, float) for a in (mat.g, mat.lam))
        keep += [g, lam]
        spec.n_terms, spec.g, spec.lam = g.size, _address(g), _address(lam)
    if basis and model.local:
        arrays = [np.ascontiguousarray(a, float) for a in (model.basis.slope_matrix,
                                                           model.basis.projection_matrix, model.basis.weights)]
        keep += arrays
        spec.slope_matrix, spec.projection_matrix, spec.weights = (_address(a) for a in arrays)
    return spec


def _inputs_filler(excitation, inputs: _Inputs):
    """A function that copies the excitation's current values into the vs_inputs struct."""
    if type(excitation) is Held:
        inputs.kind = INPUT_HELD

        def fill():
            inputs.c, inputs.dc, inputs.tension, inputs.tau_k = (excitation.c, excitation.dc, excitation.tension,
                                                                 excitation.tau_k)
    elif type(excitation) is Harmonic:
        inputs.kind = INPUT_HARMONIC

        def fill():
            inputs.b0, inputs.b1, inputs.omega0, inputs.nu, inputs.omega_f = (
                excitation.b0, excitation.b1, excitation.Omega0, excitation.nu, excitation.Omega_f)
    else:
        inputs.kind = INPUT_CONSTANT

        def fill():
            inputs.c, inputs.tension = excitation.c, excitation.tension
    return fill


class KernelStepper:
    """The compiled backend of one Stepper: the model in kernel memory, a workspace, and a
    vs_state whose arrays are the Stepper's own ``y``, ``e_ref`` and ``history``.

    Every ``advance`` also records the diagnostics the co-simulation outputs need (the span-mean
    stress and the top-mode energy fraction) in the same call, so reading them after a step
    costs no second call; ``diagnose`` returns those while the state is the one they were
    recorded at, and asks the kernel otherwise.

    Parameters
    ----------
    model : StringModel
        A model the kernel covers (``coverage_gap(model, method) is None``).
    method : {"rk4", "etdrk4"}
    max_step : float
        Fixed step bound in tau.
    basis : bool
        Use numpy's quadrature matrices (default; the two backends then share every bit of the
        model data) or the kernel's own.
    lib : ctypes library, optional
        A library from ``load_library`` (default: the package's own, ``library()``).
    """

    #: Diagnostics recorded by every advance (vs_run's record), as DIAG_* codes.
    RECORDED = (DIAG_MEAN_STRESS,)

    def __init__(self, model: StringModel, method: str, max_step: float, basis: bool = True, lib=None):
        lib = library() if lib is None else lib
        gap = coverage_gap(model, method)
        if gap is not None:
            raise ValueError(f"the compiled kernel does not cover this model: {gap}")
        self._lib = lib
        keep: list = []
        spec = model_spec(model, method, max_step, keep, basis)
        size = ctypes.c_size_t()
        self._check(lib.vs_model_size(ctypes.addressof(spec), ctypes.addressof(size)), "vs_model_size")
        self._model_memory = np.empty(size.value // 8 + 1)
        handle = ctypes.c_void_p()
        self._check(lib.vs_model_init(ctypes.addressof(spec), self._model_memory.ctypes.data, size.value,
                                      ctypes.addressof(handle)), "vs_model_init")
        self._model = handle.value
        dims = _Dims()
        self._check(lib.vs_model_dims(self._model, ctypes.addressof(dims)), "vs_model_dims")
        self.dims = dims
        self._work = np.zeros(dims.work_bytes // 8 + 1)
        self._work_address, self._work_bytes = self._work.ctypes.data, dims.work_bytes
        self._state, self._inputs, self._report = _State(), _Inputs(), _Report()
        self._state_address = ctypes.addressof(self._state)
        self._inputs_address = ctypes.addressof(self._inputs)
        self._report_address = ctypes.addressof(self._report)
        self._model_ref, self._excitation, self._method = model, model.excitation, method
        self._fill_inputs = _inputs_filler(model.excitation, self._inputs)
        self._run = lib.vs_run
        self._diagnose = lib.vs_diagnose
        self._bound = (None, None, None)
        self._synced = None             # (tau, layer_step, step_hint) as in the vs_state
        # the one-output record of every advance: its target time and the diagnostics at it
        # (ctypes arrays: their items read and write as Python floats)
        self._target = (ctypes.c_double * 1)()
        self._recorded = (ctypes.c_double * DIAG_COUNT)(*([math.nan] * DIAG_COUNT))
        self._step_record = _Record()
        for code in self.RECORDED:
            self._step_record.diag[code] = ctypes.addressof(self._recorded) + 8 * code
        self._recorded_for = None       # (tau, y, e_ref, history) the recorded values belong to
        self._diag_out = np.full(DIAG_COUNT, np.nan)
        # the per-step call: vs_run without argument conversion (every argument a prebuilt ctypes
        # object of the declared C type; the addresses never change)
        self._advance_call = lib["vs_run"]          # a fresh function object: no argtypes
        self._advance_call.restype = ctypes.c_int
        self._advance_args = (ctypes.c_void_p(self._model), ctypes.byref(self._state),
                              ctypes.byref(self._inputs), self._target, ctypes.c_size_t(1),
                              ctypes.byref(self._step_record), ctypes.c_void_p(self._work_address),
                              ctypes.c_size_t(self._work_bytes), ctypes.byref(self._report))
        self._trunc_basis = _TruncBasis()
        self._check(lib.vs_trunc_basis_init(ctypes.addressof(self._trunc_basis), model.n_modes),
                    "vs_trunc_basis_init")
        self._trunc_basis_address = ctypes.addressof(self._trunc_basis)
        self._run_monitored = lib.vs_run_monitored

    @staticmethod
    def _check(status: int, where: str) -> None:
        if status != OK:
            raise KernelError(f"{where} failed: {status_message(status)}")

    # -- state binding ---------------------------------------------------------------------------
    def _bind(self, st) -> None:
        """Point the vs_state at the stepper's arrays (again after they were replaced)."""
        for name in ("y", "e_ref"):
            arr = getattr(st, name)
            if not (arr.dtype == np.float64 and arr.flags.c_contiguous and arr.flags.writeable):
                setattr(st, name, np.ascontiguousarray(arr, dtype=np.float64).copy())
        if st.history is not None and not (st.history.dtype == np.float64 and st.history.flags.c_contiguous
                                           and st.history.flags.writeable):
            st.history = np.ascontiguousarray(st.history, dtype=np.float64).copy()
        s = self._state
        s.y, s.y_size = st.y.ctypes.data, st.y.size
        s.e_ref, s.e_ref_size = st.e_ref.ctypes.data, st.e_ref.size
        if st.history is None:
            s.history, s.history_size = None, 0
        else:
            s.history, s.history_size = st.history.ctypes.data, st.history.size
        self._bound = (st.y, st.e_ref, st.history)
        self._synced = None

    def _sync_in(self, st) -> None:
        if self._model_ref.excitation is not self._excitation:     # the model got a new excitation
            gap = coverage_gap(self._model_ref, self._method)
            if gap is not None:
                raise ValueError(f"the compiled kernel does not cover this model any more: {gap}")
            self._excitation = self._model_ref.excitation
            self._fill_inputs = _inputs_filler(self._excitation, self._inputs)
        bound = self._bound
        if st.y is not bound[0] or st.e_ref is not bound[1] or st.history is not bound[2]:
            self._bind(st)
        if (st.tau, st._layer, st._h) != self._synced:     # changed since the last call wrote them
            s = self._state
            s.tau, s.layer_step, s.step_hint = st.tau, st._layer, st._h
        held = self._excitation
        if type(held) is Held:          # the co-simulation inputs, every step: copied here directly
            i = self._inputs
            i.c, i.dc, i.tension, i.tau_k = held.c, held.dc, held.tension, held.tau_k
        else:
            self._fill_inputs()

    # -- calls -------------------------------------------------------------------------------------
    def advance(self, st, tau_target: float, memory: np.ndarray | None = None,
                estimate: np.ndarray | None = None) -> tuple[int, float]:
        """Advance the stepper's state to ``tau_target`` (vs_run with that one output time,
        recording RECORDED): (status, tau of the failing step). Updates the stepper's tau,
        layer step and step count.

        With the truncation monitor's ``memory`` (float64, shape (TRUNC_MEMORY_SIZE,), updated in
        place) the call is vs_run_monitored, which updates the monitor by the Stepper's rule and
        writes the estimate of its last update to ``estimate`` (float64, (TRUNC_ESTIMATE_SIZE,))."""
        self._sync_in(st)
        self._target[0] = tau_target
        self._recorded_for = None
        if memory is None:
            status = self._advance_call(*self._advance_args)
        else:
            status = self._run_monitored(self._model, self._state_address, self._inputs_address,
                                         self._trunc_basis_address, memory.ctypes.data,
                                         ctypes.addressof(self._target), 1, ctypes.addressof(self._step_record),
                                         estimate.ctypes.data, self._work_address, self._work_bytes,
                                         self._report_address)
        s = self._state
        st.tau, st._layer = tau, layer = s.tau, s.layer_step
        self._synced = (tau, layer, st._h)
        st.n_steps += self._report.n_steps
        if status == OK:
            self._recorded_for = (tau, st.y, st.e_ref, st.history)
            return OK, math.nan
        return status, self._report.tau_fail

    def run_monitored(self, st, tau_out: np.ndarray, f: np.ndarray, df: np.ndarray,
                      diagnostics: dict[int, np.ndarray], memory: np.ndarray,
                      estimates: np.ndarray) -> tuple[int, int, float]:
        """vs_run_monitored: as :meth:`run`, with the monitor's ``memory`` and one estimate per
        output in the rows of ``estimates`` (float64, shape (K, TRUNC_ESTIMATE_SIZE))."""
        self._sync_in(st)
        self._recorded_for = None
        rec = _Record(f=f.ctypes.data, df=df.ctypes.data)
        for code, arr in diagnostics.items():
            rec.diag[code] = arr.ctypes.data
        status = self._run_monitored(self._model, self._state_address, self._inputs_address,
                                     self._trunc_basis_address, memory.ctypes.data, tau_out.ctypes.data,
                                     tau_out.size, ctypes.addressof(rec), estimates.ctypes.data,
                                     self._work_address, self._work_bytes, self._report_address)
        s = self._state
        st.tau, st._layer = s.tau, s.layer_step
        self._synced = (st.tau, st._layer, st._h)
        st.n_steps += self._report.n_steps
        return status, self._report.n_done, self._report.tau_fail

    def truncation_update(self, memory: np.ndarray, tau: float, f: np.ndarray, df: np.ndarray, c: float,
                          dc: float, tension: float, sigma: tuple[float, float], out: np.ndarray) -> None:
        """vs_trunc_update with this model's basis: ``memory`` updated in place, the estimate
        written to ``out`` (float64, shape (TRUNC_ESTIMATE_SIZE,))."""
        f, df = (np.ascontiguousarray(a, dtype=float) for a in (f, df))
        self._check(self._lib.vs_trunc_update(self._trunc_basis_address, memory.ctypes.data, tau, f.ctypes.data,
                                              df.ctypes.data, c, dc, tension, sigma[0], sigma[1], out.ctypes.data),
                    "vs_trunc_update")

    def end_stress(self, st) -> tuple[float, float]:
        """vs_end_stress at the stepper's current state."""
        self._sync_in(st)
        out = np.zeros(2)
        self._check(self._lib.vs_end_stress(self._model, self._state_address, self._work_address, self._work_bytes,
                                            out.ctypes.data), "vs_end_stress")
        return float(out[0]), float(out[1])

    def run(self, st, tau_out: np.ndarray, f: np.ndarray, df: np.ndarray,
            diagnostics: dict[int, np.ndarray]) -> tuple[int, int, float]:
        """vs_run through the output times ``tau_out`` (contiguous float64), writing rows of ``f``,
        ``df`` (shape (K, N)) and the diagnostics {DIAG_*: array (K,)}: (status, outputs done,
        tau of the failing step)."""
        self._sync_in(st)
        self._recorded_for = None
        rec = _Record(f=f.ctypes.data, df=df.ctypes.data)
        for code, arr in diagnostics.items():
            rec.diag[code] = arr.ctypes.data
        status = self._run(self._model, self._state_address, self._inputs_address, tau_out.ctypes.data,
                           tau_out.size, ctypes.addressof(rec), self._work_address, self._work_bytes,
                           self._report_address)
        s = self._state
        st.tau, st._layer = s.tau, s.layer_step
        self._synced = (st.tau, st._layer, st._h)
        st.n_steps += self._report.n_steps
        return status, self._report.n_done, self._report.tau_fail

    def diagnostic(self, st, code: int) -> float:
        """One diagnostic (a DIAG_* code) at the stepper's current state: the value recorded by
        the last advance while the state is unchanged, otherwise vs_diagnose."""
        if code in self.RECORDED and self._recorded_current(st):
            return self._recorded[code]
        return float(self.diagnose(st, (code,))[code])

    def _recorded_current(self, st) -> bool:
        """True when the last advance recorded at the stepper's present state."""
        mark = self._recorded_for
        return (mark is not None and mark[0] == st.tau and mark[1] is st.y and mark[2] is st.e_ref
                and mark[3] is st.history)

    def diagnose(self, st, which: tuple[int, ...]) -> np.ndarray:
        """Diagnostics (DIAG_* codes) at the stepper's current state, shape (DIAG_COUNT,)."""
        self._sync_in(st)
        out = self._diag_out
        out.fill(np.nan)
        mask = 0
        for code in which:
            mask |= 1 << code
        self._check(self._diagnose(self._model, self._state_address, self._inputs_address, mask,
                                   self._work_address, self._work_bytes, out.ctypes.data), "vs_diagnose")
        return out.copy()

    def initial_state(self, f0: np.ndarray, df0: np.ndarray, tau0: float):
        """The kernel's own initial state (vs_state_init): (y, e_ref, history or None, layer_step)."""
        dims = self.dims
        y, e_ref = np.zeros(dims.state_size), np.zeros(dims.n_points)
        history = np.zeros(dims.history_size) if dims.history_size else None
        s = _State(y=y.ctypes.data, e_ref=e_ref.ctypes.data, y_size=y.size, e_ref_size=e_ref.size,
                   history=None if history is None else history.ctypes.data,
                   history_size=0 if history is None else history.size)
        f0, df0 = (np.ascontiguousarray(a, float) for a in (f0, df0))
        self._check(self._lib.vs_state_init(self._model, f0.ctypes.data, df0.ctypes.data, float(tau0),
                                            ctypes.addressof(s)), "vs_state_init")
        return y, e_ref, history, s.layer_step


class TruncationKernel:
    """The compiled truncation estimate (vs_truncation.c) for one mode count: the C counterpart
    of ``truncation.truncation_estimate`` and ``TruncationMonitor.update`` on flat arrays (used
    by the agreement tests and by anyone who wants the C arithmetic without a model).

    Parameters
    ----------
    n_modes : int
    """

    def __init__(self, n_modes: int):
        self._lib = library()
        self._basis = _TruncBasis()
        status = self._lib.vs_trunc_basis_init(ctypes.addressof(self._basis), int(n_modes))
        if status != OK:
            raise ValueError(f"n_modes must be in [1, 256], got {n_modes!r} ({status_message(status)})")
        self.n_modes = int(n_modes)

    @staticmethod
    def _vector(name, value, n):
        arr = np.ascontiguousarray(value, dtype=float)
        if arr.shape != (n,):
            raise ValueError(f"{name} must have shape ({n},), got {arr.shape}")
        return arr

    def estimate_state(self, f, df, c=0.0, dc=0.0, tension=1.0, sigma=(0.0, 0.0)) -> np.ndarray:
        """vs_trunc_estimate_state: the estimate array (TRUNC_ESTIMATE_SIZE,) of one state."""
        f, df = self._vector("f", f, self.n_modes), self._vector("df", df, self.n_modes)
        out = np.full(TRUNC_ESTIMATE_SIZE, np.nan)
        status = self._lib.vs_trunc_estimate_state(ctypes.addressof(self._basis), f.ctypes.data, df.ctypes.data,
                                                   c, dc, tension, sigma[0], sigma[1], out.ctypes.data)
        if status != OK:
            raise ValueError(f"vs_trunc_estimate_state: {status_message(status)}")
        return out

    def update(self, memory: np.ndarray, tau, f, df, c=0.0, dc=0.0, tension=1.0, sigma=(0.0, 0.0)) -> np.ndarray:
        """vs_trunc_update on ``memory`` (float64 (TRUNC_MEMORY_SIZE,), in place): the estimate array."""
        f, df = self._vector("f", f, self.n_modes), self._vector("df", df, self.n_modes)
        if memory.dtype != np.float64 or memory.shape != (TRUNC_MEMORY_SIZE,) or not memory.flags.c_contiguous:
            raise ValueError(f"memory must be a contiguous float64 array of shape ({TRUNC_MEMORY_SIZE},)")
        out = np.full(TRUNC_ESTIMATE_SIZE, np.nan)
        status = self._lib.vs_trunc_update(ctypes.addressof(self._basis), memory.ctypes.data, tau, f.ctypes.data,
                                           df.ctypes.data, c, dc, tension, sigma[0], sigma[1], out.ctypes.data)
        if status != OK:
            raise ValueError(f"vs_trunc_update: {status_message(status)}")
        return out

    def modes_needed(self, estimate: np.ndarray, tol: float, amplitude: float) -> int | None:
        """vs_trunc_modes_needed (None for none)."""
        est = np.ascontiguousarray(estimate, dtype=float)
        modes = ctypes.c_int()
        status = self._lib.vs_trunc_modes_needed(est.ctypes.data, tol, amplitude, ctypes.addressof(modes))
        if status != OK:
            raise ValueError(f"vs_trunc_modes_needed: {status_message(status)}")
        return modes.value or None

    def crossing(self, memory: np.ndarray, estimate: np.ndarray, tol: float) -> bool:
        """vs_trunc_crossing on ``memory`` (in place)."""
        est = np.ascontiguousarray(estimate, dtype=float)
        crossed = ctypes.c_int()
        status = self._lib.vs_trunc_crossing(memory.ctypes.data, est.ctypes.data, tol, ctypes.addressof(crossed))
        if status != OK:
            raise ValueError(f"vs_trunc_crossing: {status_message(status)}")
        return bool(crossed.value)
