"""The material-frame hereditary law, StringModel(frame="material") (docs/material_frame.md).

Checks: c = 0 gives the spatial frame to rounding for every law x strain x method on both
backends; under a prescribed strain the moments and the outflow trace equal the exact
characteristic integral, with the measured order of each step rule, for the memory alone and
through the real model path (Stepper, both backends); the energy budget W closes with the end flux
and the volume power to the time-integration error on both backends; the adaptive method controls
the memory's error; states round-trip through bytes; bad input is refused naming the argument.
"""

from __future__ import annotations

import numpy as np
import pytest
from numpy.polynomial.legendre import leggauss
from scipy.integrate import simpson
from scipy.optimize import brentq

from backends import BACKENDS, lane, needs_kernel

from viscostring.core.excitation import Constant, Harmonic
from viscostring.core.integrate import Stepper, StepperState, simulate
from viscostring.core.material_frame import (TravellingMemory, advected_distance, phi12,
                                             prescribed_strain_run)
from viscostring.core.materials import (Elastic, HereditaryKernel, Prony, PronyDifferential,
                                        ThreeParameter, ThreeParameterDifferential,
                                        three_parameter_relaxation)
from viscostring.core.model import StringModel, linear_system_matrix

#: (name, law factory, time methods): every law with internal-variable form, both step rules.
LAWS = [
    ("three-parameter/linear", lambda: ThreeParameter(20.0, 0.5, 1000.0), ("rk4",)),
    ("three-parameter/lee-rogers", lambda: ThreeParameter(20.0, 0.5, 1000.0, scheme="lee-rogers"), ("rk4",)),
    ("three-parameter-differential", lambda: ThreeParameterDifferential(20.0, 0.5, 1000.0), ("rk4", "etdrk4")),
    ("prony/linear", lambda: Prony(20.0, [0.3, 0.4], [5.0, 200.0]), ("rk4",)),
    ("prony-differential", lambda: PronyDifferential(20.0, [0.3, 0.4], [5.0, 200.0]), ("rk4", "etdrk4")),
]
#: Rounding bound for c = 0 (amplitudes ~1e-2; measured <= 7e-18 on f, f').
ROUNDING = 1e-15


ZERO_SPEED_CASES = [(name, make, strain, method) for name, make, methods in LAWS
                    for strain in ("local", "averaged") for method in methods]


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name, make, strain, method", ZERO_SPEED_CASES,
                         ids=[f"{c[0]}-{c[2]}-{c[3]}" for c in ZERO_SPEED_CASES])
def test_zero_speed_reproduces_the_spatial_frame_to_rounding(name, make, strain, method, backend):
    """c = 0 (with a fluctuating tension): no material moves, the two frames are the same law;
    StringModel(frame="material") on each backend equals the spatial frame on that backend."""
    exc = Harmonic(nu=0.2, Omega_f=7.0)
    tau = np.linspace(0.0, 0.4, 5)
    f0 = [0.01, 0.002, -0.001]
    spatial = simulate(StringModel(6, make(), strain, exc), f0, None, tau, max_step=1e-3, method=method,
                       warn=False, backend=backend)
    material = simulate(StringModel(6, make(), strain, exc, frame="material"), f0, None, tau, max_step=1e-3,
                        method=method, warn=False, backend=backend)
    assert spatial.backend == material.backend == backend
    gap = max(np.abs(spatial.f - material.f).max(), np.abs(spatial.df - material.df).max())
    assert gap < ROUNDING, f"{name}/{strain}/{method}/{backend}: frames differ by {gap:.2e} at c = 0"
    assert np.abs(material.f[-1]).max() > 1e-3, "the run did nothing"


