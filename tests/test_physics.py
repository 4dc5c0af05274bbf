"""Physics of the Galerkin model against analytic results and invariants (docs/model.md section 7)."""

import math
import warnings

import numpy as np
import pytest
from scipy.special import ellipk

from viscostring.core.excitation import Constant
from viscostring.core.integrate import ConvergenceWarning, NonFiniteStateError, Stepper, simulate
from viscostring.core.materials import (Elastic, HereditaryKernel, Prony, PronyDifferential, ThreeParameter,
                                   ThreeParameterDifferential, three_parameter_relaxation)
from viscostring.core.model import StringModel, linear_frequencies, linear_system_matrix
from viscostring.core.parameters import NondimensionalParameters

FIG4 = NondimensionalParameters(k1=20.0, k2=0.5, k3=1000.0)


# -- 7.1 linear frequencies -------------------------------------------------------------------
@pytest.mark.parametrize("c", [0.0, 0.3, 0.6])
def test_linear_frequencies_converge_from_above_to_n_pi_one_minus_c2(c):
    exact = np.pi * np.arange(1, 4) * (1.0 - c * c)
    previous = None
    for N in (4, 8, 16, 32, 64):
        w = linear_frequencies(N, c)[:3]
        err = w - exact
        assert np.all(err >= -1e-10), f"N={N}: Galerkin frequencies below the exact ones: {err}"
        if previous is not None:
            assert np.all(err <= previous + 1e-12), f"N={N}: not monotone from above: {err} vs {previous}"
        previous = err
    rel = previous / exact
    tol = 1e-12 if c == 0.0 else 1e-5   # measured at N=64, c=0.3: 1.8e-7, 1.4e-6, 5.0e-6
    assert np.all(rel < tol), f"N=64 relative frequency error {rel}"


def test_one_mode_frequency_is_the_known_wrong_value_pi_sqrt_one_minus_c2():
    c = 0.4
    w = linear_frequencies(1, c)[0]
    assert w == pytest.approx(np.pi * math.sqrt(1 - c * c), rel=1e-14)
    assert abs(w - np.pi * (1 - c * c)) > 0.1, "one mode must differ from the exact n pi (1 - c^2)"


def test_stepper_reproduces_a_linear_galerkin_eigenmode(backend):
    """k1 = 0 at c = 0.3, N = 12: start on the real part of eigenvector 1; RK4 must follow
    Re(v exp(i w tau)) (error O(d^4), measured 1e-10 relative at d = 2e-3 over one period)."""
    N, c = 12, 0.3
    A = linear_system_matrix(N, c)
    lam, vec = np.linalg.eig(A)
    k = np.argmin(np.where(lam.imag > 0, lam.imag, np.inf))
    w, v = lam[k].imag, vec[:, k] / np.max(np.abs(vec[:N, k]))
    model = StringModel(N, Elastic(0.0), excitation=Constant(c))
    period = 2 * np.pi / w
    tau = np.linspace(0, period, 9)
    res = simulate(model, v[:N].real * 1e-3, v[N:].real * 1e-3, tau, max_step=2e-3, backend=backend)
    expected = (1e-3 * v[None, :N] * np.exp(1j * w * tau[:, None])).real
    err = np.abs(res.f - expected).max() / 1e-3
    assert err < 1e-8, f"eigenmode not followed: relative error {err:.2e}"


# -- 7.2 conserved H -------------------------------------------------------------------------
def _energy_drift(d, strain="local", c=0.3, backend="numpy"):
    model = StringModel(8, Elastic(10.0), strain=strain, excitation=Constant(c))
    res = simulate(model, [0.01, 0.003], None, np.linspace(0, 5, 11), max_step=d, energy=True, warn=False,
                   backend=backend)
    return np.abs(res.energy - res.energy[0]).max() / res.energy[0]


@pytest.mark.parametrize("strain", ["local", "averaged"])
def test_H_conserved_with_drift_at_fourth_order_in_the_step(strain, backend):
    """The semi-discrete system conserves H exactly (G skew, Q = -2 dU/df), so the drift is RK4's:
    O(d^4). Measured (k1 = 10, c = 0.3, N = 8, tau <= 5): 4.6e-6 (local) and 3.0e-7 (averaged)
    at d = 0.01, falling x33 per halving."""
    drift1, drift2 = _energy_drift(0.01, strain, backend=backend), _energy_drift(0.005, strain, backend=backend)
    assert drift1 < 1e-5, f"H drift {drift1:.2e} at d=0.01"
    assert drift1 / drift2 > 12.0, f"H drift not fourth order: {drift1:.2e} -> {drift2:.2e}"


