"""Truncation-error estimate: its derivation (boundary law, tail kernel, drift), degenerate states,
and its calibration against runs with 4x the modes (docs/truncation.md). Run with -s to see the
measured factors."""

import functools
import math

import numpy as np
import pytest

from backends import lane
from viscostring.core.excitation import Constant
from viscostring.core.integrate import Stepper
from viscostring.core.materials import (Elastic, HereditaryKernel, ThreeParameter, ThreeParameterDifferential,
                                        three_parameter_relaxation)
from viscostring.core.model import StringModel, linear_frequencies, linear_system_matrix
from viscostring.studies.belt import BeltStudyConfig, held_input_run
from viscostring.core.truncation import (KAPPA_BOUNDARY, MIN_MODES, NOISE_FLOOR, TruncationMonitor, end_stress,
                                         estimate_flops, run_with_estimates, series_difference,
                                         truncation_estimate)

K1, K2 = 20.0, 0.5
SPEED = 0.2
OUTPUT_STEP = 0.02
FACTOR = 3.0


# -- helpers -----------------------------------------------------------------------------------

@functools.lru_cache(maxsize=4)
def _eigen(n, c):
    return np.linalg.eig(linear_system_matrix(n, c))


def linear_solution(n, c, tau, f0):
    """Exact-in-time solution of the n-mode linear Galerkin system from f(0) = f0, f'(0) = 0:
    (f, f') at the times tau, shapes (K, n)."""
    lam, vec = _eigen(n, c)
    y0 = np.zeros(2 * n)
    y0[:len(f0)] = f0
    coef = np.linalg.solve(vec, y0)
    y = np.real((np.exp(np.outer(tau, lam)) * coef) @ vec.T)
    return y[:, :n], y[:, n:]


def run(model, f1, tau_end):
    """(tau, f, estimates) of a run from f1(0) at the automatic step, the monitor fed every output."""
    tau = np.linspace(0.0, tau_end, int(round(tau_end / OUTPUT_STEP)) + 1)
    f, _, est = run_with_estimates(Stepper(model, [f1]), tau)
    return tau, f, est


def selected(tau, f, window):
    """Times in the window where max_x |w_N| is at least half its peak over the window."""
    x = np.linspace(0.0, 1.0, 257)
    amp = np.abs(f @ np.sin(np.outer(np.arange(1, f.shape[1] + 1) * math.pi, x))).max(axis=1)
    inside = (tau >= window[0]) & (tau <= window[1])
    return inside & (amp >= 0.5 * amp[inside].max())


def viscoelastic(k3):
    return lambda: ThreeParameter(K1, K2, k3)


def relaxed_elastic():
    return Elastic(K1 * math.sqrt(1.0 - K2))


def linear_string():
    return Elastic(0.0)


# -- the derivation ------------------------------------------------------------------------------

@pytest.mark.parametrize("n", lane([12, 16, 32, 64], fast=(12, 16)))
def test_kappa_is_the_peak_of_the_cubic_sine_tail(n):
    """max_x sum_{m>N} sin(m pi x) / m^3 = KAPPA_BOUNDARY / (N + 1/2)^2 (within 0.3 % for N >= 8)."""
    m = np.arange(n + 1, 40001)
    x = np.linspace(0.15, 0.45, 601) / (n + 0.5)
    peak = np.max(np.sin(np.outer(x, m * math.pi)) @ m ** -3.0) * (n + 0.5) ** 2
    print(f"N = {n}: peak (N+1/2)^2 = {peak:.6f}, KAPPA_BOUNDARY = {KAPPA_BOUNDARY}")
    assert abs(peak / KAPPA_BOUNDARY - 1.0) < 3e-3, peak


