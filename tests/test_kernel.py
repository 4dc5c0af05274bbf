"""The compiled kernel against the numpy Stepper: the same step sequence, the same state arrays,
the same numbers to 1e-13, in both frames of the hereditary law; cross-backend state restore;
non-finite states; the backend switch."""

import ctypes
import math
import os
import subprocess
import sys

import numpy as np
import pytest
from backends import lane, needs_kernel

from viscostring.core import kernel
from viscostring.core.excitation import Constant, Function, Harmonic, Held
from viscostring.core.integrate import (ETD_STIFF_FACTOR, PROGRESS_CHUNKS, NonFiniteStateError, Stepper,
                                        StepperState, default_max_step, default_method, simulate)
from viscostring.core.materials import (REGISTRY, HereditaryKernel, Prony, PronyDifferential, make_material,
                                        three_parameter_relaxation)
from viscostring.core.model import STRAINS, StringModel
from viscostring.core.parameters import NondimensionalParameters

pytestmark = needs_kernel

#: The issue's bound on the relative difference of the two backends. Measured over the step-by-step
#: matrix below: <= 3e-15 for f, f', z, e_ref and the memory, 1.4e-15 for W and s_bar, 2.7e-14 for
#: the top-mode energy fraction at N = 64 (a ratio of tiny energies); the kernel's matrix products
#: sum in another order than numpy's BLAS.
BACKEND_TOL = 1e-13
#: The truncation estimate (a diagnostic of the state, not the state) divides by the stiffness
#: margin T + sigma - c^2 at the supports, a difference of O(1) numbers: where the held inputs of
#: the material-frame matrix bring it close to zero (N = 64, averaged strain: the estimate is
#: infinite, no stiffness, at 8 outputs) the two backends' estimates differ by up to 1.6e-12
#: relative while their states agree to 2e-15; elsewhere they agree to BACKEND_TOL.
ESTIMATE_TOL = 1e-11
ESTIMATE_KEYS = ("absolute_error", "peak_error", "drift_absolute")
#: Fig. 4 material; k3 = 1000 makes the initial layer graded and RK4 stiff-limited on the
#: differential law, so every branch of the step sequence runs.
ND = NondimensionalParameters(k1=20.0, k2=0.5, k3=1000.0)
MODES = (1, 2, 4, 16, 64)
F0, DF0 = [0.01, 0.003], [0.0, 0.02]


def _laws(nd=ND, fast_rate=400.0, memoryless=True):
    """Every registered law with each hereditary rule it has, plus two-term Prony laws (rates 2 and
    ``fast_rate``); ``memoryless=False`` leaves out the elastic law."""
    laws = {}
    for entry in REGISTRY:
        for scheme in ("linear", "lee-rogers"):
            mat = entry.build(nd, scheme)
            if (scheme == "lee-rogers" and not isinstance(mat, Prony)) or (not memoryless and mat.name == "elastic"):
                continue                            # the rule only matters for integral laws
            key = f"{entry.name}/{scheme}" if isinstance(mat, Prony) else entry.name
            laws[key] = (lambda e=entry, s=scheme: e.build(nd, s))
    for scheme in ("linear", "lee-rogers"):
        laws[f"prony/{scheme}"] = (lambda s=scheme: Prony(20.0, [0.3, 0.2], [2.0, fast_rate], scheme=s))
    laws["prony-differential"] = lambda: PronyDifferential(20.0, [0.3, 0.2], [2.0, fast_rate])
    return laws


LAWS = _laws()
#: (law, method): every law with its default method; differential laws also with RK4.
LAW_METHODS = [(law, None) for law in LAWS] + [
    (law, "rk4") for law, make in LAWS.items() if default_method(StringModel(1, make())) == "etdrk4"]


def _excitation(kind):
    return {"constant": lambda: Constant(0.2, tension=1.1),
            "harmonic": lambda: Harmonic(b0=0.2, b1=0.05, Omega0=5.0, nu=0.1, Omega_f=7.0),
            "held": Held}[kind]()


def _held_inputs(k, tau):
    """A co-simulation master's inputs at communication step k (deterministic, changing)."""
    return (0.2 + 0.05 * math.sin(0.7 * k), 0.3 * math.cos(1.3 * k), 1.0 + 0.1 * math.sin(0.4 * k), tau)


