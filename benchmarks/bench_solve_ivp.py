"""This solver against a plain scipy solve_ivp implementation of the same equations at equal
accuracy (issue: solver core, benchmark 3), on the numpy backend and on the compiled kernel.

Fig. 4 case (k1 = 20, k2 = 0.5, k3 = 1000, c = 0.2, f1(0) = 0.01), N = 4, tau in [0, 10],
accuracy target: max |f_n(tau) - f_ref| <= 1e-6 over n = 1..4 and 201 output times. The reference
is DOP853 at rtol 1e-13 on the same equations (the differential form of the three-parameter law,
which is exact for its kernel; the integral law converges to it as d -> 0).

Baseline: the textbook implementation, an ODE right-hand side with the internal variable z at
the quadrature nodes (z' = k3 (e - z)), handed to solve_ivp; each method at the loosest rtol
(atol = 1e-2 rtol) that meets the target. This solver: each scheme at the largest step that meets
it, on each backend. Reported: best-of-3 wall time and the ratio baseline / this solver.

Run:  python benchmarks/bench_solve_ivp.py
"""

import sys
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import best_time  # noqa: E402

from viscostring.core.basis import SineBasis  # noqa: E402
from viscostring.core.excitation import Constant  # noqa: E402
from viscostring.core.integrate import simulate  # noqa: E402
from viscostring.core.materials import make_material  # noqa: E402
from viscostring.core.model import StringModel  # noqa: E402
from viscostring.core.parameters import NondimensionalParameters  # noqa: E402

N, K1, K2, K3, C = 4, 20.0, 0.5, 1000.0, 0.2
TAU = np.linspace(0.0, 10.0, 201)
TARGET = 1e-6


def plain_rhs():
    b = SineBasis(N)
    Cm, P, G, K = b.slope_matrix, b.projection_matrix, b.G, b.K

    def rhs(t, y):
        f, g, z = y[:N], y[N:2 * N], y[2 * N:]
        vx = Cm @ f
        e = 0.5 * vx * vx
        s = K1 ** 2 * e - K1 ** 2 * K2 * z
        acc = P @ (s * vx) - 2 * C * G @ g - (1 - C * C) * K * f
        return np.concatenate([g, acc, K3 * (e - z)])
    y0 = np.zeros(2 * N + Cm.shape[0])
    y0[0] = 0.01
    return rhs, y0


def baseline(method, rtol):
    rhs, y0 = plain_rhs()
    sol = solve_ivp(rhs, (TAU[0], TAU[-1]), y0, method=method, t_eval=TAU, rtol=rtol, atol=1e-2 * rtol)
    return sol.y[:N].T


def ours(kind, scheme, method, d, backend="numpy"):
    model = StringModel(N, make_material(kind, NondimensionalParameters(K1, K2, K3), scheme=scheme),
                        excitation=Constant(C))
    return simulate(model, [0.01], None, TAU, max_step=d, method=method, warn=False, backend=backend).f


def cheapest(candidates, ref, repeats=3):
    """First candidate (ordered cheapest first) meeting the target: (label, time, error)."""
    for label, fn in candidates:
        err = np.abs(fn() - ref).max()
        if err <= TARGET:
            wall, _ = best_time(fn, repeats)
            return label, wall, err
    return None


RTOLS = (1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9)
STEPS = (0.04, 0.02, 0.01, 0.007, 0.005, 0.0035, 0.0025, 0.0015, 0.001, 5e-4, 2.5e-4)
SCHEMES = (("integral, linear scheme, RK4", "three-parameter", "linear", "rk4"),
           ("integral, Lee-Rogers, RK4", "three-parameter", "lee-rogers", "rk4"),
           ("differential, ETDRK4", "three-parameter-differential", "lee-rogers", "etdrk4"))


def solve_ivp_rows(ref, methods=("RK45", "DOP853", "LSODA", "BDF")):
    """[(name, (setting, wall, error) or None)] of each solve_ivp method at the target."""
    return [("solve_ivp " + m, cheapest([(f"rtol={r:g}", lambda r=r, m=m: baseline(m, r)) for r in RTOLS], ref))
            for m in methods]


def viscostring_rows(ref, backend, repeats=3):
    """[(name, (setting, wall, error) or None)] of each of this solver's schemes at the target."""
    return [(f"viscostring {backend} {label}", cheapest(
        [(f"d={d:g}", lambda d=d, k=kind, s=scheme, m=method: ours(k, s, m, d, backend)) for d in STEPS], ref,
        repeats)) for label, kind, scheme, method in SCHEMES]


def print_rows(rows):
    print(f"\n{'solver':50s} {'setting':>12s} {'error':>10s} {'wall [s]':>10s}")
    for name, res in rows:
        if res is None:
            print(f"{name:50s} {'-':>12s} {'not met':>10s}")
        else:
            print(f"{name:50s} {res[0]:>12s} {res[2]:10.2e} {res[1]:10.4f}")


def main():
    from viscostring.core import kernel
    print("reference: DOP853 rtol=1e-13 ...", flush=True)
    ref = baseline("DOP853", 1e-13)
    rows = solve_ivp_rows(ref) + viscostring_rows(ref, "numpy")
    if kernel.available():
        rows += viscostring_rows(ref, "c", repeats=7)
    print_rows(rows)
    print()
    for backend in ("numpy", "c"):
        ours_rows = [r[1][1] for r in rows if r[0].startswith(f"viscostring {backend}") and r[1]]
        if not ours_rows:
            continue
        for name, res in rows:
            if name.startswith("solve_ivp") and res:
                print(f"{name:20s} / fastest viscostring ({backend}): {res[1] / min(ours_rows):7.1f}x")


if __name__ == "__main__":
    main()