@pytest.mark.slow
def test_travelling_string_coefficients_fall_like_m3_and_the_max_norm_tail_like_N2():
    """Linear string, c = 0.2, from sin(pi x): the exact solution's sine coefficients scale like
    m^-3 (m^3 |f_m| of each parity roughly constant), so the max-norm tail beyond N falls like
    N^-2, not N^-3: tail(16) / tail(64) near 16, and the estimate reports that order."""
    tau = np.array([0.7, 1.9, 3.3, 4.4])
    f, _ = linear_solution(256, SPEED, tau, [0.05])
    m = np.arange(1, 257)
    x = np.linspace(0.0, 1.0, 4097)
    sines = np.sin(np.outer(m * math.pi, x))
    for k, t in enumerate(tau):
        scaled = (f[k] * m ** 3)
        spread = []
        for parity in (1, 0):
            band = scaled[(m >= 32) & (m <= 128) & (m % 2 == parity)]
            spread.append(band.std() / abs(band.mean()))
        tails = {n: np.abs(f[k, n:] @ sines[n:]).max() for n in (16, 64)}
        ratio = tails[16] / tails[64]
        print(f"tau = {t}: m^3 f_m over m in [32, 128] varies by {spread[0]:.2f} (odd), {spread[1]:.2f} (even) "
              f"of its mean; tail(16)/tail(64) = {ratio:.1f} (N^-2: 16, N^-3: 64)")
        assert max(spread) < 0.25, spread
        assert 12.0 < ratio < 20.0, ratio
    g = linear_solution(256, SPEED, tau, [0.05])[1]
    orders = [truncation_estimate(f[k, :16], g[k, :16], speed=SPEED).error_order for k in range(tau.size)]
    print(f"estimated order of convergence at N = 16: {np.round(orders, 2)}")
    assert all(1.8 < q < 2.2 for q in orders), orders


@pytest.mark.parametrize("n, band", lane([(16, 0.2), (32, 0.12)], fast=()))
def test_boundary_law_gives_the_exact_missing_tail_of_the_linear_string(n, band):
    """The tail sum_{m>N} b_m sin(m pi x) of the exact (256-mode) linear solution, in the max norm,
    against the estimate's boundary part from its first N modes alone."""
    tau = np.linspace(0.3, 6.0, 58)
    f, g = linear_solution(256, SPEED, tau, [0.05])
    x = np.linspace(0.0, 1.0, 4097)
    sines = np.sin(np.outer(np.arange(1, 257) * math.pi, x))
    true_tail = np.abs(f[:, n:] @ sines[n:]).max(axis=1)
    big = true_tail >= 0.3 * true_tail.max()     # away from the instants where the tail vanishes
    ratios = []
    for k in np.flatnonzero(big):
        est = truncation_estimate(f[k, :n], g[k, :n], speed=SPEED)
        ratios.append(est.boundary_tail * est.amplitude / true_tail[k])
    ratios = np.array(ratios)
    print(f"N = {n}: boundary-law tail / exact tail over {ratios.size} times: "
          f"{ratios.min():.3f} - {ratios.max():.3f} (median {np.median(ratios):.3f})")
    assert np.all(np.abs(ratios - 1.0) < band), ratios


def test_drift_rate_is_the_galerkin_frequency_error():
    """Linear string, c = 0.2, N = 16: the accumulated drift over tau = 20 against the phase error
    of the first mode, (omega_1(N) - pi (1 - c^2)) tau, which dominates the in-range error."""
    n, tau_end = 16, 20.0
    tau = np.arange(0.0, tau_end + 1e-12, OUTPUT_STEP)
    f, g = linear_solution(n, SPEED, tau, [0.05])
    monitor = TruncationMonitor(n)
    for k, t in enumerate(tau):
        est = monitor.update(t, f[k], g[k], speed=SPEED)
    phase_error = (linear_frequencies(n, SPEED)[0] - math.pi * (1 - SPEED ** 2)) * tau_end
    ratio = est.drift / phase_error
    print(f"drift {est.drift:.3e} vs frequency error x tau {phase_error:.3e} (ratio {ratio:.2f})")
    assert 0.7 < ratio < 1.5


