"""Nonlinear runs in the material frame: StringModel(frame="material") on both backends against
the independent finite-volume reference, converging as N and the reference grid are refined, and
both well apart from the spatial frame.

The reference runs on J = 32, 64, 128 cells (second order: its distance to the Galerkin solution
falls x4 per doubling, measured 2.85-4.0) and is Richardson-extrapolated from J = 64, 128 (its
error ~1e-8: the extrapolations from (32, 64) and (64, 128) differ by 0.5-3e-7 and the
extrapolated error falls ~x8 per doubling). The Galerkin error must fall by more than 2 per
doubling of N (measured 4.5-30) and at N = 32 be below 1.5e-7 (1.5e-5 of the amplitude; measured
3.8e-8 - 1.0e-7) and five times below the difference between the frames (measured 6-770 times).
"""

from __future__ import annotations

import numpy as np
import pytest
from backends import BACKENDS

from viscostring.core.excitation import Constant, Harmonic
from viscostring.core.integrate import simulate
from viscostring.core.materials import ThreeParameter, ThreeParameterDifferential
from viscostring.core.model import StringModel
from viscostring.reference.material_frame import solve_frame_reference

pytestmark = pytest.mark.slow

#: name: (k3, excitation, f1(0), tau_end, strain). The k3 = 1 cases run past sigma = 1, so the
#: outflow trace uses the inflow record; c = 0.5 at f1 = 0.01 is near the steepening regime.
CASES = {
    "fig4-c0.2": (1000.0, Constant(0.2), 0.01, 1.5, "local"),
    "fig4-c0.5": (1000.0, Constant(0.5), 0.01, 1.0, "local"),
    "k3=1-c0.4": (1.0, Constant(0.4), 0.005, 3.2, "local"),
    "k3=1-c0.4-averaged": (1.0, Constant(0.4), 0.005, 3.2, "averaged"),
    "varying-speed-and-tension": (1000.0, Harmonic(b0=0.3, b1=0.1, Omega0=5.0, nu=0.1, Omega_f=7.0),
                                  0.01, 1.5, "local"),
}
ERROR_BOUND = 1.5e-7
STEP = 1e-3
GRIDS = (32, 64, 128)
#: Least ratio of the distances to the reference on grids J and 2J (second order: 4; measured
#: >= 2.85 where the Galerkin error, ~1e-7, starts to show at J = 128).
GRID_RATIO = 2.5


@pytest.fixture(scope="module", params=sorted(CASES))
def case(request):
    k3, exc, a, tau_end, strain = CASES[request.param]
    tau = np.linspace(0.0, tau_end, int(round(10 * tau_end)) + 1)
    grids = {J: solve_frame_reference(20.0, [0.5], [k3], [a], [0.0], tau, excitation=exc, strain=strain,
                                      n_intervals=J, n_out=4, atol=1e-11).f for J in GRIDS}
    ref = (4.0 * grids[128] - grids[64]) / 3.0          # Richardson from J = 64, 128
    return request.param, k3, exc, a, tau, strain, grids, ref


def _galerkin(law, n, exc, a, tau, strain, method, backend, frame="material"):
    model = StringModel(n, law, strain, exc, frame=frame)
    res = simulate(model, [a], None, tau, max_step=STEP, method=method, warn=False, backend=backend)
    assert res.backend == backend
    return res.f[:, :4]


@pytest.mark.parametrize("backend", BACKENDS)
def test_galerkin_material_frame_converges_to_the_reference(case, backend):
    name, k3, exc, a, tau, strain, grids, ref = case
    runs = {n: _galerkin(ThreeParameterDifferential(20.0, 0.5, k3), n, exc, a, tau, strain, "etdrk4", backend)
            for n in (8, 16, 32)}
    errors = [np.abs(runs[n] - ref).max() for n in (8, 16, 32)]
    assert errors[0] / errors[1] > 2.0 and errors[1] / errors[2] > 2.0, (
        f"{name}/{backend}: errors {errors} for N = 8, 16, 32 do not converge")
    assert errors[2] < ERROR_BOUND, f"{name}/{backend}: error {errors[2]:.2e} at N = 32"
    distances = [np.abs(runs[32] - grids[J]).max() for J in GRIDS]
    assert all(d0 / d1 > GRID_RATIO for d0, d1 in zip(distances, distances[1:])), (
        f"{name}/{backend}: the reference on J = {GRIDS} approaches N = 32 by {distances}")
    spatial = _galerkin(ThreeParameterDifferential(20.0, 0.5, k3), 32, exc, a, tau, strain, "etdrk4", backend,
                        frame="spatial")
    frame_gap = np.abs(spatial - ref).max()
    assert errors[2] < frame_gap / 5.0, (
        f"{name}/{backend}: material-frame error {errors[2]:.2e} not well below the frame difference {frame_gap:.2e}")


@pytest.mark.parametrize("backend", BACKENDS)
def test_integral_law_agrees_with_the_differential_law(case, backend):
    """The recursion along the characteristics (integral law, linear rule, RK4) against the
    reference, at N = 32: the same bound (its time error at d = 1e-3 is ~3e-9)."""
    name, k3, exc, a, tau, strain, _, ref = case
    err = np.abs(_galerkin(ThreeParameter(20.0, 0.5, k3), 32, exc, a, tau, strain, "rk4", backend) - ref).max()
    assert err < ERROR_BOUND, f"{name}/{backend}: integral-law error {err:.2e} at N = 32"
