"""Checks of the finite-difference reference solver against analytic answers (docs/model.md section 7)."""

from __future__ import annotations

import ast
import math
import pathlib
import warnings

import numpy as np
import pytest
from scipy.integrate import quad, simpson
from scipy.special import ellipk

from viscostring.reference import solver as reference
from viscostring.core.excitation import Constant, Harmonic
from viscostring.reference.solver import (
    grid_dissipation,
    grid_energy,
    grid_to_modes,
    linear_eigenfrequencies,
    modes_to_grid,
    solve_reference,
    solve_reference_extrapolated,
)

#: Accepted band for a measured convergence ratio of a second-order method on doubled grids
#: (4 exactly in the asymptotic range; the grids used here are within 0.5% of it).
SECOND_ORDER_RATIO = (3.8, 4.2)


def zero_crossings(tau, f, df):
    """Times where f changes sign, refined by one Newton step from the nearer sample.

    Near a zero of a one-mode-like oscillation f'' ~ 0, so the Newton error is O(dtau^3).
    """
    idx = np.nonzero(np.sign(f[:-1]) * np.sign(f[1:]) < 0)[0]
    near = np.where(np.abs(f[idx]) < np.abs(f[idx + 1]), idx, idx + 1)
    return tau[near] - f[near] / df[near]


def measured_period(tau, f, df):
    """Mean period from the first and last zero crossings (two crossings per period)."""
    z = zero_crossings(tau, f, df)
    assert z.size >= 3, f"need at least 3 zero crossings to measure a period, got {z.size}"
    return 2.0 * (z[-1] - z[0]) / (z.size - 1)


def duffing_period(w0, alpha, a):
    """Exact period of f'' + w0^2 f + alpha f^3 = 0, f(0) = a, f'(0) = 0 (docs/model.md 7.4)."""
    lam = math.sqrt(w0 ** 2 + alpha * a ** 2)
    m = alpha * a ** 2 / (2.0 * lam ** 2)
    return 4.0 * ellipk(m) / lam


# ---------------------------------------------------------------------------------------------
# Grid transforms
# ---------------------------------------------------------------------------------------------

def test_projection_exact_for_grid_sine_polynomials():
    """Trapezoid = DST-I recovers the coefficients of any sine polynomial of degree < J."""
    rng = np.random.default_rng(1)
    a = rng.standard_normal(31)
    back = grid_to_modes(modes_to_grid(a, 32), 31)
    err = np.abs(back - a).max()
    assert err < 1e-13, f"round trip modes -> grid -> modes off by {err:.2e}"


def test_projection_fourth_order_for_a_non_sine_function():
    """V = x^2 (1 - x) has V_xx != 0 at the ends: the trapezoid error is O(h^4), not O(h^2)."""
    exact = 2.0 * quad(lambda x: x ** 2 * (1.0 - x) * math.sin(math.pi * x), 0.0, 1.0,
                       epsabs=1e-15, epsrel=1e-14)[0]

    def coefficient_error(J):
        x = np.arange(1, J) / J
        return abs(grid_to_modes(x ** 2 * (1.0 - x), 1)[0] - exact)

    ratio = coefficient_error(16) / coefficient_error(32)
    assert 14.0 < ratio < 18.0, f"projection error ratio on halving h is {ratio:.2f}, expected ~16"


# ---------------------------------------------------------------------------------------------
# Linear string: docs/model.md 7.1
# ---------------------------------------------------------------------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("c", [0.0, 0.2, 0.5])
def test_linear_eigenfrequencies_converge_at_second_order(c):
    """Semi-discrete eigenfrequencies -> n pi (1 - c^2), error x1/4 per grid doubling."""
    exact = np.pi * np.arange(1, 4) * (1.0 - c * c)
    errors = [np.abs(linear_eigenfrequencies(c, J, 3) - exact) for J in (32, 64, 128)]
    ratios = errors[1] / errors[2]
    assert np.all((ratios > SECOND_ORDER_RATIO[0]) & (ratios < SECOND_ORDER_RATIO[1])), (
        f"c={c}: eigenfrequency error ratios {ratios} not ~4")
    # leading error ~ (n pi h)^2 / 24 * omega (c = 0); 2x that covers c up to 0.5 (measured)
    bound = 2.0 * (exact * np.pi * np.arange(1, 4) / 128) ** 2 / 24.0 * 2.0
    assert np.all(errors[2] < bound), f"c={c}: J=128 errors {errors[2]} above {bound}"


