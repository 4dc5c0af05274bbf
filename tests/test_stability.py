"""Floquet stability of the linearized string (viscostring.stability) against known answers.

Known answers used: scipy's DOP853 at tight tolerance (integrator), symplectic structure
(reciprocal multiplier pairs, unit circle when unexcited, Galerkin eigenfrequencies), the
principal tension tongue of docs/model.md 7.5 (one-mode formula) and its multi-rung continuum
version, exact Mathieu characteristic values at zero speed, a linear transient run, and the
exact round-trip map of the continuum under speed fluctuation.
"""

import math

import numpy as np
import pytest
import scipy.linalg
from scipy.integrate import solve_ivp
from scipy.optimize import brentq
from scipy.special import mathieu_a, mathieu_b

from viscostring import stability as st
from viscostring.core.excitation import Constant, Harmonic


def reference_monodromy(ex, n_modes, period):
    """Fundamental matrix of [f, f'] over one period with DOP853 at rtol = atol = 1e-13."""
    system = st.LinearizedString(n_modes)
    G, K, n = system.G, system.K, n_modes

    def rhs(tau, y):
        Y = y.reshape(2 * n, 2 * n)
        f, v = Y[:n], Y[n:]
        c, dc, T = ex.at(tau)
        return np.concatenate([v, -2 * c * G @ v - dc * G @ f - (T - c * c) * K[:, None] * f]).ravel()

    sol = solve_ivp(rhs, (0.0, period), np.eye(2 * n).ravel(), method="DOP853", rtol=1e-13, atol=1e-13)
    return sol.y[:, -1].reshape(2 * n, 2 * n)