# -- degenerate states and bad input -------------------------------------------------------------

def test_zero_state_is_exact():
    est = truncation_estimate(np.zeros(16), np.zeros(16), speed=0.3)
    assert est.error == 0.0 and est.converging and est.modes_needed(1e-3) == MIN_MODES, est


def test_exact_mode_at_rest_speed_sits_at_the_noise_floor():
    """c = 0, a single sine mode, with round-off noise (1e-17) in the other modes: no tail, so the
    estimate is the floor and the flat noise spectrum does not flag steepening."""
    rng = np.random.default_rng(1)
    f = 1e-17 * rng.standard_normal(32)
    f[2] = 0.01
    g = 1e-17 * rng.standard_normal(32)
    est = truncation_estimate(f, g, speed=0.0)
    print(est)
    assert est.error == NOISE_FLOOR and est.converging and math.isnan(est.decay_rate), est


def test_estimate_is_scale_invariant_down_to_tiny_amplitudes():
    """The relative estimate of a travelling-string state is the same at amplitude 1e-100 (squares
    stay above the float underflow; below ~1e-140 they would not)."""
    f, g = linear_solution(64, SPEED, np.array([1.7]), [0.05])
    a = truncation_estimate(f[0, :16], g[0, :16], speed=SPEED)
    b = truncation_estimate(1e-100 * f[0, :16], 1e-100 * g[0, :16], speed=SPEED)
    assert abs(b.error / a.error - 1.0) < 1e-12 and b.regime == a.regime, (a, b)


def test_too_few_modes_is_undetermined_and_asks_for_min_modes():
    f, g = linear_solution(64, SPEED, np.array([1.7]), [0.05])
    est = truncation_estimate(f[0, :8], g[0, :8], speed=SPEED)
    print(est)
    assert est.regime == "undetermined" and not est.converging, est
    assert math.isnan(est.decay_rate) and 0.0 < est.error < 1.0, est
    assert est.modes_needed(1e-2) >= MIN_MODES and est.modes_needed(1e-4) > est.modes_needed(1e-2)


def test_supercritical_speed_has_no_estimate():
    f, g = linear_solution(64, SPEED, np.array([1.7]), [0.05])
    est = truncation_estimate(f[0, :16], g[0, :16], speed=1.1)
    assert est.regime == "not converging" and est.error == math.inf and est.modes_needed(1e-3) is None, est
    assert "supercritical" in est.reason


def test_flat_moving_string_has_infinite_relative_error():
    """amp = 0 while the boundary tail is not: the relative error is infinite (not 0 or nan), the
    absolute one finite."""
    g = np.zeros(16)
    g[0] = 0.1
    est = truncation_estimate(np.zeros(16), g, speed=0.2)
    assert est.error == math.inf and 0.0 < est.absolute_error < math.inf, est


@pytest.mark.parametrize("call, word", [
    (lambda: truncation_estimate(np.zeros((2, 16)), np.zeros(16)), "f must"),
    (lambda: truncation_estimate(np.zeros(16), np.zeros(15)), "df must"),
    (lambda: truncation_estimate(np.full(16, np.nan), np.zeros(16)), "f must be finite"),
    (lambda: truncation_estimate(np.ones(16), np.zeros(16), tension=0.0), "tension"),
    (lambda: truncation_estimate(np.ones(16), np.zeros(16), end_stress=(0, 1, 2)), "end_stress"),
    (lambda: truncation_estimate(np.ones(16), np.zeros(16)).modes_needed(0.0), "tol"),
    (lambda: TruncationMonitor(0), "n_modes"),
])
def test_bad_input_names_the_parameter(call, word):
    with pytest.raises(ValueError, match=word):
        call()