def test_linear_mode_at_rest_speed_is_exact_discrete_cosine():
    """c = 0, k1 = 0: a grid sine is an eigenvector, f1 = a cos(w_h tau), w_h = 2 J sin(pi / 2J)."""
    J, a = 32, 0.01
    tau = np.linspace(0.0, 4.0, 41)
    res = solve_reference(0.0, None, None, [a], [0.0], tau, material="elastic", n_intervals=J)
    w_h = 2.0 * J * math.sin(math.pi / (2 * J))
    err = np.abs(res.f[:, 0] - a * np.cos(w_h * tau)).max() / a
    # rtol = 1e-10 per step, ~1e3 steps: 1e-8 relative allows for accumulated integrator error
    assert err < 1e-8, f"relative deviation from the discrete cosine {err:.2e}"


@pytest.mark.slow
def test_linear_moving_string_dominant_frequency():
    """c = 0.3, k1 = 0: mode 1 from rest oscillates at ~ pi (1 - c^2), not pi sqrt(1 - c^2)."""
    c, J = 0.3, 64
    tau = np.linspace(0.0, 20.0, 4001)
    res = solve_reference(0.0, None, None, [0.01], [0.0], tau, excitation=Constant(c=c),
                          material="elastic", n_intervals=J, n_out=1)
    period = measured_period(tau, res.f[:, 0], res.df[:, 0])
    omega = 2.0 * np.pi / period
    exact = np.pi * (1.0 - c * c)
    # mode 1 carries most of the first eigenvector; the admixture of the second one (frequency
    # 2 omega_1) shifts zero crossings by O(1%); the Galerkin one-mode value is 3% higher.
    assert abs(omega / exact - 1.0) < 0.01, f"omega_1 = {omega:.5f}, expected {exact:.5f}"
    assert abs(omega / (np.pi * math.sqrt(1 - c * c)) - 1.0) > 0.02, (
        f"omega_1 = {omega:.5f} is the (wrong) one-mode value pi sqrt(1 - c^2)")


# ---------------------------------------------------------------------------------------------
# Convergence in the grid
# ---------------------------------------------------------------------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("strain", ["local", "averaged"])
def test_spatial_convergence_second_order_nonlinear(strain):
    """Fig. 4 material (k1 = 20, k2 = 0.5, k3 = 1000), c = 0.2: f1..f3 converge as 1/J^2."""
    tau = np.linspace(0.0, 1.5, 151)
    f = [solve_reference(20.0, 0.5, 1000.0, [0.01], [0.0], tau, excitation=Constant(c=0.2),
                         strain=strain, n_intervals=J, n_out=3).f for J in (32, 64, 128)]
    d1 = np.abs(f[0] - f[1]).max(axis=0)
    d2 = np.abs(f[1] - f[2]).max(axis=0)
    ratios = d1 / d2
    assert np.all((ratios > SECOND_ORDER_RATIO[0]) & (ratios < SECOND_ORDER_RATIO[1])), (
        f"{strain}: difference ratios {ratios} for J = 32, 64, 128 are not ~4")