CASES = {
    "tension": Harmonic(b0=0.3, nu=0.01, Omega_f=2 * math.pi * 0.91),
    "speed": Harmonic(b0=0.3, b1=0.1, Omega0=5.7),
    "combined": Harmonic(b0=0.5, b1=0.3, Omega0=2 * math.pi * math.sqrt(0.75), nu=0.1,
                         Omega_f=math.pi * math.sqrt(0.75)),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_magnus_monodromy_matches_dop853(name):
    ex = CASES[name]
    n = 6
    res = st.floquet(ex, n)
    ref = reference_monodromy(ex, n, res.period)
    err = np.abs(res.monodromy - ref).max() / np.abs(ref).max()
    assert err < 2e-6, f"{name}: monodromy differs from DOP853 by {err:.2e} (relative), budget 2e-6"
    g_ref = math.log(np.abs(np.linalg.eigvals(ref)).max()) / res.period
    assert abs(res.growth_rate - g_ref) < 1e-9, \
        f"{name}: growth {res.growth_rate!r} vs DOP853 {g_ref!r}"
    # sixth order: halving the step cuts the error ~64x (at least 30x allowed)
    coarse = st.floquet(ex, n, steps=res.steps // 2).monodromy
    err_coarse = np.abs(coarse - ref).max() / np.abs(ref).max()
    assert err_coarse / err > 30.0, f"{name}: error ratio per halving {err_coarse / err:.1f}, expected ~64"


def test_expm_batch_matches_scipy():
    rng = np.random.default_rng(1)
    scales = np.array([1e-3, 0.5, 1.0, 3.0, 20.0])
    x = rng.standard_normal((5, 12, 12)) * scales[:, None, None]
    ours = st.expm_batch(x)
    for k in range(5):
        ref = scipy.linalg.expm(x[k])
        err = np.abs(ours[k] - ref).max() / np.abs(ref).max()
        assert err < 1e-12, f"expm of a matrix with scale {scales[k]}: relative error {err:.1e}"
    alone = st.expm_batch(x[3:4])[0]
    assert np.array_equal(alone, ours[3]), "expm of one matrix must not depend on the rest of the stack"


@pytest.mark.parametrize("b0", [0.0, 0.3, 0.6])
def test_unexcited_multipliers_on_unit_circle(b0):
    n = 8
    period = 1.7
    res = st.floquet(Constant(c=b0), n, period=period)
    dev = np.abs(np.abs(res.multipliers) - 1.0).max()
    assert dev < 1e-12, f"b0={b0}: max ||mu| - 1| = {dev:.1e}, expected round-off"
    # the angles are the Galerkin eigenfrequencies times the period
    omega = st.LinearizedString(n).natural_frequencies(b0)
    expected = np.exp(1j * np.concatenate([omega, -omega]) * period)
    gap = max(np.abs(res.multipliers - e).min() for e in expected)
    assert gap < 1e-10, f"b0={b0}: multipliers miss exp(+-i omega_k T) by {gap:.1e}"
    if b0 == 0.0:
        assert np.allclose(omega, np.arange(1, n + 1) * math.pi, rtol=1e-13), \
            f"at rest omega_n must be n pi, got {omega}"
    else:   # Galerkin converges from above to n pi (1 - c^2) (docs/model.md 7.1)
        exact = math.pi * (1 - b0 ** 2)
        assert exact < omega[0] < exact * 1.01, f"omega_1 = {omega[0]} vs continuum {exact}"


def test_excited_multipliers_in_reciprocal_pairs():
    ex = Harmonic(b0=0.3, b1=0.1, Omega0=5.7, nu=0.1, Omega_f=5.7)
    res = st.floquet(ex, 8)
    mods = np.sort(np.abs(res.multipliers))
    pair = np.abs(mods * mods[::-1] - 1.0).max()
    assert res.unstable, "this strongly excited point should be unstable (test premise)"
    assert pair < 1e-11, f"|mu_i| |mu_(2N+1-i)| deviates from 1 by {pair:.1e} (symplectic map)"
    det = np.linalg.det(res.monodromy)
    assert abs(det - 1.0) < 1e-11, f"det(monodromy) = {det!r}, Liouville requires 1"


def test_model_md_numbers_12_modes():
    """docs/model.md 7.5: 12 modes, b0 = 0.3, nu = 0.01: growth 0.00665; stable at 1.2, unstable at 0.8 half-widths."""
    th = st.tension_tongue_theory(1, 0.3, 0.01)
    g = st.floquet(Harmonic(b0=0.3, nu=0.01, Omega_f=th.centre), 12).growth_rate
    assert abs(g - 0.00665) < 5e-6, f"growth at the centre {g:.6f}, docs/model.md measured 0.00665"
    offsets = np.array([-1.2, -0.8, 0.8, 1.2])
    batch = st.monodromy_batch(12, b0=0.3, nu=0.01, Omega_f=th.centre + offsets * th.half_width)
    flags = st.summarize(batch, modes=False).unstable
    assert flags.tolist() == [False, True, True, False], \
        f"unstable flags at {offsets.tolist()} half-widths: {flags.tolist()}"


# converged mode counts (measured: N = 16 resp. 24 agree with N = 32 to 3e-5 in growth rate)
TONGUES = [(1, 0.15, 16), (1, 0.3, 16), (2, 0.15, 16), (2, 0.3, 24)]


@pytest.mark.slow
@pytest.mark.parametrize("n,b0,n_modes", TONGUES)
def test_tension_tongue_against_theory(n, b0, n_modes):
    nu = 0.01
    formula = st.tension_tongue_theory(n, b0, nu)
    ladder = st.tension_tongue_ladder(n, b0, nu)
    tg = st.measure_tongue(n_modes, "Omega_f", formula.centre, 0.25 * formula.half_width,
                           fixed=dict(b0=b0, nu=nu), rtol=1e-7)
    d_centre = (tg.centre - formula.centre) / formula.half_width
    assert abs(d_centre) < 0.01, f"n={n} b0={b0}: centre off 2 n pi (1-b0^2) by {d_centre:.4f} half-widths"
    assert abs(tg.half_width / formula.half_width - 1) < 6e-3, \
        f"n={n} b0={b0}: half-width {tg.half_width:.6g} vs formula {formula.half_width:.6g}"
    assert abs(tg.growth_rate / formula.growth_rate - 1) < 1.5e-2, \
        f"n={n} b0={b0}: growth {tg.growth_rate:.6g} vs formula {formula.growth_rate:.6g}"
    # the one-rung formula misses the resonant ladder n, 3n, 5n, ...; the continuum ladder does not
    assert abs(tg.half_width / ladder.half_width - 1) < 2e-4, \
        f"n={n} b0={b0}: half-width {tg.half_width:.7g} vs ladder theory {ladder.half_width:.7g}"
    assert abs(tg.growth_rate / ladder.growth_rate - 1) < 2e-4, \
        f"n={n} b0={b0}: growth {tg.growth_rate:.7g} vs ladder theory {ladder.growth_rate:.7g}"


@pytest.mark.slow
def test_tension_tongue_converges_in_modes():
    n, b0, nu = 1, 0.3, 0.01
    formula = st.tension_tongue_theory(n, b0, nu)
    ladder = st.tension_tongue_ladder(n, b0, nu)
    errs = []
    for n_modes in (8, 12, 16):
        tg = st.measure_tongue(n_modes, "Omega_f", formula.centre, 0.25 * formula.half_width,
                               fixed=dict(b0=b0, nu=nu), rtol=1e-7)
        errs.append((abs(tg.centre - formula.centre) / formula.half_width,
                     abs(tg.growth_rate / ladder.growth_rate - 1)))
    centre_errs = [e[0] for e in errs]
    assert centre_errs[0] > 2 * centre_errs[1] > 4 * centre_errs[2], \
        f"centre error (half-widths) must shrink with N = 8, 12, 16: {centre_errs}"
    growth_errs = [e[1] for e in errs]
    assert growth_errs[2] < 1e-4 < growth_errs[0], \
        f"growth error vs ladder theory must fall below 1e-4 by N = 16: {growth_errs}"


def test_ladder_theory_one_rung_is_the_model_formula():
    for n, b0 in ((1, 0.3), (2, 0.15), (3, 0.45)):
        one = st.tension_tongue_ladder(n, b0, 0.01, rungs=0)
        formula = st.tension_tongue_theory(n, b0, 0.01)
        assert abs(one.growth_rate / formula.growth_rate - 1) < 1e-12, \
            f"n={n} b0={b0}: one-rung growth {one.growth_rate!r} vs formula {formula.growth_rate!r}"
        assert abs(one.half_width / formula.half_width - 1) < 1e-9, \
            f"n={n} b0={b0}: one-rung half-width {one.half_width!r} vs formula {formula.half_width!r}"
    g = [st.tension_tongue_ladder(1, 0.3, 0.01, rungs=r).growth_rate for r in (5, 20)]
    assert abs(g[0] / g[1] - 1) < 1e-5, f"ladder theory not converged in rungs: {g}"


def _mathieu_edges(n, nu):
    """Exact edges in Omega of the first instability zone of f'' + (n pi)^2 (1 + nu cos Omega tau) f = 0.

    z = Omega tau / 2 gives y'' + (a - 2 q cos 2z) y = 0 with a = 4 w^2 / Omega^2, q = -2 w^2 nu / Omega^2;
    the zone of order 1 lies between b_1(|q|) and a_1(|q|).
    """
    w = n * math.pi
    edges = []
    for char in (mathieu_a, mathieu_b):
        h = lambda om: 4 * w * w / om ** 2 - char(1, 2 * w * w * abs(nu) / om ** 2)
        edges.append(brentq(h, 2 * w * (1 - nu), 2 * w * (1 + nu), xtol=1e-14))
    return sorted(edges)


@pytest.mark.parametrize("n", [1, 2])
def test_mathieu_limit_at_zero_speed(n):
    nu = 0.05
    exact = _mathieu_edges(n, nu)
    formula = st.tension_tongue_theory(n, 0.0, nu)
    tg = st.measure_tongue(4, "Omega_f", formula.centre, 0.25 * formula.half_width,
                           fixed=dict(b0=0.0, nu=nu), rtol=1e-10)
    for ours, ref in zip(tg.edges, exact):
        assert abs(ours - ref) < 1e-8 * ref, f"n={n}: edge {ours!r} vs exact Mathieu {ref!r}"
    assert abs(tg.half_width / (n * math.pi * nu / 2) - 1) < 2 * nu, \
        f"n={n}: half-width {tg.half_width} vs n pi nu / 2 = {n * math.pi * nu / 2} (first order)"
    assert abs(tg.growth_rate / (n * math.pi * nu / 4) - 1) < 2 * nu, \
        f"n={n}: growth {tg.growth_rate} vs n pi nu / 4 = {n * math.pi * nu / 4} (first order)"
    one = st.measure_tongue(n, "Omega_f", formula.centre, 0.25 * formula.half_width,
                            fixed=dict(b0=0.0, nu=nu), rtol=1e-10)
    assert abs(one.edges[0] - tg.edges[0]) < 1e-8 and abs(one.edges[1] - tg.edges[1]) < 1e-8, \
        f"n={n}: at zero speed the modes decouple, edges with N={n} {one.edges} vs N=4 {tg.edges}"


@pytest.mark.slow
@pytest.mark.parametrize("ex,n_modes,tol", [
    (Harmonic(b0=0.3, b1=0.1, Omega0=5.7), 4, 2e-3),
    (Harmonic(b0=0.3, nu=0.05, Omega_f=2 * math.pi * 0.91), 8, 2e-4),
])
def test_floquet_growth_matches_linear_transient(ex, n_modes, tol):
    fl = st.floquet(ex, n_modes)
    assert fl.unstable, "test premise: the point lies in a tongue"
    T = fl.period
    periods = int(math.ceil(9.0 / (fl.growth_rate * T)))      # growth by e^9
    tau = np.linspace(0.0, periods * T, periods * 40 + 1)
    f0 = np.zeros(n_modes)
    f0[0] = 1e-3
    f, df = st.linear_transient(ex, n_modes, f0, np.zeros(n_modes), tau)
    g = st.fit_growth_rate(tau, st.modal_amplitude(f, df), T, window=(tau[-1] / 2, tau[-1]))
    assert abs(g / fl.growth_rate - 1) < tol, \
        f"transient growth {g:.6g} vs Floquet {fl.growth_rate:.6g} (rel. tol {tol})"


def test_participating_modes():
    # tension tongue of mode 2: the dominant Floquet solution is travelling mode 2
    th = st.tension_tongue_theory(2, 0.15, 0.01)
    res = st.floquet(Harmonic(b0=0.15, nu=0.01, Omega_f=th.centre), 8)
    assert res.dominant_mode == 2, f"dominant travelling mode {res.dominant_mode}, expected 2"
    share = res.travelling_mode_share
    assert abs(share.sum() - 1) < 1e-10, f"travelling-mode shares sum to {share.sum()!r}"
    assert share[1] > 0.99, f"mode-2 share {share[1]:.4f} (the ladder partner 6 takes the rest)"
    assert int(np.argmax(res.sine_mode_energy)) == 1, f"sine-mode energy {res.sine_mode_energy}"
    # chart summary gives the same label
    summ = st.summarize(st.monodromy_batch(8, b0=0.15, nu=0.01, Omega_f=th.centre))
    assert summ.mode[0] == 2 and summ.sine_mode[0] == 2, f"summary labels {summ.mode}, {summ.sine_mode}"


def test_chart_rows_independent_of_chunking():
    centre = st.LinearizedString(4).natural_frequencies(0.3)[0] * 2    # Galerkin centre for N = 4
    spec = st.ChartSpec(x="Omega_f", x_values=centre + np.linspace(-0.05, 0.05, 11), y="nu",
                        y_values=np.linspace(0.0, 0.05, 6), fixed={"b0": 0.3}, n_modes=4)
    whole = st.stability_chart(spec)
    rows = st.stability_chart(spec, rows_per_chunk=1)
    for k in st.CHART_FIELDS:
        assert np.array_equal(whole[k], rows[k], equal_nan=True), f"field {k} depends on the chunking"
    hw = st.tension_tongue_theory(1, 0.3, 1.0).half_width    # half-width per unit nu
    om, nu = np.meshgrid(spec.x_values, spec.y_values)
    inside = np.abs(om - centre) < 0.8 * hw * nu
    outside = np.abs(om - centre) > 1.2 * hw * nu
    assert whole["unstable"][inside].all(), "cells inside 0.8 theory half-widths must be unstable"
    assert not whole["unstable"][outside].any(), "cells beyond 1.2 theory half-widths must be stable"
    assert inside.sum() >= 10 and outside.sum() >= 10, f"test premise: {inside.sum()} cells inside"
    assert (whole["mode"][whole["unstable"]] == 1).all(), "the tongue at 2 omega_1 belongs to mode 1"


def test_round_trip_map_constant_speed_and_lock():
    # constant speed: round trip 2 / (1 - b0^2), no growth
    rot, g = st.round_trip_map(0.3, 0.0, 2.0, trips=200, transient=10)
    assert abs(rot * 2 * math.pi / 2.0 - 2 / (1 - 0.09)) < 1e-12, f"round trip {rot}"
    assert abs(g) < 1e-12, f"constant speed must not grow, got {g}"
    # at Omega0 = 2 omega_1 the map locks 2:1 and pulses compress: growth > 0; off resonance not
    rot, g = st.round_trip_map(0.3, [0.05, 0.05], [2 * math.pi * 0.91, 1.5 * math.pi * 0.91])
    assert abs(rot[0] - 2.0) < 1e-9, f"rotation {rot[0]}, expected the 2:1 lock"
    assert g[0] > 0.03, f"locked growth {g[0]}, measured 0.0405"
    assert abs(g[1]) < 1e-3, f"unlocked growth must vanish (O(1/trips)), got {g[1]}"


def test_validation_names_the_argument():
    with pytest.raises(ValueError, match="nu"):
        st.monodromy_batch(4, b0=0.1, nu=1.2, Omega_f=3.0)
    with pytest.raises(ValueError, match="commensurate"):
        st.monodromy_batch(4, b1=0.1, Omega0=1.0, nu=0.1, Omega_f=math.sqrt(2))
    with pytest.raises(ValueError, match="axis"):
        st.ChartSpec(x="Omega", x_values=[1.0], y="nu", y_values=[0.1])
    with pytest.raises(ValueError, match="period"):
        st.floquet(Constant(c=0.2), 4)
    with pytest.raises(ValueError, match="not inside"):
        st.measure_tongue(4, "Omega_f", 4.0, 0.01, fixed=dict(b0=0.3, nu=0.01))


def test_generic_excitation_matches_harmonic():
    from viscostring.core.excitation import Function
    w = 5.7
    fn = Function(lambda t: 0.3 + 0.1 * math.sin(w * t), lambda t: 0.1 * w * math.cos(w * t))
    a = st.floquet(fn, 4, period=2 * math.pi / w)
    b = st.floquet(Harmonic(b0=0.3, b1=0.1, Omega0=w), 4)
    assert abs(a.growth_rate / b.growth_rate - 1) < 1e-8, \
        f"Function path growth {a.growth_rate!r} vs Harmonic path {b.growth_rate!r}"
    bad = Function(lambda t: 0.3 + 0.1 * math.sin(w * t), lambda t: 0.0)
    with pytest.raises(ValueError, match="derivative"):
        st.floquet(bad, 4, period=2 * math.pi / w)


def test_continuum_chart_marks_lock_and_invalid_points():
    spec = st.ChartSpec(x="Omega0", x_values=[2 * math.pi * 0.91, 1.5 * math.pi * 0.91], y="b1",
                        y_values=[0.0, 0.05, 0.8], fixed={"b0": 0.3}, n_modes=4)
    cont = st.continuum_chart(spec, trips=400, transient=100)
    assert np.isnan(cont["growth_rate"][0]).all(), "b1 = 0 has no excitation: NaN expected"
    assert np.isnan(cont["growth_rate"][2]).all(), "b0 + b1 > 1 is supercritical: NaN expected"
    assert cont["unstable"][1].tolist() == [True, False], \
        f"2:1 lock at 2 omega_1 unstable, 1.5 omega_1 not: {cont['growth_rate'][1]}"


def test_floquet_projection_removes_beating():
    """A complex dominant pair beats in any norm; the left-eigenvector projection does not."""
    ex = Harmonic(b0=0.3, b1=0.1, Omega0=5.85)
    fl = st.floquet(ex, 4)
    assert abs(fl.multipliers[0].imag) > 0.05, "test premise: complex dominant multiplier"
    n, M = 4, fl.monodromy
    ys = [np.real(fl.eigenvector)]
    for _ in range(120):
        ys.append(M @ ys[-1])
    ys = np.array(ys)
    tau = np.arange(ys.shape[0]) * fl.period
    g, _, _ = st.fit_floquet_growth(fl, tau, ys[:, :n], ys[:, n:])
    assert abs(g / fl.growth_rate - 1) < 1e-9, f"projected growth {g!r} vs Floquet {fl.growth_rate!r}"
    envelope = np.polyfit(tau, np.log(st.modal_amplitude(ys[:, :n], ys[:, n:])), 1)[0]
    assert abs(envelope / fl.growth_rate - 1) > 0.05, \
        f"test premise: the norm beats (envelope fit {envelope!r} vs {fl.growth_rate!r})"