def test_monitor_rejects_time_going_back_and_foreign_state():
    monitor = TruncationMonitor(16)
    monitor.update(1.0, np.ones(16), np.zeros(16))
    with pytest.raises(ValueError, match="tau must be >="):
        monitor.update(0.5, np.ones(16), np.zeros(16))
    state = TruncationMonitor(8)
    state.update(0.0, np.ones(8), np.zeros(8))
    with pytest.raises(ValueError, match="powers"):
        monitor.set_state(state.get_state())


def test_monitor_state_round_trip_continues_identically():
    model = StringModel(16, ThreeParameter(K1, K2, 1000.0), excitation=Constant(SPEED))
    st = Stepper(model, [0.01])
    a, b = TruncationMonitor(16), TruncationMonitor(16)
    out_a, out_b = [], []
    for k in range(1, 61):
        st.advance_to(k * OUTPUT_STEP)
        out_a.append(a.observe(st).error)
        if k == 30:
            b.set_state(a.get_state())
        if k > 30:
            out_b.append(b.observe(st).error)
    assert out_a[30:] == out_b, (out_a[30:], out_b)


def test_single_call_equals_the_first_monitor_call():
    f, g = linear_solution(64, SPEED, np.array([2.3]), [0.05])
    one = truncation_estimate(f[0, :24], g[0, :24], speed=SPEED, acceleration=0.1, tension=1.2,
                              end_stress=(0.01, 0.02))
    first = TruncationMonitor(24).update(2.3, f[0, :24], g[0, :24], 0.2, 0.1, 1.2, (0.01, 0.02))
    assert one == first


@pytest.mark.parametrize("material", [
    lambda: Elastic(K1), lambda: ThreeParameter(K1, K2, 10.0), lambda: ThreeParameterDifferential(K1, K2, 10.0),
    lambda: HereditaryKernel(K1, three_parameter_relaxation(K2, 10.0)),
], ids=["elastic", "integral", "differential", "kernel"])
@pytest.mark.parametrize("strain", ["local", "averaged"])
def test_end_stress_matches_the_full_stress_evaluation(material, strain):
    model = StringModel(12, material(), strain=strain, excitation=Constant(SPEED))
    st = Stepper(model, [0.02, 0.005])
    st.advance_to(0.37)
    got = end_stress(model, st.y, st.history)
    if strain == "local":
        e, _ = model.strain(st.f)
        s = model.material.stress(e, model.internal(st.y), st.history, e, 0.0)
        want = (3.0 * s[0], 3.0 * s[-1])
    else:
        want = (model.mean_stress(st.y, st.history),) * 2
    # the stress is a difference of terms of size k1^2 e: compare to round-off of those
    scale = K1 ** 2 * float(np.max(model.strain(st.f)[0]))
    assert np.allclose(got, want, rtol=0.0, atol=1e-13 * scale), (got, want)


@pytest.mark.parametrize("n, budget", [(16, 0.06), (32, 0.03), (64, 0.015)])
def test_counted_cost_is_a_few_percent_of_an_rk4_step(n, budget):
    """Flops of one estimate against one RK4 step of the local-strain model (4 stages of the
    products with the slope matrix C, the projection P and G, counted from their shapes); the
    timing is in benchmarks/bench_truncation.py."""
    basis = StringModel(n, ThreeParameter(K1, K2, 1000.0)).basis
    rk4 = 4 * 2 * (basis.slope_matrix.size + basis.projection_matrix.size + basis.G.size)
    ratio = estimate_flops(n) / rk4
    print(f"N = {n}: estimate {estimate_flops(n)} flops, RK4 step {rk4} flops, ratio {ratio:.3f}")
    assert ratio < budget, ratio


# -- calibration against 4x the modes -------------------------------------------------------------