@pytest.mark.slow
def test_extrapolation_is_fourth_order():
    """Richardson (4 f_2J - f_J)/3 from (32, 64) and (64, 128) agree far better than f_128."""
    tau = np.linspace(0.0, 1.0, 101)
    args = (20.0, 0.5, 1000.0, [0.01], [0.0], tau)
    kw = dict(excitation=Constant(c=0.2), n_out=2)
    r32 = solve_reference_extrapolated(*args, n_intervals=32, **kw)
    r64 = solve_reference_extrapolated(*args, n_intervals=64, **kw)
    plain = solve_reference(*args, n_intervals=128, **kw)
    extrap_gap = np.abs(r32.f - r64.f).max()
    plain_gap = np.abs(plain.f - r64.f).max()
    assert extrap_gap < plain_gap / 8.0, (
        f"extrapolations differ by {extrap_gap:.2e}, plain J=128 by {plain_gap:.2e}")
    assert np.all(r64.error_estimate >= np.abs(r64.f - r32.f).max(axis=0) / 4.0), (
        "error estimate of the extrapolated result is not a plausible bound")


# ---------------------------------------------------------------------------------------------
# Invariants: docs/model.md 7.2 and 7.3
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("strain", ["local", "averaged"])
def test_elastic_energy_conserved(strain):
    """Elastic, c = 0.3, T^ = 1: the discrete H_h is conserved to integrator tolerance."""
    c, k1 = 0.3, 20.0
    tau = np.linspace(0.0, 3.0, 31)
    res = solve_reference(k1, None, None, [0.005], [0.0, 0.005], tau,
                          excitation=Constant(c=c), material="elastic", strain=strain,
                          n_intervals=64)
    H = grid_energy(res.V, res.V_t, res.z, k1, c=c, strain=strain)
    drift = np.abs(H / H[0] - 1.0).max()
    # measured 1e-12; rtol = 1e-10 per step over ~500 steps bounds it by ~5e-8. The quartic term
    # is ~2.5% of H here, so a wrong nonlinear energy (or flux) would drift by ~1e-3.
    assert drift < 1e-8, f"{strain}: relative energy drift {drift:.2e}"


@pytest.mark.parametrize("strain", ["local", "averaged"])
def test_three_parameter_energy_dissipates_at_the_predicted_rate(strain):
    """W_h non-increasing, and W(0) - W(tau) = int k1^2 k2 k3 (e - z)^2 (quadrature of output)."""
    k1, k2, k3, c = 20.0, 0.5, 10.0, 0.2
    tau = np.linspace(0.0, 2.0, 801)
    res = solve_reference(k1, k2, k3, [0.01], [0.0], tau, excitation=Constant(c=c),
                          strain=strain, n_intervals=64)
    W = grid_energy(res.V, res.V_t, res.z, k1, k2, c=c, strain=strain)
    rise = np.diff(W).max()
    assert rise <= 1e-10 * W[0], f"{strain}: W increased by {rise:.2e} (W0 = {W[0]:.3e})"
    lost = W[0] - W[-1]
    assert lost > 1e-2 * W[0], f"{strain}: W lost only {lost / W[0]:.2e} of itself"
    rate = grid_dissipation(res.V, res.z, k1, k2, k3, strain=strain)
    dt = tau[1] - tau[0]
    integral = dt * (rate.sum() - 0.5 * (rate[0] + rate[-1]))
    # trapezoid of a rate oscillating at ~2 omega_1 with 130 samples per period: measured 1e-4
    assert abs(integral / lost - 1.0) < 1e-3, (
        f"{strain}: W loss {lost:.4e} vs integrated dissipation {integral:.4e}")