class Trajectory:
    """Everything a stepper holds and reports, stacked over the outputs of a run. In the material
    frame the memory is recorded by its parts (the integral-law fields and each column of the
    live inflow record, oldest entry first): the record's length varies, so those rows are joined
    and their lengths kept, which must agree between the backends."""

    def __init__(self):
        self.rows = {}

    def record(self, st):
        n = st.model.n_modes
        parts = {"tau": [st.tau], "n_steps": [st.n_steps], "layer": [st._layer], "f": st.y[:n],
                 "df": st.y[n:2 * n], "z": st.y[2 * n:2 * n + st.model.n_internal], "D": st.y[2 * n + st.model.n_internal:],
                 "e_ref": st.e_ref, "energy": [st.energy()], "mean_stress": [st.mean_stress()],
                 # the estimate's absolute parts and its ratio to the peak-hold amplitude: the ratios
                 # to the current amplitude (error, drift) divide by a near-zero amplitude when f
                 # passes through zero (N = 1: 33x the usual value), which amplifies rounding
                 "absolute_error": [st.truncation.absolute_error], "peak_error": [st.truncation.peak_error],
                 "drift_absolute": [st.truncation.drift * st.truncation.amplitude],
                 "truncation_memory": st.truncation_monitor.memory()}
        frame = st.model.frame_law
        if frame is None:
            parts["history"] = np.zeros(0) if st.history is None else st.history.ravel()
        else:
            lay = frame.layout
            parts["memory_fields"] = st.history[lay.HEADER:lay.ring]
            parts.update({f"record_{k}": v.ravel() for k, v in frame.memory.live_records(st.history).items()})
        for key, value in parts.items():
            self.rows.setdefault(key, []).append(np.array(value, float))

    def arrays(self):
        out = {}
        for key, value in self.rows.items():
            if key.startswith("record_"):
                out[key] = np.concatenate(value)
                out[key + "_length"] = np.array([v.size for v in value])
            else:
                out[key] = np.array(value)
        return out