def test_phi_functions_match_their_series_on_both_sides_of_the_switch():
    """phi1, phi2 (the recursion weights) continuous to 2e-15 across |x| = 0.1, also for complex x."""
    x = np.array([0.0999999, 0.1000001, 0.0999999j, 0.1000001j, 0.07 + 0.0700001j, 0.07 + 0.0714j])
    p1, p2 = phi12(x)
    assert abs(p1[0] - p1[1]) < 1e-7 and abs(p2[2] - p2[3]) < 1e-7, "phi jumps at the series switch"
    # closed forms at a point far from the switch, where both are accurate
    z = 2.0 + 3.0j
    q1, q2 = phi12(np.array([z]))
    assert abs(q1[0] - (1 - np.exp(-z)) / z) < 1e-15 and abs(q2[0] - (z - 1 + np.exp(-z)) / z ** 2) < 1e-15


# ---------------------------------------------------------------------------------------------
# Prescribed strain: the field against its characteristic integral
# ---------------------------------------------------------------------------------------------

LAM, Z_IN = 10.0, 0.05
#: strain of degree 4 (N = 2): e = (p cos(pi x) + q cos(2 pi x))^2 / 2 with p, q in quadrature,
#: a shape whose maximum travels along the span; STATIONARY is the same shape frozen at tau = 0.4
_A1, _A2, _W = 1.0, 0.6, 3.0


def travelling(u):
    p, q = _A1 * np.cos(_W * u), _A2 * np.sin(_W * u)
    return np.array([(p * p + q * q) / 4, p * q / 2, p * p / 4, p * q / 2, q * q / 4])


STATIONARY = travelling(0.4)


def _gauss(a, b, n):
    x, w = leggauss(n)
    return 0.5 * (b - a) * x + 0.5 * (b + a), 0.5 * (b - a) * w


def _strain(ehat_rows, y):
    k = np.arange(ehat_rows.shape[-1]) * np.pi
    return np.sum(ehat_rows * np.cos(y[:, None] * k), axis=-1)


def _moments_from_pieces(pieces, K):
    """Mz, Sz, int z^2 from [(x, weights, z)] quadrature pieces."""
    kpi = np.arange(K + 1) * np.pi
    Mz = sum((w * z) @ np.cos(np.outer(x, kpi)) for x, w, z in pieces)
    Sz = sum((w * z) @ np.sin(np.outer(x, kpi)) for x, w, z in pieces)
    Z2 = sum(w @ (z * z) for x, w, z in pieces)
    return Mz, Sz, Z2


def exact_stationary(c, tau, lam=LAM, ehat=STATIONARY):
    """Closed form at constant c, time-independent strain: entered particles (x < c tau, age x/c)
    z = z_in e^(-lam x/c) + lam Re sum_j ehat_j (e^(i j pi x) - e^(-lam x/c)) / (lam + i j pi c);
    original ones (p = x - c tau, relaxed at z_in at the start) z_in e^(-lam tau) + lam Re sum_j
    ehat_j e^(i j pi p) (e^(i j pi c tau) - e^(-lam tau)) / (lam + i j pi c). Moments by
    Gauss-Legendre graded into the inflow layer."""
    j = np.arange(ehat.size)
    mu = lam + 1j * j * np.pi * c

    def entered(x):
        decay = np.exp(-lam * x / c)
        return Z_IN * decay + lam * np.real(((np.exp(1j * np.outer(x, j * np.pi)) - decay[:, None]) / mu) @ ehat)

    def original(x):
        p = x - c * tau
        fac = (np.exp(1j * j * np.pi * c * tau) - np.exp(-lam * tau)) / mu
        return Z_IN * np.exp(-lam * tau) + lam * np.real((np.exp(1j * np.outer(p, j * np.pi)) * fac) @ ehat)

    front = min(c * tau, 1.0)
    cuts = [0.0] + list(np.geomspace(1e-3 * c / lam, front, 14))
    pieces = []
    for a, b in zip(cuts[:-1], cuts[1:]):
        x, w = _gauss(a, b, 24)
        pieces.append((x, w, entered(x)))
    if front < 1.0:
        x, w = _gauss(front, 1.0, 64)
        pieces.append((x, w, original(x)))
    Mz, Sz, Z2 = _moments_from_pieces(pieces, ehat.size - 1)
    z1 = entered(np.array([1.0]))[0] if front >= 1.0 else original(np.array([1.0]))[0]
    return Mz, Sz, Z2, z1