# -- 7.3 the dissipation identity W ------------------------------------------------------------
@pytest.mark.parametrize("material, d, tol", [
    (ThreeParameterDifferential(20.0, 0.5, 10.0), 0.004, 1e-7),
    (ThreeParameter(20.0, 0.5, 10.0, scheme="lee-rogers"), 0.004, 2e-4),
    (ThreeParameter(20.0, 0.5, 10.0, scheme="linear"), 0.004, 2e-4),
    (PronyDifferential(20.0, [0.3, 0.2], [2.0, 40.0]), 0.002, 1e-7),   # lam d = 0.08: measured 6e-8
])
def test_W_non_increasing_and_budget_closes(material, d, tol, backend):
    """W(tau) + int_0^tau D = W(0): exactly for the differential law up to RK4 error; for the
    integral law up to its second-order hereditary error (measured 4e-5 of W(0) at d = 0.004)."""
    model = StringModel(6, material, excitation=Constant(0.2), track_dissipation=True)
    res = simulate(model, [0.02, 0.004], None, np.linspace(0, 4, 81), max_step=d, method="rk4", energy=True,
                   backend=backend)
    W, D = res.energy, res.dissipated
    assert np.all(np.diff(W) <= 1e-12 * W[0]), f"W increased: max step {np.diff(W).max():.3e}"
    assert W[-1] < 0.99 * W[0], f"three-parameter law dissipated too little: {W[-1] / W[0]:.4f}"
    budget = np.abs(W + D - W[0]).max() / W[0]
    assert budget < tol, f"W budget closes only to {budget:.2e} (allowed {tol:g})"


def test_integral_law_budget_error_is_second_order(backend):
    def budget(d):
        model = StringModel(4, ThreeParameter(20.0, 0.5, 10.0, scheme="lee-rogers"), excitation=Constant(0.2),
                            track_dissipation=True)
        res = simulate(model, [0.02], None, np.linspace(0, 2, 5), max_step=d, energy=True, backend=backend)
        return np.abs(res.energy + res.dissipated - res.energy[0]).max()
    ratio = budget(0.01) / budget(0.005)
    assert 3.0 < ratio < 5.0, f"budget error ratio per halving {ratio:.2f}, expected ~4"


# -- 7.4 one-mode period -----------------------------------------------------------------------
def _period(model, a, guess, d=1e-3, backend="numpy"):
    """Time of the second zero of f' (one full period) found by bisection on restored states."""
    st = Stepper(model, [a], None, max_step=d, backend=backend)
    st.advance_to(0.9 * guess)
    saved = st.get_state()

    def df(t):
        st.set_state(saved)
        st.advance_to(t)
        return st.df[0]

    lo, hi = 0.9 * guess, 1.1 * guess
    flo = df(lo)
    assert flo * df(hi) < 0, "bracket does not hold the period"
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        fm = df(mid)
        if fm * flo > 0:
            lo, flo = mid, fm
        else:
            hi = mid
    return 0.5 * (lo + hi)


@pytest.mark.slow
@pytest.mark.parametrize("strain, coeff", [("local", 3.0 / 8.0), ("averaged", 1.0 / 4.0)])
@pytest.mark.parametrize("a", [0.005, 0.05])
def test_one_mode_elastic_period_against_elliptic_integral(strain, coeff, a, backend):
    k1 = 20.0
    w0sq = np.pi ** 2
    alpha = coeff * k1 ** 2 * np.pi ** 4
    lam = math.sqrt(w0sq + alpha * a * a)
    m = alpha * a * a / (2 * lam * lam)
    exact = 4 * ellipk(m) / lam
    model = StringModel(1, Elastic(k1), strain=strain)
    measured = _period(model, a, exact, backend=backend)
    assert measured == pytest.approx(exact, rel=1e-9), f"period {measured} vs elliptic {exact}"


def test_two_mode_elastic_forces_match_the_corrected_paper_coefficients():
    """docs/model.md 3: Q1 = -k1^2 pi^4 (3/8 f1^3 + 3 f1 f2^2), Q2 = -k1^2 pi^4 (3 f1^2 f2 + 6 f2^3)."""
    k1, f1, f2 = 3.0, 0.013, -0.007
    model = StringModel(2, Elastic(k1))
    f = np.array([f1, f2])
    e, vx = model.strain(f)
    Q = model.generalized_force(f, k1 ** 2 * e, vx)
    p4 = np.pi ** 4 * k1 ** 2
    expected = [-p4 * (3 / 8 * f1 ** 3 + 3 * f1 * f2 ** 2), -p4 * (3 * f1 ** 2 * f2 + 6 * f2 ** 3)]
    assert np.allclose(Q, expected, rtol=1e-13, atol=0), f"{Q} vs {expected}"