def relative_gap(a, b):
    """max |a - b| / max |b| over the finite entries of a whole trajectory (0 for equal zeros).
    Non-finite entries (NaN, or an infinite estimate where a support has no stiffness) must be
    the same in both, in the same places."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert a.shape == b.shape, (a.shape, b.shape)
    odd = ~np.isfinite(b)
    assert np.array_equal(~np.isfinite(a), odd) and np.array_equal(a[odd], b[odd], equal_nan=True), \
        "a non-finite value in one backend only, or different ones"
    a, b = a[~odd], b[~odd]
    scale = np.abs(b).max() if b.size else 0.0
    if scale == 0.0:
        return 0.0 if np.array_equal(a, b) else math.inf
    return float(np.abs(a - b).max() / scale)


def compare(runs, label):
    c, ref = runs["c"].arrays(), runs["numpy"].arrays()
    exact = ("tau", "n_steps", "layer") + tuple(k for k in ref if k.endswith("_length"))
    for key in exact:            # the step sequence and the record's length: identical
        assert np.array_equal(c[key], ref[key]), f"{label}: {key} differs: {c[key].ravel()[:5]} vs {ref[key].ravel()[:5]}"
    gaps = {key: relative_gap(c[key], ref[key]) for key in c if key not in exact}
    beyond = {key: gap for key, gap in gaps.items()
              if not gap <= (ESTIMATE_TOL if key in ESTIMATE_KEYS else BACKEND_TOL)}   # NaN is beyond too
    assert not beyond, f"{label}: {beyond} relative, beyond the bounds ({gaps})"
    return gaps


def assert_continues(a, b, saver, loader, label):
    """b (restored from a's saved state under ``loader``) continued like a (run under ``saver``):
    bit for bit on the same backend, to BACKEND_TOL across backends."""
    assert b.tau == a.tau
    if saver == loader:
        assert np.array_equal(b.y, a.y), f"{label}: {saver} -> {loader} not bit-identical"
    else:
        gap = relative_gap(b.y, a.y)
        assert gap <= BACKEND_TOL, f"{label}: {saver} -> {loader} continues {gap:.2e} apart"


def run_both(make_stepper, drive, n_outputs):
    """The same calls on a numpy and a kernel Stepper (``make_stepper(backend)``), recorded after
    each ``drive(stepper, k)`` for k < n_outputs: ({backend: Trajectory}, {backend: Stepper})."""
    steppers = {backend: make_stepper(backend) for backend in ("numpy", "c")}
    assert steppers["c"].backend == "c" and steppers["numpy"].backend == "numpy"
    runs = {backend: Trajectory() for backend in steppers}
    for backend, st in steppers.items():
        runs[backend].record(st)
    for k in range(n_outputs):
        for backend, st in steppers.items():
            drive(st, k)
            runs[backend].record(st)
    return runs, steppers


def paired_run(law, method, strain, n, excitation, track=False, n_outputs=100, substeps=2.5):
    """Both backends through the same calls: ~substeps internal steps per output (n_outputs)."""
    def make(backend):
        model = StringModel(n, LAWS[law](), strain=strain, excitation=_excitation(excitation),
                            track_dissipation=track)
        return Stepper(model, F0[:n], DF0[:n], method=method, backend=backend)

    def drive(st, k):
        if excitation == "held":
            st.model.excitation.set(*_held_inputs(k, st.tau))
        st.advance_to((k + 1) * substeps * st.max_step)
    runs, steppers = run_both(make, drive, n_outputs)
    assert steppers["c"].n_steps >= 2 * n_outputs, steppers["c"].n_steps
    return runs


@pytest.mark.parametrize("excitation", lane(["constant", "harmonic", "held"], fast=("held",)))
@pytest.mark.parametrize("n", lane(MODES, fast=(1, 4)))
@pytest.mark.parametrize("strain", STRAINS)
@pytest.mark.parametrize("law, method", LAW_METHODS)
def test_kernel_equals_numpy_step_by_step(law, method, strain, n, excitation):
    """f, f', z, e_ref, the hereditary memory and the diagnostics after every output (hundreds of
    steps, graded initial layer included) agree to BACKEND_TOL; tau, the step count and the layer
    step are identical."""
    compare(paired_run(law, method, strain, n, excitation), f"{law}/{method}/{strain}/N={n}/{excitation}")


@pytest.mark.parametrize("n", lane((2, 16), fast=(2,)))
@pytest.mark.parametrize("strain", STRAINS)
@pytest.mark.parametrize("law, method", LAW_METHODS)
def test_kernel_equals_numpy_with_the_dissipation_tally(law, method, strain, n):
    """track_dissipation takes the general (non-affine) right-hand side for every law and adds D."""
    gaps = compare(paired_run(law, method, strain, n, "harmonic", track=True), f"{law}/{strain}/N={n}/track")
    assert "D" in gaps


@pytest.mark.parametrize("law, method", LAW_METHODS)
@pytest.mark.parametrize("strain", STRAINS)
def test_simulate_records_the_same_outputs_in_one_kernel_call(law, method, strain):
    tau = np.linspace(0.0, 0.5, 51)
    res = {}
    for backend in ("numpy", "c"):
        model = StringModel(8, LAWS[law](), strain=strain, excitation=_excitation("harmonic"), track_dissipation=True)
        res[backend] = simulate(model, F0, DF0, tau, method=method, energy=True, mean_stress=True, warn=False,
                                backend=backend)
    assert res["c"].backend == "c" and res["numpy"].backend == "numpy"
    assert res["c"].n_steps == res["numpy"].n_steps
    for name in ("f", "df", "truncation_error", "energy", "dissipated", "mean_stress"):
        gap = relative_gap(getattr(res["c"], name), getattr(res["numpy"], name))
        assert gap <= BACKEND_TOL, f"{law}/{strain}: {name} differs by {gap:.2e}"
    for name in ("peak_error", "amplitude", "tail_boundary", "drift_absolute", "regime"):
        gap = relative_gap(res["c"].truncation[name], res["numpy"].truncation[name])
        assert gap <= BACKEND_TOL, f"{law}/{strain}: truncation {name} differs by {gap:.2e}"


def test_kernel_computes_its_own_basis_to_the_same_accuracy():
    """The native FMU builds the quadrature matrices in C (no numpy): same results to BACKEND_TOL."""
    for law, method in LAW_METHODS:
        model = StringModel(16, LAWS[law](), excitation=_excitation("harmonic"))
        ref = Stepper(model, F0, DF0, method=method, backend="numpy")
        st = Stepper(model, F0, DF0, method=method, backend="c")
        st._kernel = kernel.KernelStepper(model, st.method, st.max_step, basis=False)
        for t in np.linspace(0.05, 0.5, 10):
            ref.advance_to(t)
            st.advance_to(t)
        gap = relative_gap(st.y, ref.y)
        assert gap <= BACKEND_TOL, f"{law}: kernel basis gives {gap:.2e}"


def test_custom_quadrature_grid():
    runs = {}
    for backend in ("numpy", "c"):
        model = StringModel(6, LAWS["three-parameter/linear"](), excitation=Constant(0.2), quadrature_intervals=40)
        st = Stepper(model, F0, DF0, backend=backend)
        st.advance_to(0.3)
        runs[backend] = st.y
    assert relative_gap(runs["c"], runs["numpy"]) <= BACKEND_TOL


@pytest.mark.parametrize("n", (1, 4, 64))
@pytest.mark.parametrize("strain", STRAINS)
@pytest.mark.parametrize("law, method", LAW_METHODS)
def test_kernel_initial_state_equals_numpy(law, method, strain, n):
    """vs_state_init (for C callers) gives the numpy Stepper's initial arrays and layer step."""
    model = StringModel(n, LAWS[law](), strain=strain)
    st = Stepper(model, F0[:n], DF0[:n], method=method, backend="c")
    y, e_ref, history, layer = st._kernel.initial_state(st.y[:n], st.y[n:2 * n], 0.0)
    assert np.array_equal(y, st.y) and layer == st._layer, (y, st.y, layer, st._layer)
    assert relative_gap(e_ref, st.e_ref) <= BACKEND_TOL
    assert (history is None) == (st.history is None)
    if history is not None:
        assert np.array_equal(history, st.history.ravel())