def exact_travelling(sigma, speed, tau, ehat=travelling, K=4, n_inner=64, lam=LAM, z_in=Z_IN):
    """Characteristic integral by quadrature: a particle that entered at t_e sits at
    sigma(u) - sigma(t_e) at time u and carries z_in e^(-lam (tau - t_e)) + int lam e^(-lam (tau-u))
    e(...) du; an original one at p + sigma(u). Moments over entry times (graded to the present)
    and over the original particles."""
    S = sigma(tau)

    def z_of(start, positions):
        out = np.empty(len(start))
        for i, (t0, pos) in enumerate(zip(start, positions)):
            u, w = _gauss(t0, tau, n_inner)
            E = np.array([ehat(ui) for ui in u])
            out[i] = w @ (lam * np.exp(-lam * (tau - u)) * _strain(E, pos(u)))
        return out

    pieces = []
    t1 = 0.0 if S <= 1.0 else brentq(lambda t: sigma(t) - (S - 1.0), 0.0, tau)
    ages = [0.0] + list(np.geomspace(1e-3 / lam, tau - t1, 12))
    for a0, a1 in zip(ages[:-1], ages[1:]):
        te, w = _gauss(tau - a1, tau - a0, 20)
        z = z_of(te, [lambda u, t=t: sigma(u) - sigma(t) for t in te]) + z_in * np.exp(-lam * (tau - te))
        pieces.append((S - sigma(te), w * speed(te), z))
    start = z_in * np.exp(-lam * tau)          # the span starts relaxed at z_in
    if S < 1.0:
        p, w = _gauss(0.0, 1.0 - S, 48)
        pieces.append((p + S, w, start + z_of(np.zeros_like(p), [lambda u, q=q: q + sigma(u) for q in p])))
    Mz, Sz, Z2 = _moments_from_pieces(pieces, K)
    if S >= 1.0:
        z1 = z_of([t1], [lambda u: sigma(u) - sigma(t1)])[0] + z_in * np.exp(-lam * (tau - t1))
    else:
        z1 = start + z_of([0.0], [lambda u: 1.0 - S + sigma(u)])[0]
    return Mz, Sz, Z2, z1


def _errors(run, exact):
    Mz, Sz, Z2, z1 = exact
    return max(np.abs(run["Mz"][0] - Mz).max(), np.abs(run["Sz"][0] - Sz).max(),
               abs(run["Z2"][0] - Z2), abs(run["z1"][0] - z1))


#: (label, law, expected ratio band per step halving): second order for both recursion rules,
#: fourth for RK4 on the differential form (asymptotic 4 and 16; measured 3.95-4.01 and 14-17).
ORDERS = [
    ("linear", lambda lam: ThreeParameter(1.0, 0.5, lam), (3.7, 4.3)),
    ("lee-rogers", lambda lam: ThreeParameter(1.0, 0.5, lam, scheme="lee-rogers"), (3.7, 4.3)),
    ("differential", lambda lam: ThreeParameterDifferential(1.0, 0.5, lam), (12.0, 20.0)),
]
#: Relaxation rate of the stationary case: slow enough that the start-up transient (e^-lam tau =
#: 2 % at tau = 4) and the inflow record (e^-lam T = 8 %) both still count at the end.
LAM_SLOW = 1.0


@pytest.fixture(scope="module")
def stationary_case():
    c, tau = 0.4, 4.0          # sigma = 1.6: the outflow particle entered at tau = 1.5
    return Constant(c), tau, exact_stationary(c, tau, LAM_SLOW)


@pytest.fixture(scope="module")
def travelling_case():
    b0, b1, w0, tau = 0.3, 0.15, 4.0, 5.0      # sigma(5) = 1.57
    exc = Harmonic(b0=b0, b1=b1, Omega0=w0)
    sigma = lambda u: b0 * u + b1 * (1.0 - np.cos(w0 * u)) / w0
    speed = lambda u: b0 + b1 * np.sin(w0 * u)
    return exc, tau, exact_travelling(sigma, speed, tau)


