"""The truncation monitor inside the Stepper and simulate: the update rule on both backends, the
monitor in the saved state, the tolerance, one warning per crossing, and the mode count the
warning predicts holding when the run is repeated with it (docs/truncation.md)."""

import re
import warnings

import numpy as np
import pytest

from backends import needs_kernel
from viscostring.core.excitation import Constant
from viscostring.core.integrate import ConvergenceWarning, Stepper, StepperState, simulate
from viscostring.core.materials import Elastic, ThreeParameter
from viscostring.core.model import StringModel
from viscostring.core.parameters import MAX_MODES
from viscostring.core.truncation import MEMORY_FIELDS, TruncationMonitor, peak_relative_difference

K1, K2 = 20.0, 0.5
#: Backends agree to this (tests/test_kernel.py).
BACKEND_TOL = 1e-13


def fig4(n, strain="local", k3=1000.0):
    return StringModel(n, ThreeParameter(K1, K2, k3), strain=strain, excitation=Constant(0.2))


def caught_warnings(fn):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        out = fn()
    return out, [str(w.message) for w in caught if issubclass(w.category, ConvergenceWarning)]


# -- the update rule ------------------------------------------------------------------------------

@pytest.mark.parametrize("backend", ["numpy", pytest.param("c", marks=needs_kernel)])
def test_a_long_advance_updates_the_monitor_inside(backend):
    """One advance_to(2) against 100 advances of 0.02: the monitor updates every >= 0.1 inside the
    long advance, so its drift (a trapezoid sum of an oscillating rate) is within 3 % of the one
    fed every 0.02; fed only at the end it would be the trapezoid over [0, 2], off by far more."""
    long_, short = Stepper(fig4(16), [0.01], backend=backend), Stepper(fig4(16), [0.01], backend=backend)
    long_.advance_to(2.0)
    for k in range(1, 101):
        short.advance_to(0.02 * k)
    a, b = long_.truncation, short.truncation
    print(f"{backend}: shift {long_.truncation_monitor.memory()[MEMORY_FIELDS.index('shift')]:.4e} (one call) vs "
          f"{short.truncation_monitor.memory()[MEMORY_FIELDS.index('shift')]:.4e}; drift {a.drift:.3e} vs {b.drift:.3e}")
    assert long_.truncation_monitor.tau == 2.0
    assert abs(a.drift / b.drift - 1.0) < 0.03, (a.drift, b.drift)
    ends = Stepper(fig4(16), [0.01], backend=backend, truncation=False)
    only_ends = TruncationMonitor(16)
    only_ends.observe(ends)
    ends.advance_to(2.0)
    c = only_ends.observe(ends)
    print(f"fed at tau = 0 and 2 only: drift {c.drift:.3e} (measured 1.6e-7)")
    assert c.drift < 0.1 * b.drift, (c.drift, b.drift)


@needs_kernel
def test_the_rule_is_the_same_on_both_backends():
    """Uneven advances (long ones included): the monitors' memories and estimates agree to 1e-13."""
    steppers = {b: Stepper(fig4(12), [0.01, 0.002], backend=b) for b in ("numpy", "c")}
    for target in (0.013, 0.5, 0.51, 1.7, 1.75, 3.0):
        for st in steppers.values():
            st.advance_to(target)
        a, b = (steppers[k].truncation_monitor.memory() for k in ("numpy", "c"))
        assert np.allclose(a, b, rtol=BACKEND_TOL, atol=0.0), (target, a, b)
        ea, eb = steppers["numpy"].truncation, steppers["c"].truncation
        assert abs(ea.error / eb.error - 1.0) < BACKEND_TOL and ea.regime == eb.regime, (ea, eb)


# -- the monitor in the state ---------------------------------------------------------------------

@pytest.mark.parametrize("source, target", [("numpy", "numpy"), pytest.param("c", "numpy", marks=needs_kernel),
                                            pytest.param("numpy", "c", marks=needs_kernel)])
def test_restoring_a_state_restores_the_monitor(source, target):
    """A state saved at tau = 1 (as bytes) and restored in a fresh stepper continues with the same
    estimate as the uninterrupted run at tau = 2 (bit for bit on one backend)."""
    st = Stepper(fig4(16), [0.01], backend=source)
    st.advance_to(1.0)
    blob = st.get_state().to_bytes()
    st.advance_to(2.0)
    again = Stepper(fig4(16), [0.02], backend=target)
    again.set_state(StepperState.from_bytes(blob))
    again.advance_to(2.0)
    a, b = st.truncation, again.truncation
    tol = 0.0 if source == target else BACKEND_TOL
    assert abs(a.error - b.error) <= tol * a.error and abs(a.drift - b.drift) <= tol * a.drift, (a, b)


def test_a_state_saved_without_a_monitor_starts_a_fresh_one():
    """Blobs written before the monitor existed have no 'truncation' entry: the restored stepper
    starts its monitor at the restored state (no drift yet)."""
    st = Stepper(fig4(16), [0.01], backend="numpy")
    st.advance_to(1.0)
    state = st.get_state()
    state.truncation = None
    again = Stepper(fig4(16), [0.0], backend="numpy")
    again.set_state(StepperState.from_bytes(state.to_bytes()))
    assert again.truncation.drift == 0.0 and again.truncation_monitor.tau == 1.0