CALIBRATION = [
    # (case, material, strain, f1(0), window): the converged cases of the validation report's regime
    # table and their elastic / span-averaged variants (the local strain steepens after tau ~ 4)
    ("fig4", viscoelastic(1000.0), "local", 0.01, (0.1, 3.5)),
    ("fig7-elastic", relaxed_elastic, "local", 0.01, (0.1, 3.5)),
    ("fig7-k3-10", viscoelastic(10.0), "local", 0.01, (0.1, 3.5)),
    ("fig8-linear", linear_string, "local", 0.05, (0.1, 5.0)),
    ("fig4-averaged", viscoelastic(1000.0), "averaged", 0.01, (0.1, 10.0)),
    ("fig7-elastic-averaged", relaxed_elastic, "averaged", 0.01, (0.1, 10.0)),
    ("fig8-k1-20-averaged", viscoelastic(1000.0), "averaged", 0.05, (0.1, 10.0)),
]


@pytest.mark.parametrize("case, material, strain, f1, window", CALIBRATION, ids=[c[0] for c in CALIBRATION])
@pytest.mark.parametrize("n", lane([12, 16], fast=(12,)))
def test_estimate_is_within_a_factor_3_of_the_difference_to_4n_modes(case, material, strain, f1, window, n):
    def model(modes):
        return StringModel(modes, material(), strain=strain, excitation=Constant(SPEED))
    tau, f, est = run(model(n), f1, window[1])
    _, f_ref, _ = run(model(4 * n), f1, window[1])
    sel = selected(tau, f, window)
    measured = series_difference(f, f_ref)[sel]
    factor = np.array([e.error for e in est])[sel] / measured
    print(f"{case} N = {n} vs {4 * n}, tau in {window}, {sel.sum()} times: measured {np.median(measured):.2e} "
          f"(max {measured.max():.2e}), factor estimate/measured {factor.min():.2f} - {factor.max():.2f} "
          f"(median {np.median(factor):.2f})")
    assert np.all((factor >= 1 / FACTOR) & (factor <= FACTOR)), factor
    assert all(e.converging for e, s in zip(est, sel) if s)


BELT_RUN_S = 1.0


@pytest.mark.slow
@pytest.mark.parametrize("rpm, drift_share", [(3000.0, 0.5), (4632.0, 0.5)], ids=["free-3000rpm", "resonant-4632rpm"])
def test_belt_span_estimate_stays_within_a_factor_3_over_a_long_forced_run(rpm, drift_share):
    """The belt drive's tight span, fed the drive's periodic steady state held over each 2e-4 s
    communication step (the co-simulation's one-way path), 1 s = 220 in tau: at 3000 rpm (the
    shipped system's speed) the seed vibrates freely and the time-shift (drift) part dominates; at
    4632 rpm (the parametric resonance) the motion is locked to the excitation and grows. N = 16
    against 64 modes, the peak-relative error (what the tolerance is held against) at the times
    the amplitude is within half its peak."""
    config = BeltStudyConfig()
    tau, f, est = held_input_run(config, rpm, "tight", 16, BELT_RUN_S)
    _, f_ref, _ = held_input_run(config, rpm, "tight", 64, BELT_RUN_S)
    window = (tau[1], tau[-1])
    sel = selected(tau, f, window)
    measured = series_difference(f, f_ref)[sel]
    estimate = np.array([e.error for e in est])[sel]
    factor = estimate / measured
    drift = np.array([e.drift / e.error for e in est])[sel]
    print(f"belt tight span {rpm:g} rpm, N = 16 vs 64, tau in [{window[0]:.2f}, {window[1]:.1f}], {sel.sum()} times: "
          f"measured {np.median(measured):.2e} (max {measured.max():.2e}), factor estimate/measured "
          f"{factor.min():.2f} - {factor.max():.2f} (median {np.median(factor):.2f}); drift share of the "
          f"estimate at the end {drift[-1]:.2f}")
    assert np.all((factor >= 1 / FACTOR) & (factor <= FACTOR)), (factor.min(), factor.max())
    assert drift[-1] > drift_share, drift[-1]


