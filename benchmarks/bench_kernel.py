"""The compiled kernel against the numpy backend and against scipy's solve_ivp (issue 10, core).

1. The Fig. 4 case (k1 = 20, k2 = 0.5, k3 = 1000, c = 0.2, f1(0) = 0.01), tau in [0, 10] with 501
   output times, fixed step (each law's automatic step and default method; the Fig. 4 law is the
   three-parameter integral law): ``simulate`` on numpy and on the kernel, best of interleaved
   rounds, ratio numpy / kernel. Targets (integral law): >= 30x at N = 4, >= 5x at N = 16, not
   slower at N = 64. The results of the two backends are compared too (max relative difference).
2. At equal error (max |f - f_ref| <= 1e-6, N = 4, tau in [0, 10], 201 outputs, the comparison of
   bench_solve_ivp.py): the kernel's fastest scheme against each solve_ivp method.
The load average is printed before and after (the machine is shared: read the ratios).

Run:  python benchmarks/bench_kernel.py
"""

import os
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import best_times_interleaved  # noqa: E402
from bench_solve_ivp import baseline, print_rows, solve_ivp_rows, viscostring_rows  # noqa: E402

from viscostring.core import kernel  # noqa: E402
from viscostring.core.excitation import Constant  # noqa: E402
from viscostring.core.integrate import simulate  # noqa: E402
from viscostring.core.materials import make_material  # noqa: E402
from viscostring.core.model import StringModel  # noqa: E402
from viscostring.core.parameters import FIG4  # noqa: E402

TAU = np.linspace(0.0, 10.0, 501)
TARGETS = {4: 30.0, 16: 5.0, 64: 1.0}
LAWS = ("three-parameter", "three-parameter-differential", "elastic")


def run(kind, n, backend):
    model = StringModel(n, make_material(kind, FIG4), excitation=Constant(0.2))
    return simulate(model, [0.01], None, TAU, warn=False, backend=backend)


def backend_ratios():
    print(f"{'law':30s} {'N':>3s} {'steps':>6s} {'numpy [s]':>10s} {'kernel [s]':>11s} {'us/step np':>10s} "
          f"{'us/step C':>9s} {'ratio':>7s} {'target':>7s} {'max rel diff':>12s}")
    for kind in LAWS:
        for n, target in TARGETS.items():
            rounds = 3 if n < 64 else 2
            (t_np, t_c), (r_np, r_c) = best_times_interleaved(
                [lambda: run(kind, n, "numpy"), lambda: run(kind, n, "c")], rounds)
            diff = np.abs(r_c.f - r_np.f).max() / np.abs(r_np.f).max()
            steps = r_c.n_steps
            verdict = f"{target:6.0f}x" if kind == "three-parameter" else "-"
            print(f"{kind:30s} {n:3d} {steps:6d} {t_np:10.3f} {t_c:11.4f} {1e6 * t_np / steps:10.1f} "
                  f"{1e6 * t_c / steps:9.2f} {t_np / t_c:6.1f}x {verdict:>7s} {diff:12.1e}", flush=True)


def against_solve_ivp():
    print("\nreference: DOP853 rtol=1e-13 ...", flush=True)
    ref = baseline("DOP853", 1e-13)
    ivp = solve_ivp_rows(ref, ("LSODA", "BDF", "RK45"))
    ours = viscostring_rows(ref, "c", repeats=7)
    print_rows(ivp + ours)
    fastest = min(res[1] for _, res in ours if res)
    for name, res in ivp:
        if res:
            print(f"{name:20s} / fastest kernel scheme: {res[1] / fastest:7.1f}x")


def main():
    if not kernel.available():
        sys.exit(f"the compiled kernel is not available: {kernel.unavailable_reason()}")
    print(f"load average at start: {' '.join(f'{x:.2f}' for x in os.getloadavg())}\n", flush=True)
    backend_ratios()
    against_solve_ivp()
    print(f"\nload average at end: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
