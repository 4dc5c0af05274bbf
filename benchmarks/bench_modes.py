"""Cost per RK4 step against the mode count N (issue: solver core, benchmark 2), on the numpy
backend and on the compiled kernel.

Fig. 4 parameters (k1 = 20, k2 = 0.5, k3 = 1000, c = 0.2), local strain, 2000 steps of
d = 1e-4 per measurement (best of 3; 7 on the kernel), for the integral law (recursion), the
differential law (M+1 internal variables) and the elastic law, all by RK4. The projection costs
O(N M) = O(N^2) flops per evaluation; at small N the fixed cost of the numpy calls dominates, so
the numpy ratio to N = 1 grows slowly until N ~ 32, while the kernel's grows like N^2.

Run:  python benchmarks/bench_modes.py
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import best_time  # noqa: E402

from viscostring.core.excitation import Constant  # noqa: E402
from viscostring.core.integrate import Stepper  # noqa: E402
from viscostring.core.materials import make_material  # noqa: E402
from viscostring.core.model import StringModel  # noqa: E402
from viscostring.core.parameters import NondimensionalParameters  # noqa: E402

MODES = (1, 2, 4, 8, 16, 32, 64)
STEPS = 2000
D = 1e-4
KINDS = ("three-parameter", "three-parameter-differential", "elastic")


def per_step(kind, n, backend):
    model = StringModel(n, make_material(kind, NondimensionalParameters(20.0, 0.5, 1000.0)), excitation=Constant(0.2))

    def go():
        st = Stepper(model, [0.01], max_step=D, method="rk4", backend=backend)
        st.advance_to(STEPS * D)
    wall, _ = best_time(go, 3 if backend == "numpy" else 7)
    return wall / STEPS


def main():
    from viscostring.core import kernel
    backends = ("numpy", "c") if kernel.available() else ("numpy",)
    for backend in backends:
        print(f"\nbackend {backend}, us per step")
        print(f"{'N':>4s} " + " ".join(f"{k:>30s}" for k in KINDS) + "   ratio to N=1 (integral law)")
        base = None
        for n in MODES:
            costs = [per_step(k, n, backend) for k in KINDS]
            base = base or costs[0]
            print(f"{n:4d} " + " ".join(f"{1e6 * c:30.2f}" for c in costs) + f"   {costs[0] / base:8.2f}", flush=True)


if __name__ == "__main__":
    main()