@pytest.mark.parametrize("label, make, band", ORDERS, ids=[o[0] for o in ORDERS])
@pytest.mark.parametrize("shape", lane(["stationary", "travelling"], fast=("stationary",)))
def test_prescribed_strain_field_equals_its_characteristic_integral(label, make, band, shape,
                                                                   stationary_case, travelling_case):
    exc, tau, exact = stationary_case if shape == "stationary" else travelling_case
    ehat = (lambda u: STATIONARY) if shape == "stationary" else travelling
    law = make(LAM_SLOW if shape == "stationary" else LAM)
    steps = (200, 400, 800)
    errors = [_errors(prescribed_strain_run(law, 2, ehat, exc, tau, n, inflow_strain=Z_IN), exact)
              for n in steps]
    ratios = [errors[0] / errors[1], errors[1] / errors[2]]
    assert all(band[0] < r < band[1] for r in ratios), (
        f"{shape}/{label}: error ratios {ratios} per halving of d = {tau / steps[0]:g} not in {band}")
    # fields are ~0.1; measured at d = tau/800 (stationary, travelling): linear 6.9e-9, 2.0e-5;
    # Lee-Rogers 1.6e-8, 6.3e-5; RK4 7.4e-12, 4.7e-9 (the outflow trace dominates)
    bound = 2e-4 if band[0] < 5 else 2e-8
    assert errors[-1] < bound, f"{shape}/{label}: error {errors[-1]:.2e} at d = {tau / steps[-1]:g}"


@pytest.mark.parametrize("label, make, band", ORDERS, ids=[o[0] for o in ORDERS])
def test_steady_state_at_constant_speed_is_exact_for_every_rule(label, make, band):
    """lam = 10, tau = 4: the start-up has decayed (e^-40), the strain and c are constant, every
    source is constant in time, so each exponential rule reproduces the steady characteristic
    solution (inflow layer, outflow record and all) to rounding, at any step."""
    exact = exact_stationary(0.4, 4.0, LAM)
    err = _errors(prescribed_strain_run(make(LAM), 2, lambda u: STATIONARY, Constant(0.4), 4.0, 50,
                                        inflow_strain=Z_IN), exact)
    assert err < 1e-14, f"{label}: steady state off by {err:.2e}"


# Through the real model path: a linear string (k1 = 0, so the stress does not act back) moves in
# its exact modes y(tau) = exp(A tau) y0, and StringModel(frame="material") carries the memory of its
# strain through the Stepper (stage, rates, commit, record) on either backend.
MODEL_N, MODEL_C, MODEL_TAU, MODEL_F0 = 2, 0.4, 4.0, (0.1, 0.03)


def _linear_string_strain():
    """ehat(u), shape (2N+1,), of the exact linear-string motion: V_x = sum a_n cos(n pi x) with
    a_n = n pi f_n, e = V_x^2 / 2 = 1/4 sum_nm a_n a_m [cos(|n-m| pi x) + cos((n+m) pi x)]."""
    n = MODEL_N
    w, V = np.linalg.eig(linear_system_matrix(n, MODEL_C))
    coef = np.linalg.solve(V, np.concatenate([MODEL_F0, np.zeros(n)]))
    k = np.arange(1, n + 1) * np.pi

    def ehat(u):
        a = k * (V @ (np.exp(w * u) * coef)).real[:n]
        out = np.zeros(2 * n + 1)
        for i in range(n):
            for j in range(n):
                out[abs(i - j)] += 0.25 * a[i] * a[j]
                out[i + j + 2] += 0.25 * a[i] * a[j]
        return out
    return ehat


@pytest.fixture(scope="module")
def linear_string_case():
    ehat = _linear_string_strain()
    exact = exact_travelling(lambda u: MODEL_C * u, lambda u: MODEL_C * np.ones_like(u), MODEL_TAU, ehat=ehat,
                             K=2 * MODEL_N, lam=LAM_SLOW)
    return ehat, exact