# -- the material frame ------------------------------------------------------------------------------
#: The registry's laws with a memory at k3 = 1 (and the two-term Prony laws with a rate 2 term):
#: their relaxation is slow enough that the outflow trace reads the inflow record.
FRAME_ND = NondimensionalParameters(k1=20.0, k2=0.5, k3=1.0)
#: Speed ~0.7, 150 outputs of 3 steps of 4e-3 (tau <= 1.8): the first material leaves the span at
#: tau ~ 1.4, so the last ~25 % of the 450 steps read the record, and prune it.
FRAME_STEP, FRAME_OUTPUTS, FRAME_SUBSTEPS = 4e-3, 150, 3
FRAME_SPEED = 0.7
#: A fifth of F0, DF0: at c = 0.7 the local-strain wave steepens from F0 within these runs (top-mode
#: fraction 0.1-0.2), and the steepening amplifies round-off to 1e-13 by tau = 1.8 in either
#: backend; at this amplitude the runs stay resolved (measured gaps <= 9e-15).
F0_FRAME, DF0_FRAME = [0.002, 0.0006], [0.0, 0.004]


#: Rates 2 and 200 in the two-term laws: 2 lam d = 1.6 at FRAME_STEP keeps RK4 stable on the
#: frame's int z^2 (integrate._check_frame_rk4_step); the elastic law has no frame memory.
FRAME_LAWS = _laws(FRAME_ND, fast_rate=200.0, memoryless=False)
FRAME_LAW_METHODS = [(law, None) for law in FRAME_LAWS] + [
    (law, "rk4") for law, make in FRAME_LAWS.items() if default_method(StringModel(1, make())) == "etdrk4"]
#: The frame laws of the fast lane: one integral and one differential law.
FRAME_FAST_LAWS = (("three-parameter/linear", None), ("three-parameter-differential", None))
#: N = 1, 2, 16 and 64 run in the full suite only (the fast lane keeps N = 4).
FRAME_MODES = (pytest.param(1, marks=pytest.mark.slow), pytest.param(2, marks=pytest.mark.slow), 4, pytest.param(16, marks=pytest.mark.slow),
               pytest.param(64, marks=pytest.mark.slow))


def _frame_excitation(kind):
    return {"constant": lambda: Constant(FRAME_SPEED, tension=1.1),
            "harmonic": lambda: Harmonic(b0=FRAME_SPEED, b1=0.1, Omega0=5.0, nu=0.1, Omega_f=7.0),
            "held": Held}[kind]()


def _frame_held_inputs(k, tau):
    return (FRAME_SPEED + 0.05 * math.sin(0.7 * k), 0.3 * math.cos(1.3 * k), 1.0 + 0.1 * math.sin(0.4 * k), tau)


def frame_stepper(law, method, strain, n, excitation, backend, inflow_strain=0.0):
    model = StringModel(n, FRAME_LAWS[law](), strain=strain, excitation=_frame_excitation(excitation),
                        frame="material", inflow_strain=inflow_strain)
    return Stepper(model, F0_FRAME[:n], DF0_FRAME[:n], method=method, max_step=FRAME_STEP, backend=backend)


def frame_drive(st, k0, k1):
    h = FRAME_SUBSTEPS * FRAME_STEP
    for k in range(k0, k1):
        if isinstance(st.model.excitation, Held):
            st.model.excitation.set(*_frame_held_inputs(k, st.tau))
        st.advance_to((k + 1) * h)


def frame_paired_run(law, method, strain, n, excitation, inflow_strain=0.0):
    runs, steppers = run_both(lambda backend: frame_stepper(law, method, strain, n, excitation, backend, inflow_strain),
                              lambda st, k: frame_drive(st, k, k + 1), FRAME_OUTPUTS)
    st = steppers["numpy"]
    y1 = st.model.frame_law.memory.trace(st.history, *st.model.frame_law.memory.newest(st.history))
    assert np.abs(y1).max() > 0.0, "the run did not reach the inflow record"
    assert st.model.frame_law.layout.header(st.history)[1] > 0, "the record was never pruned"
    return runs


@pytest.mark.parametrize("excitation", lane(["constant", "harmonic", "held"], fast=("held",)))
@pytest.mark.parametrize("n", FRAME_MODES)
@pytest.mark.parametrize("strain", STRAINS)
@pytest.mark.parametrize("law, method", FRAME_LAW_METHODS)
def test_kernel_equals_numpy_in_the_material_frame(law, method, strain, n, excitation):
    """StringModel(frame="material"): f, f', the moment blocks, e_ref, the integral-law fields, every
    column of the live inflow record and the diagnostics after each of 150 outputs (450 steps, the
    record read and pruned in the last ~110) agree to BACKEND_TOL; the step sequence and the
    record's length are identical. Measured <= 9e-15 (the record's dY at N = 64)."""
    compare(frame_paired_run(law, method, strain, n, excitation), f"frame/{law}/{method}/{strain}/N={n}/{excitation}")