# -- simulate ------------------------------------------------------------------------------------

@pytest.mark.parametrize("bad", [0.0, -1e-3, 1e-14, 1.5, float("nan"), float("inf")])
def test_convergence_tolerance_is_validated(bad):
    with pytest.raises(ValueError, match="convergence_tolerance"):
        simulate(fig4(4), [0.01], tau_eval=[0.0, 0.1], convergence_tolerance=bad)


def test_one_warning_per_crossing():
    """Fig. 4 case, N = 16, tau <= 10: the peak-relative error crosses 1e-3 near tau = 3.8, dips
    and rises into the steepening; one warning per excursion of the record, no more."""
    res, texts = caught_warnings(lambda: simulate(fig4(16), [0.01], tau_eval=np.linspace(0, 10, 501)))
    excursions = res.truncation.excursions()
    print("\n".join(texts))
    assert len(texts) == len(excursions) >= 1 and not res.converged
    assert all(t.startswith("modal series not converged to the tolerance 0.001 from tau = ") for t in texts)
    first = float(re.search(r"from tau = ([\d.]+)", texts[0]).group(1))
    assert 3.0 < first < 4.5, first
    assert "no mode count converges" in texts[-1] and "span-averaged strain" in texts[-1]


def _count(texts):
    found = [int(m.group(1)) for t in texts for m in [re.search(r"n_modes = (\d+) is predicted", t)] if m]
    assert found, texts
    return max(found)


def _measured(model_at, n, f1, tau):
    res = simulate(model_at(n), [f1], tau_eval=tau, warn=False)
    ref = simulate(model_at(min(MAX_MODES, 4 * n)), [f1], tau_eval=tau, warn=False)
    return float(np.max(peak_relative_difference(tau, res.f, ref.f)))


@pytest.mark.parametrize("case, model_at, f1, tau_end, tol", [
    pytest.param("fig4-averaged", lambda n: fig4(n, "averaged"), 0.01, 10.0, 1e-4, marks=pytest.mark.slow),
    ("fig4-local, tau <= 3.5", lambda n: fig4(n), 0.01, 3.5, 1e-3),
    pytest.param("linear string", lambda n: StringModel(n, Elastic(0.0), excitation=Constant(0.5)), 0.05, 10.0,
                 1e-3, marks=pytest.mark.slow),
])
def test_the_predicted_mode_count_meets_the_tolerance_when_followed(case, model_at, f1, tau_end, tol):
    """simulate at N = 12 warns with a mode count; simulate at that count does not warn, and its
    error against 4x its modes, relative to the peak amplitude, is within the tolerance."""
    tau = np.linspace(0.0, tau_end, int(round(tau_end / 0.02)) + 1)
    _, texts = caught_warnings(lambda: simulate(model_at(12), [f1], tau_eval=tau, convergence_tolerance=tol))
    n = _count(texts)
    res, again = caught_warnings(lambda: simulate(model_at(n), [f1], tau_eval=tau, convergence_tolerance=tol))
    measured = _measured(model_at, n, f1, tau)
    print(f"{case}: N = 12 predicts {n} for tol {tol:g}; rerun: {len(again)} warnings, estimate max "
          f"{np.max(res.truncation.peak_error):.3g}, measured against {min(MAX_MODES, 4 * n)} modes {measured:.3g}")
    assert not again, again
    assert measured <= tol, (n, measured)


def test_steepening_is_reported_as_no_mode_count_converging():
    """Fig. 8 (k1 = 20, f1(0) = 0.05, local strain): the warning says no mode count converges and
    offers the span-averaged strain and the horizon before the crossing; at N = 32 the same."""
    for n in (16, 32):
        res, texts = caught_warnings(lambda: simulate(fig4(n), [0.05], tau_eval=np.linspace(0, 2, 101)))
        assert texts and all("no mode count converges" in t for t in texts), texts
        assert res.truncation.modes_needed() is None
        assert "the span-averaged strain" in texts[0] and "a run that ends before tau = " in texts[0], texts[0]
        start = float(re.search(r"from tau = ([\d.]+)", texts[0]).group(1))
        assert start < 0.8, start


def test_no_suggestion_where_it_would_not_help():
    """The span-averaged strain is not offered to a run that already uses it, nor a shorter run
    to one that is above the tolerance from its start."""
    res, texts = caught_warnings(lambda: simulate(StringModel(12, Elastic(0.0), strain="averaged",
                                                              excitation=Constant(0.2, tension=0.03)),
                                                  [0.05], tau_eval=np.linspace(0, 0.2, 11)))
    assert len(texts) == 1 and "no restoring stiffness at a support from tau = 0" in texts[0], texts
    assert "span-averaged" not in texts[0] and "a run that ends before" not in texts[0], texts
    assert "a speed below the critical speed or a higher tension" in texts[0], texts