# -- integral against differential (the paper's Fig. 5 claim) ----------------------------------
def _fig5_error(material, d, ref, backend):
    model = StringModel(2, material, excitation=Constant(0.2))
    return np.abs(simulate(model, [0.01], None, np.linspace(0, 2, 21), max_step=d, method="rk4",
                           backend=backend).f - ref).max()


def test_integral_method_converges_to_the_differential_method_at_second_order(backend):
    """k3 = 10 (asymptotic regime reached at d ~ 0.01); measured ratios 3.84, 3.89 per halving."""
    tau = np.linspace(0, 2, 21)
    ref = simulate(StringModel(2, ThreeParameterDifferential(20.0, 0.5, 10.0), excitation=Constant(0.2)),
                   [0.01], None, tau, max_step=1e-3, method="rk4", backend=backend).f
    errs = [_fig5_error(ThreeParameter(20.0, 0.5, 10.0, scheme="lee-rogers"), d, ref, backend)
            for d in (0.02, 0.01, 0.005)]
    ratios = [errs[i] / errs[i + 1] for i in range(2)]
    assert all(3.5 < r < 4.5 for r in ratios), f"integral-method error ratios {ratios} (errors {errs})"
    diffs = [_fig5_error(ThreeParameterDifferential(20.0, 0.5, 10.0), d, ref, backend) for d in (0.02, 0.01)]
    assert 14.0 < diffs[0] / diffs[1] < 18.0, f"differential form not fourth order: {diffs}"


@pytest.mark.slow
def test_fig5_steps_integral_error_shrinks_with_the_step(backend):
    """The paper's Fig. 5 steps (0.01 and 0.001) at k3 = 1000: the error falls by more than 3x."""
    tau = np.linspace(0, 2, 21)
    ref = simulate(StringModel(2, ThreeParameterDifferential(20.0, 0.5, 1000.0), excitation=Constant(0.2)),
                   [0.01], None, tau, max_step=1e-4, method="rk4", backend=backend).f
    e_coarse = _fig5_error(ThreeParameter(20.0, 0.5, 1000.0, scheme="lee-rogers"), 0.01, ref, backend)
    e_fine = _fig5_error(ThreeParameter(20.0, 0.5, 1000.0, scheme="lee-rogers"), 0.001, ref, backend)
    assert e_fine < e_coarse / 3.0, f"error {e_coarse:.2e} at 0.01, {e_fine:.2e} at 0.001"


def test_full_history_kernel_sum_equals_the_recursion_to_round_off(backend):
    """The recursion on either backend against the full sum (numpy-only)."""
    phi = three_parameter_relaxation(0.5, 10.0)
    tau = np.linspace(0, 1, 11)
    fast = simulate(StringModel(3, ThreeParameter(20.0, 0.5, 10.0, scheme="lee-rogers")), [0.02], None, tau,
                    max_step=0.01, backend=backend).f
    full = simulate(StringModel(3, HereditaryKernel(20.0, phi)), [0.02], None, tau, max_step=0.01,
                    backend="numpy").f
    assert np.abs(fast - full).max() < 1e-13 * 0.02, np.abs(fast - full).max()


def test_tabulated_kernel_matches_callable():
    phi = three_parameter_relaxation(0.5, 10.0)
    t_tab = np.linspace(0, 5, 20001)
    tau = np.linspace(0, 0.5, 6)
    a = simulate(StringModel(2, HereditaryKernel(20.0, phi)), [0.02], None, tau, max_step=0.01).f
    b = simulate(StringModel(2, HereditaryKernel(20.0, (t_tab, phi(t_tab)))), [0.02], None, tau, max_step=0.01).f
    # linear interpolation error of phi: k3^2 k2 dt^2/8 = 1.6e-6 relative in the kernel
    assert np.abs(a - b).max() < 1e-6 * 0.02


def test_prony_integral_converges_to_prony_differential(backend):
    g, lam = [0.3, 0.2], [2.0, 40.0]
    tau = np.linspace(0, 1, 11)
    ref = simulate(StringModel(3, PronyDifferential(20.0, g, lam)), [0.02], None, tau, max_step=1e-3, method="rk4",
                   backend=backend).f
    errs = [np.abs(simulate(StringModel(3, Prony(20.0, g, lam)), [0.02], None, tau, max_step=d,
                            backend=backend).f - ref).max()
            for d in (0.01, 0.005)]
    assert 3.5 < errs[0] / errs[1] < 4.5, f"Prony integral errors {errs}"
    assert errs[1] < 1e-6, errs


