"""Galerkin solver against the independent finite-difference reference (docs/model.md sections 2-4).

Tolerance. The reference is Richardson-extrapolated on J = 256 and 512 (grid error ~1e-10, see
viscostring.reference.solver). For c != 0 the PDE forces V_xx != 0 at the ends, so the sine series
converges algebraically, like N^-3: the Galerkin truncation error at N = 32 is estimated from the
N = 16 and N = 32 solutions as |f16 - f32| / (2^3 - 1), and the measured error must lie within
twice that estimate plus the reference error; it must also fall with N at close to third order.
"""

import numpy as np
import pytest

from viscostring.core.excitation import Constant, Harmonic
from viscostring.core.integrate import simulate
from viscostring.core.materials import make_material
from viscostring.core.model import StringModel
from viscostring.core.parameters import NondimensionalParameters
from viscostring.reference.solver import solve_reference_extrapolated

pytestmark = pytest.mark.slow       # long runs: left out of the fast lane (-m 'not slow')

FIG4 = NondimensionalParameters(k1=20.0, k2=0.5, k3=1000.0)
TAU = np.linspace(0.0, 3.0, 31)
REFERENCE_ERROR = 1e-9
CASES = {
    "fig4": Constant(0.2),
    "varying": Harmonic(b0=0.3, b1=0.1, Omega0=5.0, nu=0.1, Omega_f=7.0),
}
#: (material, hereditary scheme, time method, step): the step keeps the time error below 1e-8.
LAWS = [
    ("three-parameter", "linear", "rk4", 1e-3),
    ("three-parameter", "lee-rogers", "rk4", 2.5e-4),
    ("three-parameter-differential", "lee-rogers", "etdrk4", 1e-3),
]


@pytest.fixture(scope="module", params=sorted(CASES))
def case(request):
    exc = CASES[request.param]
    ref = solve_reference_extrapolated(FIG4.k1, FIG4.k2, FIG4.k3, [0.01], [0.0], TAU, excitation=exc,
                                       n_intervals=256, n_out=4)
    return request.param, exc, ref.f


def galerkin(n, exc, kind="three-parameter", scheme="linear", method="rk4", d=1e-3, backend="numpy"):
    model = StringModel(n, make_material(kind, FIG4, scheme=scheme), excitation=exc)
    return simulate(model, [0.01], None, TAU, max_step=d, method=method, warn=False, backend=backend).f[:, :4]


@pytest.mark.parametrize("kind, scheme, method, d", LAWS)
def test_galerkin_matches_reference(case, kind, scheme, method, d, backend):
    name, exc, ref = case
    f16 = galerkin(16, exc, kind, scheme, method, d, backend)
    f32 = galerkin(32, exc, kind, scheme, method, d, backend)
    err16 = np.abs(f16 - ref).max()
    err32 = np.abs(f32 - ref).max()
    estimate = np.abs(f16 - f32).max() / 7.0
    assert err32 <= 2.0 * estimate + REFERENCE_ERROR, (
        f"{name}/{kind}/{scheme}: error {err32:.2e} at N=32 beyond twice the truncation estimate {estimate:.2e}")
    assert err16 / err32 > 5.0, f"{name}/{kind}: not converging with N: {err16:.2e} -> {err32:.2e}"
    # measured: 3.5e-8 (fig4) and 2.3e-7 (varying) of an amplitude 0.01
    assert err32 < 5e-7, f"{name}/{kind}: error {err32:.2e} at N=32"