def test_energy_balance_with_time_varying_speed_and_tension():
    """Elastic, c = b0 + b1 sin(W0 tau), T^ = 1 + nu cos(Wf tau): the work of the inputs.

    Multiplying the PDE by V_t and integrating gives
    dH/dtau = -c' int V_x V_t dx + (T^' - 2 c c') int V_x^2 / 2 dx, with H evaluated at the
    current c and T^; on the grid with the central V_x at the nodes and D on the midpoints. This
    checks the c' V_x term and the time dependence of c^2 - T^, which the invariants above do not.
    """
    k1, b0, b1, W0, nu, Wf = 20.0, 0.2, 0.1, 4.0, 0.2, 5.0
    ex = Harmonic(b0=b0, b1=b1, Omega0=W0, nu=nu, Omega_f=Wf)
    tau = np.linspace(0.0, 2.0, 2001)
    res = solve_reference(k1, None, None, [0.005], [0.0, 0.005], tau, excitation=ex,
                          material="elastic", n_intervals=32)
    c = b0 + b1 * np.sin(W0 * tau)
    dc = b1 * W0 * np.cos(W0 * tau)
    T = 1.0 + nu * np.cos(Wf * tau)
    dT = -nu * Wf * np.sin(Wf * tau)
    H = np.array([grid_energy(res.V[k], res.V_t[k], res.z[k], k1, c=c[k], tension=T[k])[0]
                  for k in range(tau.size)])
    h = 1.0 / 32
    padded = np.pad(res.V, ((0, 0), (1, 1)))
    Vx_nodes = (padded[:, 2:] - padded[:, :-2]) / (2.0 * h)
    D = np.diff(padded, axis=1) / h
    power = (-dc * h * np.sum(Vx_nodes * res.V_t, axis=1)
             + (dT - 2.0 * c * dc) * 0.5 * h * np.sum(D * D, axis=1))
    work = simpson(power, x=tau)
    change = H[-1] - H[0]
    assert abs(change) > 0.1 * H[0], f"inputs did too little work ({change / H[0]:.2e} of H0)"
    # Simpson on 2000 intervals of a rate varying on scale ~0.1: error ~1e-8 of the work
    assert abs(work / change - 1.0) < 1e-6, f"H change {change:.6e} vs input work {work:.6e}"


# ---------------------------------------------------------------------------------------------
# Nonlinear periods: docs/model.md 7.4
# ---------------------------------------------------------------------------------------------

@pytest.mark.slow
def test_small_amplitude_elastic_period_is_linear():
    """c = 0, f1 = 1e-3, k1 = 20: period ~ 2 (linear) corrected by the one-mode Duffing shift."""
    k1, a, J = 20.0, 1e-3, 128
    tau = np.linspace(0.0, 8.0, 8001)
    res = solve_reference(k1, None, None, [a], [0.0], tau, material="elastic", n_intervals=J,
                          n_out=1)
    period = measured_period(tau, res.f[:, 0], res.df[:, 0])
    duffing = duffing_period(math.pi, 3.0 / 8.0 * k1 ** 2 * math.pi ** 4, a)
    assert abs(period / 2.0 - 1.0) < 2e-3, f"period {period:.6f} not within 0.2% of 2"
    # the grid shifts the period by (pi h)^2 / 24 = 2.5e-5; mode-3 coupling is O(a^4)
    assert abs(period / duffing - 1.0) < 1e-4, (
        f"period {period:.7f} vs one-mode Duffing {duffing:.7f}")


def test_large_amplitude_averaged_period_is_elliptic():
    """Span-averaged strain, c = 0, f1 = 0.05, k1 = 20 (alpha a^2 = 2.5 pi^2): exact elliptic period.

    A single sine is an exact solution of the averaged model, also on the grid, where w0 and alpha
    become w_h = 2 J sin(pi / 2J) and k1^2 w_h^4 / 4; so the discrete period is matched to
    integrator accuracy and the continuum one to the grid error (pi h)^2 / 12 * ...
    """
    k1, a, J = 20.0, 0.05, 64
    tau = np.linspace(0.0, 4.0, 8001)
    res = solve_reference(k1, None, None, [a], [0.0], tau, material="elastic",
                          strain="averaged", n_intervals=J, n_out=3)
    period = measured_period(tau, res.f[:, 0], res.df[:, 0])
    w_h = 2.0 * J * math.sin(math.pi / (2 * J))
    discrete = duffing_period(w_h, 0.25 * k1 ** 2 * w_h ** 4, a)
    continuum = duffing_period(math.pi, 0.25 * k1 ** 2 * math.pi ** 4, a)
    assert abs(period / discrete - 1.0) < 1e-8, (
        f"period {period:.10f} vs discrete elliptic {discrete:.10f}")
    assert abs(period / continuum - 1.0) < 2.0 * (math.pi / J) ** 2 / 12.0, (
        f"period {period:.7f} vs continuum elliptic {continuum:.7f}")
    leak = np.abs(res.f[:, 1:]).max()
    assert leak < 1e-12, f"single mode leaked {leak:.2e} into modes 2, 3"