def test_glassy_limit_is_the_elastic_string_with_the_instantaneous_modulus(backend):
    tau = np.linspace(0, 2, 11)
    visco = simulate(StringModel(4, ThreeParameter(20.0, 0.5, 1e-7), excitation=Constant(0.2)),
                     [0.02], None, tau, max_step=0.005, warn=False, backend=backend).f
    elastic = simulate(StringModel(4, Elastic(20.0), excitation=Constant(0.2)), [0.02], None, tau,
                       max_step=0.005, warn=False, backend=backend).f
    # relaxation over tau = 2 changes the modulus by k2 k3 tau = 1e-7
    assert np.abs(visco - elastic).max() < 2e-7 * 0.02, np.abs(visco - elastic).max()


def test_relaxed_limit_is_the_elastic_string_with_the_long_time_modulus(backend):
    """k3 -> infinity: modulus k1^2 (1 - k2), with a viscous correction k1^2 k2 e'/k3. The strain
    jump at tau = 0 meets the glassy modulus for ~1/k3; the graded first steps resolve that layer,
    so the deviation is the physical O(1/k3) (measured 1.25e-5 of f1 at k3 = 1e5, 1.25e-7 at 1e7,
    the same at d = 0.005 and 0.0025)."""
    tau = np.linspace(0, 2, 11)

    def deviation(k3, d):
        visco = simulate(StringModel(4, ThreeParameter(20.0, 0.5, k3, scheme="linear"), excitation=Constant(0.2)),
                         [0.02], None, tau, max_step=d, warn=False, backend=backend).f
        elastic = simulate(StringModel(4, Elastic(20.0 * math.sqrt(0.5)), excitation=Constant(0.2)),
                           [0.02], None, tau, max_step=d, warn=False, backend=backend).f
        return np.abs(visco - elastic).max() / 0.02
    dev5, dev7 = deviation(1e5, 0.005), deviation(1e7, 0.005)
    assert dev7 < 2e-7, f"relaxed limit off by {dev7:.2e} of f1 at k3 = 1e7"
    assert 80.0 < dev5 / dev7 < 120.0, f"deviation not O(1/k3): {dev5:.2e} (1e5) vs {dev7:.2e} (1e7)"
    assert deviation(1e7, 0.0025) == pytest.approx(dev7, rel=0.05), "deviation depends on the step"


def test_averaged_strain_keeps_a_single_mode_single_at_rest(backend):
    res = simulate(StringModel(6, ThreeParameter(20.0, 0.5, 10.0), strain="averaged"), [0.03], None,
                   np.linspace(0, 3, 7), max_step=0.005, backend=backend)
    assert np.abs(res.f[:, 1:]).max() == 0.0


# -- 7.7 algebraic decay -----------------------------------------------------------------------
@pytest.mark.slow
def test_free_vibration_decays_but_the_linear_part_is_undamped(backend):
    """Viscoelasticity acts only through the nonlinear terms: at k1 = 0 nothing decays, and the
    decay of the nonlinear string slows down as the amplitude falls (not exponential)."""
    tau = np.linspace(0, 40, 4001)
    lin = simulate(StringModel(1, ThreeParameter(0.0, 0.5, 10.0)), [0.01], None, tau, max_step=0.01, backend=backend)
    assert np.abs(lin.f[:, 0]).max() == pytest.approx(0.01, rel=1e-9)
    res = simulate(StringModel(1, ThreeParameter(20.0, 0.5, 10.0), strain="averaged"), [0.05], None, tau,
                   max_step=0.01, backend=backend)
    amp = np.array([np.abs(res.f[i:i + 100, 0]).max() for i in range(0, 4000, 1000)])
    assert np.all(np.diff(amp) < 0), f"amplitude did not decay: {amp}"
    rates = -np.diff(np.log(amp))
    assert rates[-1] < 0.6 * rates[0], f"decay per window {rates}: exponential-like, not algebraic"


# -- truncation-error warning ---------------------------------------------------------------------
def _steepening_run(f1, backend):
    model = StringModel(16, ThreeParameter(20.0, 0.5, 1.0))
    return simulate(model, [f1], None, np.linspace(0, 1, 21), max_step=0.002, backend=backend)


def test_convergence_warning_fires_in_the_steepening_regime(backend):
    """k3 = 1, c = 0, f1(0) = 0.05: the slope steepens within tau ~ 0.5; the warning says that no
    mode count converges (measured: flagged from tau = 0.5, top modes ~m^-1.9)."""
    with pytest.warns(ConvergenceWarning, match="no mode count converges") as caught:
        res = _steepening_run(0.05, backend)
    assert len(caught) == 1, [str(w.message) for w in caught]
    assert not res.converged and np.max(res.truncation.peak_error) > 1e-2
    assert all(r == "not converging" for r, t in zip(res.truncation.regime, res.tau) if t >= 0.6)