@pytest.mark.parametrize("strain", STRAINS)
@pytest.mark.parametrize("law, method", [("three-parameter/linear", None), ("three-parameter-differential", None)])
def test_kernel_equals_numpy_with_an_inflow_strain(law, method, strain):
    compare(frame_paired_run(law, method, strain, 4, "harmonic", inflow_strain=2e-4),
            f"frame/{law}/{strain}/inflow strain")


@pytest.mark.parametrize("strain", lane(STRAINS, fast=("local",)))
@pytest.mark.parametrize("law, method", lane(FRAME_LAW_METHODS, fast=FRAME_FAST_LAWS))
def test_material_frame_state_continues_under_either_backend(law, method, strain):
    """A material-frame state saved (to_bytes) under one backend with the record in use restores
    in the other and continues to BACKEND_TOL (bit for bit in the same backend)."""
    for saver, loader in (("numpy", "c"), ("c", "numpy"), ("c", "c"), ("numpy", "numpy")):
        a = frame_stepper(law, method, strain, 4, "held", saver)
        frame_drive(a, 0, 110)                    # tau = 1.32: past the first outflow of entered material
        blob = a.get_state().to_bytes()
        b = frame_stepper(law, method, strain, 4, "held", loader)
        b.set_state(StepperState.from_bytes(blob))
        assert b.tau == a.tau and np.array_equal(b.y, a.y)
        assert np.array_equal(b.model.history_values(b.history), a.model.history_values(a.history))
        frame_drive(a, 110, 150)
        frame_drive(b, 110, 150)
        assert_continues(a, b, saver, loader, f"{law}/{strain}")
        y1 = a.model.frame_law.memory.trace(a.history, *a.model.frame_law.memory.newest(a.history))
        assert np.abs(y1).max() > 0.0, "the continued run did not read the inflow record"


@pytest.mark.parametrize("n", (1, 4, 64))
@pytest.mark.parametrize("strain", STRAINS)
@pytest.mark.parametrize("law, method", FRAME_LAW_METHODS)
def test_kernel_initial_frame_state_equals_numpy(law, method, strain, n):
    """vs_state_init lays out the frame memory (and the moment blocks) exactly as numpy does; the
    speed of the first record entry is unset until the first step."""
    st = frame_stepper(law, method, strain, n, "constant", "c")
    y, e_ref, history, layer = st._kernel.initial_state(st.y[:n], st.y[n:2 * n], 0.0)
    assert relative_gap(y, st.y) <= BACKEND_TOL and layer == st._layer
    assert relative_gap(e_ref, st.e_ref) <= BACKEND_TOL
    assert history.shape == st.history.shape and relative_gap(history, st.history) <= BACKEND_TOL
    assert st.model.frame_law.memory.live_records(history)["c"][0] == -1.0


def test_kernel_record_capacity_rule():
    """vs_frame_record_capacity: ceil(min(40 / lam_min, 1 / c_min) / min(h, max_step / 2)) + 70;
    0 for the spatial frame; bad arguments refused."""
    lib = kernel.library()
    model = StringModel(4, FRAME_LAWS["three-parameter/linear"](), excitation=Constant(0.5), frame="material")
    keep: list = []
    spec = kernel.model_spec(model, "rk4", 1e-3, keep)
    entries = ctypes.c_size_t()
    for c_min, h, expected in ((0.0, 1e-3, 80070), (0.2, 1e-3, 10070), (0.2, 1e-4, 50070), (50.0, 1e-3, 110)):
        status = lib.vs_frame_record_capacity(ctypes.addressof(spec), c_min, h, ctypes.addressof(entries))
        assert status == kernel.OK and entries.value == expected, (c_min, h, entries.value, expected)
    assert lib.vs_frame_record_capacity(ctypes.addressof(spec), -1.0, 1e-3, ctypes.addressof(entries)) == kernel.ERR_ARGUMENT
    spatial = kernel.model_spec(StringModel(4, FRAME_LAWS["three-parameter/linear"]()), "rk4", 1e-3, keep)
    assert lib.vs_frame_record_capacity(ctypes.addressof(spatial), 0.0, 1e-3, ctypes.addressof(entries)) == kernel.OK
    assert entries.value == 0


def test_full_record_is_an_error_and_the_state_is_kept():
    """A record of 8 entries in the kernel (the binding normally reserves room first): the step that
    needs a 9th live entry is refused with VS_ERR_CAPACITY and changes nothing."""
    st = frame_stepper("three-parameter/linear", None, "local", 4, "constant", "c")
    st.history = st.model.frame_law.memory.relayout(st.history, 8)
    before = (st.tau, st.y.copy(), st.history.copy())
    st._kernel._sync_in(st)
    status, _ = st._kernel.advance(st, 1.0)
    assert status == kernel.ERR_CAPACITY, kernel.status_message(status)
    assert st.n_steps == 7 and np.array_equal(st.model.frame_law.layout.header(st.history), (8, 0, 8))
    assert abs(st.tau - 7 * FRAME_STEP) < 1e-15 and np.isfinite(st.y).all()