#: The ORDERS laws with k1 = 0: the same memory, no stress on the string.
MODEL_LAWS = [
    ("linear", lambda lam: ThreeParameter(0.0, 0.5, lam), ORDERS[0][2]),
    ("lee-rogers", lambda lam: ThreeParameter(0.0, 0.5, lam, scheme="lee-rogers"), ORDERS[1][2]),
    ("differential", lambda lam: ThreeParameterDifferential(0.0, 0.5, lam), ORDERS[2][2]),
]


def _model_memory(make, n_steps, backend):
    model = StringModel(MODEL_N, make(LAM_SLOW), excitation=Constant(MODEL_C), frame="material",
                        inflow_strain=Z_IN)
    st = Stepper(model, list(MODEL_F0), max_step=MODEL_TAU / n_steps, method="rk4", backend=backend)
    st.advance_to(MODEL_TAU)
    assert st.backend == backend and st.n_steps == n_steps
    Mz, Sz, Z2, z1 = model.frame_law.fields(st.y, st.history)
    return {"Mz": Mz, "Sz": Sz, "Z2": Z2, "z1": z1}


def test_linear_string_strain_is_the_models():
    """The quadrature's strain coefficients equal the model's own (from its nodes) to rounding."""
    ehat = _linear_string_strain()
    model = StringModel(MODEL_N, Elastic(0.0), excitation=Constant(MODEL_C))
    st = Stepper(model, list(MODEL_F0), max_step=1e-4, backend="numpy")
    st.advance_to(0.3)
    from viscostring.core.material_frame import StrainSpectrum
    mine = StrainSpectrum(model.basis).coefficients(model.strain(st.f)[0])
    assert np.abs(mine - ehat(0.3)).max() < 1e-12 * np.abs(mine).max(), (mine, ehat(0.3))


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("label, make, band", MODEL_LAWS, ids=[o[0] for o in MODEL_LAWS])
def test_memory_of_the_model_equals_the_characteristic_integral(label, make, band, backend, linear_string_case):
    """c = 0.4, lam = 1, tau = 4 (sigma = 1.6: the outflow trace reads the record, e^-2.5 = 8 %),
    inflow strain 0.05: the moments, sine moments, int z^2 and z(1) of the Stepper's memory converge
    to the characteristic integral at the step rule's order (the modes' RK4 error is fourth
    order). Measured (both backends alike): ratios 4.01-4.13 (recursions) and 16.3-16.6 (RK4);
    errors at d = 0.005 of 1.7e-7 (linear), 3.1e-7 (Lee-Rogers), 1.4e-9 (RK4) on fields of ~0.03."""
    _, exact = linear_string_case
    steps = (200, 400, 800)
    errors = [_errors(_model_memory(make, n, backend), exact) for n in steps]
    ratios = [errors[0] / errors[1], errors[1] / errors[2]]
    assert all(band[0] < r < band[1] for r in ratios), (
        f"{label}/{backend}: error ratios {ratios} per halving of d = {MODEL_TAU / steps[0]:g} not in {band}")
    bound = 1e-6 if band[0] < 5 else 5e-9
    assert errors[-1] < bound, f"{label}/{backend}: error {errors[-1]:.2e} at d = {MODEL_TAU / steps[-1]:g}"


def test_outflow_trace_needs_the_inflow_record(monkeypatch):
    """lam = 1, c = 0.4: the particle leaving at tau = 4 entered 2.5 ago and still carries
    e^-2.5 = 8 % of its inflow mismatch; the record supplies it (error 5e-9), without it the
    outflow trace is off by that much."""
    lam, c, tau = 1.0, 0.4, 4.0
    exact = exact_stationary(c, tau, lam)
    runs = {}
    for label in ("record", "no record"):
        if label == "no record":
            monkeypatch.setattr(TravellingMemory, "trace", lambda self, mem, t, s: np.zeros(self.n_terms))
        runs[label] = prescribed_strain_run(ThreeParameterDifferential(1.0, 0.5, lam), 2,
                                            lambda u: STATIONARY, Constant(c), tau, 400,
                                            inflow_strain=Z_IN)
    err = abs(runs["record"]["z1"][0] - exact[3])
    miss = abs(runs["no record"]["z1"][0] - exact[3])
    assert err < 1e-7, f"outflow trace off by {err:.2e} with the record"
    assert miss > 1e4 * err, f"without the record the trace is off by only {miss:.2e}"