def test_no_convergence_warning_at_small_amplitude(backend):
    """f1(0) = 0.01 of the same case: no steepening by tau = 1 and no boundary tail at c = 0
    (measured peak-relative error 8.6e-8)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", ConvergenceWarning)
        res = _steepening_run(0.01, backend)
    assert res.converged and np.max(res.truncation.peak_error) < 1e-6


@pytest.mark.slow
def test_etdrk4_is_fourth_order_and_free_of_the_stiff_step_limit(backend):
    """ETDRK4 on the differential law: x16 per halving at k3 = 10 (measured 15.9, 16.0); at k3 =
    1000 it stays stable at k3 d = 40, where classical RK4 diverges (stability ends at 2.78)."""
    tau = np.linspace(0, 2, 21)

    def run(k3, d, method):
        model = StringModel(2, ThreeParameterDifferential(20.0, 0.5, k3), excitation=Constant(0.2))
        return simulate(model, [0.01], None, tau, max_step=d, method=method, backend=backend).f
    ref = run(10.0, 2e-4, "rk4")
    errs = [np.abs(run(10.0, d, "etdrk4") - ref).max() for d in (0.02, 0.01, 0.005)]
    assert all(14.0 < errs[i] / errs[i + 1] < 18.0 for i in range(2)), f"ETDRK4 errors {errs}"
    stiff_ref = run(1000.0, 1e-4, "rk4")
    err_stiff = np.abs(run(1000.0, 0.04, "etdrk4") - stiff_ref).max()
    assert err_stiff < 2e-5, f"ETDRK4 at k3 d = 40: error {err_stiff:.2e}"
    with pytest.raises(NonFiniteStateError):
        run(1000.0, 0.004, "rk4")


# -- every law, both strain measures ------------------------------------------------------------
LAW_REGISTRY = {
    "elastic": lambda: Elastic(20.0),
    "three-parameter lee-rogers": lambda: ThreeParameter(20.0, 0.5, 10.0, scheme="lee-rogers"),
    "three-parameter linear": lambda: ThreeParameter(20.0, 0.5, 10.0, scheme="linear"),
    "prony": lambda: Prony(20.0, [0.3, 0.2], [2.0, 40.0]),
    "three-parameter differential": lambda: ThreeParameterDifferential(20.0, 0.5, 10.0),
    "prony differential": lambda: PronyDifferential(20.0, [0.3, 0.2], [2.0, 40.0]),
    "kernel": lambda: HereditaryKernel(20.0, three_parameter_relaxation(0.5, 10.0)),
}


@pytest.mark.parametrize("strain", ["local", "averaged"])
@pytest.mark.parametrize("law", sorted(LAW_REGISTRY))
def test_every_law_with_either_strain(law, strain, backend):
    """Each law: (1) at tiny amplitude the motion is the linear string's (viscoelasticity acts
    through the nonlinear terms only): f1 follows cos(pi tau) to 1e-6 relative at c = 0;
    (2) W never increases (the kernel law has no finite internal state: checked against the
    three-parameter recursion instead, which it must equal; the kernel law is numpy-only, its
    twin runs on the backend under test)."""
    tau = np.linspace(0, 2, 21)
    law_backend = "numpy" if law == "kernel" else backend
    tiny = simulate(StringModel(4, LAW_REGISTRY[law](), strain=strain), [1e-5], None, tau, max_step=0.005,
                    method="rk4", backend=law_backend)
    assert np.abs(tiny.f[:, 0] / 1e-5 - np.cos(np.pi * tau)).max() < 1e-6, law
    model = StringModel(4, LAW_REGISTRY[law](), strain=strain, excitation=Constant(0.2))
    res = simulate(model, [0.01, 0.002], None, tau, max_step=0.005, method="rk4", energy=True, warn=False,
                   backend=law_backend)
    if law == "kernel":
        twin = simulate(StringModel(4, LAW_REGISTRY["three-parameter lee-rogers"](), strain=strain,
                                    excitation=Constant(0.2)), [0.01, 0.002], None, tau, max_step=0.005, warn=False,
                        backend=backend)
        assert np.abs(res.f - twin.f).max() < 1e-14
    else:
        assert np.all(np.diff(res.energy) <= 1e-7 * res.energy[0]), f"{law}/{strain}: W increased"