# -- state across backends ------------------------------------------------------------------------
@pytest.mark.parametrize("strain", STRAINS)
@pytest.mark.parametrize("law, method", LAW_METHODS)
def test_state_saved_under_one_backend_continues_under_the_other(law, method, strain):
    """A state from to_bytes restores bit for bit in either backend; continuing it gives the same
    result as the saving backend to BACKEND_TOL, and bit for bit in the same backend."""
    def stepper(backend):
        model = StringModel(4, LAWS[law](), strain=strain, excitation=Held())
        return Stepper(model, F0, DF0, method=method, backend=backend)

    def drive(st, k0, k1):
        h = 2.5 * st.max_step
        for k in range(k0, k1):
            st.model.excitation.set(*_held_inputs(k, st.tau))
            st.advance_to((k + 1) * h)

    for saver, loader in (("numpy", "c"), ("c", "numpy"), ("c", "c")):
        a = stepper(saver)
        drive(a, 0, 30)
        blob = a.get_state().to_bytes()
        b = stepper(loader)
        b.set_state(StepperState.from_bytes(blob))
        assert b.tau == a.tau and np.array_equal(b.y, a.y) and np.array_equal(b.e_ref, a.e_ref)
        assert b._layer == a._layer and (b.history is None or np.array_equal(b.history, a.history))
        drive(a, 30, 60)
        drive(b, 30, 60)
        assert_continues(a, b, saver, loader, f"{law}/{strain}")


def test_state_replaced_by_set_state_is_rebound():
    """The kernel writes into the stepper's own arrays; after set_state (new arrays) it must write
    into the new ones, and a restored state replays bit for bit."""
    model = StringModel(4, LAWS["three-parameter/linear"](), excitation=Constant(0.2))
    st = Stepper(model, F0, DF0, backend="c")
    st.advance_to(0.1)
    saved = st.get_state()
    st.advance_to(0.2)
    first = st.y.copy()
    st.set_state(saved)
    assert np.array_equal(st.y, saved.y)
    st.advance_to(0.2)
    assert np.array_equal(st.y, first)
    assert not np.shares_memory(st.y, saved.y), "set_state must copy"


# -- non-finite states ------------------------------------------------------------------------------
def _blowup_model():
    return StringModel(2, LAWS["three-parameter-differential"](), excitation=Constant(0.2))


def test_non_finite_state_is_reported_exactly_as_on_numpy():
    """RK4 at k3 d = 2.9 (beyond its stability limit 2.78) diverges: both backends stop at the same
    step with the same message, keeping a finite state. (The two diverging trajectories are not
    compared: ~4000 unstable steps amplify round-off far beyond BACKEND_TOL; see the next test.)"""
    outcome = {}
    for backend in ("numpy", "c"):
        st = Stepper(_blowup_model(), [0.01], method="rk4", max_step=2.9e-3, backend=backend)
        with np.errstate(all="ignore"), pytest.raises(NonFiniteStateError) as err:
            st.advance_to(50.0)
        assert np.all(np.isfinite(st.y)) and st.tau < 50.0, "the last finite state must be kept"
        outcome[backend] = (str(err.value), st.tau, st.n_steps)
    assert outcome["c"] == outcome["numpy"], outcome
    assert "non-finite at tau=" in outcome["c"][0]


def test_non_finite_step_keeps_the_last_finite_state_and_the_run_can_continue():
    """A co-simulation input that overflows (c^2 = inf) in step 21: the call fails on its first
    internal step, the state stays the one after step 20 (both backends, to BACKEND_TOL), and
    after sane inputs the run continues as on numpy."""
    steppers = {b: Stepper(StringModel(4, LAWS["three-parameter/linear"](), excitation=Held()), F0, DF0, backend=b)
                for b in ("numpy", "c")}
    messages = {}
    for backend, st in steppers.items():
        h = 2.5 * st.max_step
        for k in range(20):
            st.model.excitation.set(*_held_inputs(k, st.tau))
            st.advance_to((k + 1) * h)
        before = (st.tau, st.y.copy(), st.e_ref.copy(), st.history.copy(), st.n_steps)
        st.model.excitation.set(1e200, 0.0, 1.0, st.tau)
        with np.errstate(all="ignore"), pytest.raises(NonFiniteStateError) as err:
            st.advance_to(21 * h)
        messages[backend] = str(err.value)
        assert st.tau == before[0] and st.n_steps == before[4]
        for kept, old in zip((st.y, st.e_ref, st.history), before[1:4]):
            assert np.array_equal(kept, old), "the failed step must leave the state untouched"
        st.model.excitation.set(*_held_inputs(20, st.tau))
        st.advance_to(21 * h)
    assert messages["c"] == messages["numpy"], messages
    assert relative_gap(steppers["c"].y, steppers["numpy"].y) <= BACKEND_TOL


