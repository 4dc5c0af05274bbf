"""The automatic step of each method: error against a converged reference (issue 10, material-2 path).

Fig. 4 case (k1 = 20, k2 = 0.5, c = 0.2, f1(0) = 0.01), tau in [0, 10], 501 outputs, N = 4, 8, 16,
k3 = 100, 1000, 1e4. Reference: the differential law by RK4 at a step 16x below the integral
law's automatic step and at most 0.2 / k3 (checked against half that step). Error: max |f - f_ref|
over all modes and outputs, relative to max |f_ref|. Rows: the integral law (linear rule) and the
differential law by RK4 at their automatic steps, and the differential law by ETDRK4 at
lam d = 0.5, 1, 1.5, 2 (capped by the accuracy step); "auto" marks the automatic ETDRK4 step.
Runs on the compiled kernel when it is built (the same numbers as numpy to round-off).

Run:  python benchmarks/bench_default_step.py
"""

import numpy as np

from viscostring.core.excitation import Constant
from viscostring.core.integrate import ETD_STIFF_FACTOR, default_max_step, simulate
from viscostring.core.materials import make_material
from viscostring.core.model import StringModel
from viscostring.core.parameters import NondimensionalParameters

TAU = np.linspace(0.0, 10.0, 501)
LAM_D = (0.5, 1.0, 1.5, 2.0)


def error(kind, nd, n, method, d, ref):
    model = StringModel(n, make_material(kind, nd), excitation=Constant(0.2))
    f = simulate(model, [0.01], None, TAU, method=method, max_step=d, warn=False).f
    return np.abs(f - ref).max() / np.abs(ref).max()


def main():
    print(f"{'k3':>6s} {'N':>3s} {'ref check':>9s} {'integral':>9s} {'RK4 diff':>9s} |"
          + "".join(f" {'lam d=' + format(c, 'g'):>10s}" for c in LAM_D) + f" | {'auto lam d':>10s}")
    for k3 in (100.0, 1000.0, 1e4):
        nd = NondimensionalParameters(20.0, 0.5, k3)
        for n in (4, 8, 16):
            diff = StringModel(n, make_material("three-parameter-differential", nd), excitation=Constant(0.2))
            acc = default_max_step(StringModel(n, make_material("three-parameter", nd)))
            ref_model = lambda: StringModel(n, make_material("three-parameter-differential", nd),  # noqa: E731
                                            excitation=Constant(0.2))
            ref = simulate(ref_model(), [0.01], None, TAU, method="rk4", max_step=min(acc / 16, 0.2 / k3),
                           warn=False).f
            ref2 = simulate(ref_model(), [0.01], None, TAU, method="rk4", max_step=min(acc / 32, 0.1 / k3),
                            warn=False).f
            check = np.abs(ref - ref2).max() / np.abs(ref).max()
            e_int = error("three-parameter", nd, n, None, None, ref)
            e_rk4 = error("three-parameter-differential", nd, n, "rk4", None, ref)
            cells = [error("three-parameter-differential", nd, n, "etdrk4", min(acc, c / k3), ref) for c in LAM_D]
            auto = default_max_step(diff) * k3
            print(f"{k3:6g} {n:3d} {check:9.1e} {e_int:9.1e} {e_rk4:9.1e} |"
                  + "".join(f" {e:10.1e}" for e in cells) + f" | {auto:10.2f}", flush=True)
    print(f"\nETDRK4 automatic step: min(accuracy step, {ETD_STIFF_FACTOR:g} / lam_max); RK4 on the "
          f"differential law: min(accuracy step, 0.5 / lam_max).")


if __name__ == "__main__":
    main()