def test_advected_distance_is_exact_for_a_held_speed():
    """The co-simulation input c = c_k + a_k (tau - tau_k): the Hermite rule is exact."""
    from viscostring.core.excitation import Held
    exc = Held(c=0.3, dc=0.7, tension=1.0, tau_k=0.2)
    d = advected_distance(exc, 0.5, 0.25)
    exact = 0.3 * 0.25 + 0.7 * (0.75 ** 2 - 0.5 ** 2) / 2 - 0.7 * 0.2 * 0.25
    assert abs(d - exact) < 1e-16, f"advected distance {d!r} vs {exact!r}"


# ---------------------------------------------------------------------------------------------
# Energy budget
# ---------------------------------------------------------------------------------------------

def _budget_residual(make, strain, d, backend, c=0.3, tau_end=2.0):
    """W(tau_end) - W(0) + int (dissipation + flux - volume) dtau (Simpson on the steps)."""
    model = StringModel(8, make(), strain, Constant(c), frame="material")
    st = Stepper(model, [0.01, 0.003], max_step=d, method="rk4", backend=backend)
    times = np.arange(int(round(tau_end / d)) + 1) * d
    rows = []
    for t in times:
        st.advance_to(t)
        b = model.budget(st.tau, st.y, st.history)
        rows.append((b["W"], b["dissipation"], b["flux"], b["volume"]))
        if backend == "c":
            assert abs(st.energy() - b["W"]) <= 1e-13 * b["W"], "the kernel's W differs from numpy's"
    W, dis, flux, vol = np.array(rows).T
    terms = [simpson(v, x=times) for v in (dis, flux, vol)]
    return W[-1] - W[0] + terms[0] + terms[1] - terms[2], terms


#: (law, step ratio band): the budget is exact for the semi-discrete system, so the residual is
#: the time-integration error: x4 per halving for the recursion, x16 for RK4 on the moments.
BUDGET = [
    ("three-parameter", lambda: ThreeParameter(20.0, 0.5, 10.0), (3.7, 4.3)),
    ("prony-differential", lambda: PronyDifferential(20.0, [0.3, 0.4], [2.0, 30.0]), (12.0, 20.0)),
]


#: Each law with the local strain on the kernel in the fast lane (about 1 s each); the numpy and
#: averaged-strain cases (up to 2.4 s) in the full suite.
BUDGET_CASES = [pytest.param(*law, strain, backend, id=f"{law[0]}-{strain}-{backend}",
                             marks=([] if (strain, backend) == ("local", "c") else [pytest.mark.slow])
                             + ([needs_kernel] if backend == "c" else []))
                for law in BUDGET for strain in ("local", "averaged") for backend in ("numpy", "c")]


@pytest.mark.parametrize("label, make, band, strain, backend", BUDGET_CASES)
def test_energy_budget_closes_with_the_end_flux(label, make, band, strain, backend):
    """dW/dtau = -D - c [Phi_v]_0^1 + c int s_v e_x dx at constant c, T (the last term is zero for
    the span-averaged strain), on the states of either backend; the kernel's W is numpy's."""
    res = [_budget_residual(make, strain, d, backend) for d in (4e-3, 2e-3, 1e-3)]
    r = [abs(x[0]) for x in res]
    ratios = [r[0] / r[1], r[1] / r[2]]
    assert all(band[0] < q < band[1] for q in ratios), f"{label}/{strain}/{backend}: residual ratios {ratios}"
    dis, flux, vol = res[-1][1]
    # the advective terms are 10-15 % of the dissipation here: without them the budget would miss
    # by 2e-6 or more, four orders above the residual (measured <= 1e-9)
    assert abs(flux) > 0.05 * dis, f"{label}/{strain}: end flux {flux:.2e} vs dissipation {dis:.2e}"
    assert r[-1] < 1e-3 * abs(flux), f"{label}/{strain}: residual {r[-1]:.2e}, flux {flux:.2e}"
    if strain == "averaged":
        assert vol == 0.0, "the span-averaged strain has no volume term"