def test_non_finite_state_in_simulate_raises_on_the_kernel():
    for backend in ("numpy", "c"):
        with pytest.raises(NonFiniteStateError, match="non-finite at tau="):
            simulate(_blowup_model(), [0.01], None, np.linspace(0, 50, 11), method="rk4", max_step=2.9e-3,
                     backend=backend, warn=False)


# -- the backend switch -----------------------------------------------------------------------------
def test_every_registered_law_is_covered_by_the_kernel():
    """A law added to the registry must get a C implementation (or this test says which)."""
    for entry in REGISTRY:
        for scheme in ("linear", "lee-rogers"):
            model = StringModel(4, entry.build(ND, scheme), excitation=Held())
            gap = kernel.coverage_gap(model, default_method(model))
            assert gap is None, f"registered law {entry.name!r} is not covered by the kernel: {gap}"


def test_auto_takes_the_kernel_where_it_covers_the_model():
    covered = StringModel(4, LAWS["three-parameter/linear"](), excitation=Constant(0.2))
    assert Stepper(covered, F0).backend == "c"
    assert Stepper(covered, F0, method="adaptive").backend == "numpy"
    hereditary = StringModel(4, HereditaryKernel(20.0, three_parameter_relaxation(0.5, 10.0)))
    assert Stepper(hereditary, F0).backend == "numpy"
    ramp = StringModel(4, LAWS["elastic"](), excitation=Function(lambda t: 0.1 * t, lambda t: 0.1))
    assert Stepper(ramp, F0).backend == "numpy"


@pytest.mark.parametrize("model, method, pattern", [
    (lambda: StringModel(4, HereditaryKernel(20.0, three_parameter_relaxation(0.5, 10.0))), "rk4",
     "material HereditaryKernel"),
    (lambda: StringModel(4, LAWS["elastic"](), excitation=Function(lambda t: 0.1, lambda t: 0.0)), "rk4",
     "excitation Function is numpy-only"),
    (lambda: StringModel(4, LAWS["elastic"]()), "adaptive", "method 'adaptive' is numpy-only"),
])
def test_backend_c_refuses_what_it_does_not_cover(model, method, pattern):
    with pytest.raises(ValueError, match=f"backend='c' does not cover this model: {pattern}"):
        Stepper(model(), F0, method=method, backend="c")


def test_bad_backend_is_named():
    with pytest.raises(ValueError, match="backend must be one of"):
        Stepper(StringModel(2, LAWS["elastic"]()), F0, backend="fortran")


def test_progress_is_reported_in_chunks_with_identical_results():
    model = StringModel(4, LAWS["three-parameter/linear"](), excitation=Constant(0.2))
    tau = np.linspace(0.0, 2.0, 501)
    calls = []
    with_progress = simulate(model, F0, None, tau, progress=lambda k, n: calls.append((k, n)), warn=False)
    plain = simulate(model, F0, None, tau, warn=False)
    assert with_progress.backend == "c"
    assert calls[-1] == (501, 501) and len(calls) <= PROGRESS_CHUNKS + 1
    assert all(b[0] > a[0] for a, b in zip(calls, calls[1:])), calls[:5]
    assert np.array_equal(with_progress.f, plain.f), "chunked kernel runs must equal one call bit for bit"


def test_missing_kernel_falls_back_to_numpy_with_one_notice():
    """The library switched off (as after an install without a C compiler): "auto" runs numpy and
    says so once per process; backend="c" raises and says why."""
    code = """
import numpy as np
from viscostring import Constant, StringModel, make_material, simulate, NondimensionalParameters
from viscostring.core.kernel import KernelUnavailableError
model = StringModel(4, make_material("three-parameter", NondimensionalParameters(20.0)), excitation=Constant(0.2))
for _ in range(2):
    res = simulate(model, [0.01], None, np.linspace(0, 0.1, 3), warn=False)
    print("backend", res.backend)
try:
    simulate(model, [0.01], None, [0.1], backend="c")
except KernelUnavailableError as exc:
    print("error", exc)
"""
    env = dict(os.environ, **{kernel.LIBRARY_ENV: ""})
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.count("backend numpy") == 2, proc.stdout
    assert "error backend='c' needs the compiled kernel, which is not available: switched off" in proc.stdout
    notices = [line for line in proc.stderr.splitlines() if "compiled kernel not available" in line]
    assert len(notices) == 1 and "running on numpy" in notices[0], proc.stderr


# -- the default method and step of each law ------------------------------------------------------
def test_default_method_is_etdrk4_for_differential_laws_only():
    for law, make in LAWS.items():
        model = StringModel(4, make())
        expected = "etdrk4" if isinstance(model.material, PronyDifferential) else "rk4"
        assert default_method(model) == expected, law
        assert Stepper(model, F0, backend="numpy").method == expected