# ---------------------------------------------------------------------------------------------
# Options, diagnostics, validation
# ---------------------------------------------------------------------------------------------

@pytest.mark.slow
def test_time_varying_excitation_matches_between_methods():
    """Harmonic speed and tension (c' != 0): explicit and implicit integrators agree."""
    ex = Harmonic(b0=0.2, b1=0.05, Omega0=5.0, nu=0.1, Omega_f=6.0)
    tau = np.linspace(0.0, 1.0, 11)
    runs = [solve_reference(20.0, 0.5, 1000.0, [0.01], [0.0], tau, excitation=ex,
                            n_intervals=32, n_out=3, method=m) for m in ("DOP853", "BDF")]
    gap = np.abs(runs[0].f - runs[1].f).max()
    # both at rtol = 1e-10 (measured gap 1e-13); 1e-11 = 1e-9 of the amplitude 1e-2
    assert gap < 1e-11, f"DOP853 and BDF differ by {gap:.2e}"


def test_default_method_switches_to_implicit_for_fast_relaxation():
    assert reference.default_method("three-parameter", 1000.0) == "DOP853", "k3=1000 not explicit"
    assert reference.default_method("three-parameter", 1e5) == "BDF", "k3=1e5 not implicit"
    assert reference.default_method("elastic", 1e5) == "DOP853", "elastic not explicit"


def test_under_resolved_steep_wave_warns():
    """Fig. 8 setting (f1 = 0.05, local strain) on a coarse grid steepens: a warning is given."""
    tau = np.linspace(0.0, 0.6, 7)
    with pytest.warns(RuntimeWarning, match="under-resolves"):
        solve_reference(20.0, 0.5, 1.0, [0.05], [0.0], tau, n_intervals=32)


def test_resolved_run_does_not_warn():
    tau = np.linspace(0.0, 0.6, 7)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        res = solve_reference(20.0, 0.5, 1000.0, [0.01], [0.0], tau, n_intervals=64)
    assert res.tail_fraction < reference.RESOLUTION_WARNING_FRACTION, (
        f"tail fraction {res.tail_fraction:.2e} flagged a smooth run")


GOOD = dict(k1=20.0, k2=0.5, k3=1000.0, f0=[0.01], df0=[0.0], tau_eval=[0.0, 0.1])


@pytest.mark.parametrize("name, value", [
    ("k1", -1.0), ("k1", float("nan")), ("k2", 0.0), ("k2", 1.5), ("k3", 0.0),
    ("f0", []), ("f0", [[0.01]]), ("df0", [float("inf")]), ("f0", np.ones(300)),
    ("tau_eval", [0.1, 0.0]), ("tau_eval", [-1.0, 0.0]), ("material", "plastic"),
    ("strain", "global"), ("n_intervals", 4), ("n_intervals", 64.0), ("n_out", 0),
    ("n_out", 256), ("rtol", 1e-20), ("atol", 0.0), ("method", "Euler"), ("excitation", 3.0),
])
def test_bad_input_raises_naming_the_parameter(name, value):
    kwargs = dict(GOOD, **{name: value})
    with pytest.raises(ValueError, match=name):
        solve_reference(**kwargs)


def test_supercritical_speed_warns():
    with pytest.warns(RuntimeWarning, match="supercritical"):
        solve_reference(**dict(GOOD, excitation=Constant(c=1.2), n_intervals=16))


def test_reference_is_independent_of_the_galerkin_code():
    """The reference solver may import only parameters and excitation from the package."""
    source = pathlib.Path(reference.__file__).read_text()
    imported = {node.module for node in ast.walk(ast.parse(source))
                if isinstance(node, ast.ImportFrom) and node.level > 0}
    assert imported <= {"core.parameters", "core.excitation"}, f"reference/solver.py imports {imported}"