# ---------------------------------------------------------------------------------------------
# State, interface, bad input
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("make", [lambda: ThreeParameter(20.0, 0.5, 1.0), lambda: ThreeParameterDifferential(20.0, 0.5, 1.0)],
                         ids=["integral", "differential"])
def test_state_round_trip_through_bytes_continues_bit_for_bit(make):
    """get_state / to_bytes / from_bytes / set_state in the middle of a run with the inflow record in
    use; the saved memory holds only the live record (compact) and continues bit for bit."""
    exc = Constant(0.6)
    model = StringModel(6, make(), "local", exc, frame="material")
    a = Stepper(model, [0.005], max_step=2e-3, backend="numpy")
    a.advance_to(2.0)                       # sigma = 1.2: the record feeds the outflow trace
    state = a.get_state()
    capacity, _, count = model.frame_law.layout.header(state.history)
    assert capacity == count > 100, (capacity, count)
    blob = state.to_bytes()
    assert len(blob) < 8 * state.history.size + 8 * state.y.size + 8000, "the saved record is not compact"
    a.advance_to(2.5)
    b = Stepper(model, [0.005], max_step=2e-3, backend="numpy")
    b.set_state(StepperState.from_bytes(blob))
    b.advance_to(2.5)
    assert np.array_equal(a.y, b.y), f"restored run differs by {np.abs(a.y - b.y).max():.2e}"
    assert np.array_equal(model.history_values(a.history), model.history_values(b.history))


def test_a_memory_that_does_not_fit_is_refused_naming_what():
    model = StringModel(4, ThreeParameter(20.0, 0.5, 1.0), excitation=Constant(0.3), frame="material")
    st = Stepper(model, [0.005], max_step=1e-2, backend="numpy")
    st.advance_to(0.2)
    state = st.get_state()
    bad = state.copy()
    bad.history = bad.history[:-1]
    with pytest.raises(ValueError, match="frame memory has .* values, its record capacity"):
        st.set_state(bad)
    bad = state.copy()
    bad.history[2] = bad.history[0] + 1           # more entries than the record holds
    with pytest.raises(ValueError, match="record count"):
        st.set_state(bad)
    early = state.copy()
    early.tau = 0.1
    with pytest.raises(ValueError, match=r"frame memory belongs to tau=0.2"):
        st.set_state(early)
    other = StringModel(4, ThreeParameter(20.0, 0.5, 1.0), excitation=Constant(0.3))
    with pytest.raises(ValueError, match="'frame': 'material'"):
        Stepper(other, [0.005], backend="numpy").set_state(state)


@pytest.mark.slow
def test_adaptive_method_controls_the_error_of_the_memory(monkeypatch):
    """Integral law, k3 = 100, c = 0.3, tau <= 1 (the moments live outside the state vector): the
    adaptive method's error against a Richardson-extrapolated fine fixed-step run (its own error
    ~1e-12) falls with the tolerance, by 4.8 and 4.2 per decade (measured 3.5e-8, 7.2e-9, 1.7e-9
    for rtol 1e-7, 1e-8, 1e-9); with the memory left out of the error estimate it stalls (1.7e-7,
    5.5e-8, 2.1e-8: 12 times worse at rtol = 1e-9)."""
    def run(**kw):
        model = StringModel(6, ThreeParameter(20.0, 0.5, 100.0), excitation=Constant(0.3), frame="material")
        st = Stepper(model, [0.01], **kw)
        st.advance_to(1.0)
        return st.y[:6]
    coarse, fine = run(max_step=2.5e-4, method="rk4"), run(max_step=1.25e-4, method="rk4")
    ref = (4.0 * fine - coarse) / 3.0

    def errors():
        return [float(np.abs(run(method="adaptive", rtol=r, atol=1e-13, max_step=0.02) - ref).max()
                      / np.abs(ref).max()) for r in (1e-7, 1e-8, 1e-9)]
    with_memory = errors()
    assert with_memory[0] / with_memory[1] > 3.0 and with_memory[1] / with_memory[2] > 3.0, with_memory
    assert with_memory[2] < 5e-9, with_memory
    monkeypatch.setattr(StringModel, "memory_values", lambda self, history: np.zeros(0))
    without = errors()
    assert without[2] > 5.0 * with_memory[2], f"memory estimate changes nothing: {with_memory} vs {without}"