def test_etdrk4_automatic_step_error_matches_the_integral_law():
    """Fig. 4 case, tau <= 10, N = 4 and 8: the differential law by ETDRK4 at its automatic step
    (1 / k3 here) is within 1.2x of the integral law's error at that law's automatic step
    (measured 2.7e-6 vs 9.4e-6 and 2.9e-6 vs 5.3e-6), and takes half the steps of RK4."""
    tau = np.linspace(0.0, 10.0, 501)
    for n in (4, 8):
        def run(kind, method=None, d=None):
            model = StringModel(n, make_material(kind, ND), excitation=Constant(0.2))
            return simulate(model, [0.01], None, tau, method=method, max_step=d, warn=False)
        integral_model = StringModel(n, make_material("three-parameter", ND))
        ref = run("three-parameter-differential", "rk4", default_max_step(integral_model) / 16).f
        scale = np.abs(ref).max()
        etd, integral = run("three-parameter-differential"), run("three-parameter")
        rk4 = run("three-parameter-differential", "rk4")
        e_etd = np.abs(etd.f - ref).max() / scale
        e_int = np.abs(integral.f - ref).max() / scale
        assert e_etd <= 1.2 * e_int, f"N={n}: ETDRK4 error {e_etd:.2e} vs integral law {e_int:.2e}"
        assert etd.n_steps < 0.55 * rk4.n_steps, (etd.n_steps, rk4.n_steps)
        model = StringModel(n, make_material("three-parameter-differential", ND))
        assert default_max_step(model) == pytest.approx(min(default_max_step(integral_model), ETD_STIFF_FACTOR / ND.k3))


def test_inputs_outside_the_validated_ranges_are_refused_by_the_kernel():
    """Held.set validates; an attribute written directly past it reaches the kernel, which
    checks every call's inputs and refuses instead of stepping."""
    st = Stepper(StringModel(4, LAWS["elastic"](), excitation=Held()), F0, backend="c")
    st.model.excitation.tension = -1.0
    with pytest.raises(ValueError, match="the compiled kernel rejected the inputs or state: VS_ERR_ARGUMENT"):
        st.advance_to(0.1)
    assert st.tau == 0.0 and st.n_steps == 0


def test_a_new_excitation_object_on_the_model_is_followed():
    """The kernel reads the model's excitation at every call (numpy does at every stage)."""
    runs = {}
    for backend in ("numpy", "c"):
        model = StringModel(4, LAWS["three-parameter/linear"](), excitation=Constant(0.2))
        st = Stepper(model, F0, backend=backend)
        st.advance_to(0.1)
        model.excitation = Harmonic(b0=0.3, b1=0.1, Omega0=4.0)
        st.advance_to(0.2)
        runs[backend] = st.y.copy()
        model.excitation = Function(lambda t: 0.1, lambda t: 0.0)
        if backend == "c":
            with pytest.raises(ValueError, match="does not cover this model any more: excitation Function"):
                st.advance_to(0.3)
    assert relative_gap(runs["c"], runs["numpy"]) <= BACKEND_TOL


def test_steppers_in_parallel_threads_equal_their_serial_runs():
    """The kernel keeps no global state and ctypes releases the GIL during a call: two steppers
    (different laws and sizes) advanced in two threads at once give their serial results bit for bit."""
    import threading

    def make(law, n):
        return Stepper(StringModel(n, LAWS[law](), excitation=Harmonic(b0=0.2, b1=0.05, Omega0=5.0)), F0, DF0,
                       backend="c")

    cases = [("three-parameter/linear", 16), ("three-parameter-differential", 8)]
    targets = np.linspace(0.05, 2.0, 40)
    serial = []
    for law, n in cases:
        st = make(law, n)
        for t in targets:
            st.advance_to(t)
        serial.append(st.y.copy())
    steppers = [make(law, n) for law, n in cases]

    def drive(st):
        for t in targets:
            st.advance_to(t)
    threads = [threading.Thread(target=drive, args=(st,)) for st in steppers]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    for st, ref in zip(steppers, serial):
        assert np.array_equal(st.y, ref)


@pytest.mark.skipif(sys.platform != "linux", reason="reads the ELF dynamic symbols with nm")
def test_library_exports_only_the_public_api():
    """The library (and so the native FMU that links the same sources) exports exactly the
    functions the public headers (vs_kernel.h, vs_truncation.h) declare VS_API; vs_frame.c's
    functions shared with vs_kernel.c stay hidden (VS_INTERNAL)."""
    import re
    header = "".join((kernel.SOURCE_DIR / name).read_text() for name in ("vs_kernel.h", "vs_truncation.h"))
    declared = set(re.findall(r"^VS_API\s+[\w\s\*]*?\b(vs_\w+)\s*\(", header, flags=re.M))
    path = kernel.library()._name
    out = subprocess.run(["nm", "-D", "--defined-only", path], capture_output=True, text=True, check=True).stdout
    exported = {line.split()[-1] for line in out.splitlines() if line.strip()}
    assert {"vs_run", "vs_frame_record_capacity", "vs_run_monitored"} <= declared, declared
    assert exported == declared, f"exported but not API: {exported - declared}; API not exported: {declared - exported}"