@pytest.mark.slow
def test_the_4n_reference_is_converged_enough():
    """Fig. 4 case, N = 16: the measured error against 64 and against 128 modes differ by less than
    10 % (the reference's own error is ~(1/4)^2 of N's)."""
    model = lambda n: StringModel(n, ThreeParameter(K1, K2, 1000.0), excitation=Constant(SPEED))  # noqa: E731
    tau, f, _ = run(model(16), 0.01, 3.5)
    sel = selected(tau, f, (0.1, 3.5))
    e64 = series_difference(f, run(model(64), 0.01, 3.5)[1])[sel]
    e128 = series_difference(f, run(model(128), 0.01, 3.5)[1])[sel]
    change = np.abs(e64 / e128 - 1.0)
    print(f"|e(64) / e(128) - 1|: median {np.median(change):.3f}, max {change.max():.3f}")
    assert change.max() < 0.1, change.max()


def _prediction_check(material, strain, f1, window, tolerances, n0=16):
    def model(modes):
        return StringModel(modes, material(), strain=strain, excitation=Constant(SPEED))
    tau, f, est = run(model(n0), f1, window[1])
    sel = selected(tau, f, window)
    for tol in tolerances:
        n_pred = max(e.modes_needed(tol) for e, s in zip(est, sel) if s)
        tau2, f2, _ = run(model(n_pred), f1, window[1])
        f_ref = run(model(min(256, 4 * n_pred)), f1, window[1])[1]
        measured = series_difference(f2, f_ref)[selected(tau2, f2, window)].max()
        print(f"tol {tol:g}: N = {n0} predicts {n_pred}; measured max error there {measured:.3g}")
        assert measured <= tol, (tol, n_pred, measured)


@pytest.mark.parametrize("strain, window", [("averaged", (0.1, 10.0)), ("local", (0.1, 3.5))])
def test_predicted_mode_count_meets_the_tolerance(strain, window):
    _prediction_check(relaxed_elastic, strain, 0.01, window, (1e-2, 1e-3))


@pytest.mark.slow
def test_predicted_mode_count_meets_a_tight_tolerance():
    _prediction_check(viscoelastic(1000.0), "averaged", 0.01, (0.1, 4.0), (1e-4,))


# -- the regime flag -------------------------------------------------------------------------------

@pytest.mark.parametrize("k1, k3, c", [(20.0, 1000.0, 0.2), (25.0, 1000.0, 0.2), (20.0, 1.0, 0.0)],
                         ids=["fig8-k1-20", "fig8-k1-25", "steepening-note"])
def test_steepening_runs_are_flagged_not_converging(k1, k3, c):
    """Fig. 8 (f1(0) = 0.05, local strain) and the k3 = 1, c = 0 case: no N converges; from
    tau = 1 on every output is flagged and no mode count is offered."""
    model = StringModel(16, ThreeParameter(k1, K2, k3), excitation=Constant(c))
    tau, _, est = run(model, 0.05, 2.0)
    late = [e for t, e in zip(tau, est) if t >= 1.0]
    first = next(t for t, e in zip(tau, est) if not e.converging)
    print(f"first flagged at tau = {first:.2f}; decay p from tau = 1: "
          f"{min(e.decay_rate for e in late):.2f} - {max(e.decay_rate for e in late):.2f}; {late[-1].reason}")
    assert all(e.regime == "not converging" and e.modes_needed(1e-3) is None for e in late)


def test_slow_steepening_of_the_fig4_case_is_flagged_late():
    """At f1(0) = 0.01 the local strain steepens too, slowly: converging until tau = 3.5, flagged
    from about tau = 7 (where the N = 256 spectrum has become m^-2)."""
    model = StringModel(32, ThreeParameter(K1, K2, 1000.0), excitation=Constant(SPEED))
    tau, _, est = run(model, 0.01, 8.0)
    first = next(t for t, e in zip(tau, est) if not e.converging)
    print(f"Fig. 4 case, N = 32: first flagged at tau = {first:.2f}")
    assert all(e.converging for t, e in zip(tau, est) if t <= 3.5)
    assert 6.0 < first < 8.0, first