@pytest.mark.parametrize("law", [HereditaryKernel(20.0, three_parameter_relaxation(0.5, 10.0))], ids=["kernel"])
def test_laws_without_internal_variables_are_refused_naming_frame(law):
    with pytest.raises(ValueError, match="frame='material' needs a law with internal-variable form"):
        StringModel(4, law, frame="material")


@pytest.mark.parametrize("backend", BACKENDS)
def test_the_elastic_law_is_the_same_in_both_frames(backend):
    exc = Constant(0.4)
    runs = [simulate(StringModel(6, Elastic(20.0), excitation=exc, frame=frame), [0.01], None, [0.0, 0.5],
                     warn=False, backend=backend).f for frame in ("spatial", "material")]
    assert np.array_equal(runs[0], runs[1]), "the elastic law has no memory: both frames are one model"
    assert StringModel(6, Elastic(20.0), frame="material").signature()["frame"] == "material"


@pytest.mark.parametrize("kwargs, pattern", [
    ({"frame": "lagrangian"}, r"frame must be one of \('spatial', 'material'\), got 'lagrangian'"),
    ({"frame": "spatial", "inflow_strain": 0.01}, r"inflow_strain=0.01 .* with frame='spatial' it must be 0"),
    ({"frame": "material", "inflow_strain": float("nan")}, "inflow_strain must be a finite real number"),
    ({"frame": "material", "track_dissipation": True}, "track_dissipation=True is for frame='spatial'"),
])
def test_bad_frame_arguments_are_named(kwargs, pattern):
    with pytest.raises(ValueError, match=pattern):
        StringModel(4, ThreeParameter(20.0, 0.5, 10.0), **kwargs)


def test_rk4_step_beyond_the_stability_of_int_z2_is_refused():
    """The differential law's int z^2 relaxes at 2 lam: RK4 needs 2 lam_max d <= 2.785. Without the
    check a step of lam d = 1.6 (stable for the moments) lets int z^2 grow x1.8 per step while the
    motion stays right (measured: 1e105 after 450 steps), so W would be garbage."""
    model = StringModel(4, PronyDifferential(20.0, [0.3, 0.2], [2.0, 400.0]), frame="material")
    with pytest.raises(ValueError, match=r"max_step=0.004 is beyond RK4's stability .* allowed range \(0, 0.00348"):
        Stepper(model, [0.01], method="rk4", max_step=4e-3)
    Stepper(model, [0.01], method="rk4", max_step=3e-3)
    Stepper(model, [0.01], method="etdrk4", max_step=4e-3)      # int z^2 is in the linear part
    spatial = StringModel(4, PronyDifferential(20.0, [0.3, 0.2], [2.0, 400.0]))
    Stepper(spatial, [0.01], method="rk4", max_step=4e-3)       # rate lam only: RK4 is stable


@pytest.mark.parametrize("backend", BACKENDS)
def test_negative_speed_is_refused_naming_c(backend):
    """c = 0.1 + 0.3 sin(5 tau) turns negative at tau = 0.696: both backends stop at the first
    stage that sees it (the step ending at tau = 0.7), keep the state before it and name c, tau."""
    model = StringModel(4, ThreeParameter(20.0, 0.5, 10.0), excitation=Harmonic(b0=0.1, b1=0.3, Omega0=5.0),
                        frame="material")
    st = Stepper(model, [0.01], max_step=1e-2, backend=backend)
    with pytest.raises(ValueError, match=r"c >= 0 \(allowed range \[0, 1\)\), got c=-0\.0052.* at tau=0\.7"):
        st.advance_to(1.0)
    assert abs(st.tau - 0.69) < 1e-12 and np.all(np.isfinite(st.y)), st.tau
