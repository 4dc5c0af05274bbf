"""Cost of the truncation-error estimate against one RK4 step (issue 11: at most a few percent).

Fig. 4 parameters (k1 = 20, k2 = 0.5, k3 = 1000, c = 0.2), local and span-averaged strain, the
automatic step. Times (best of 5 repeats of 200 calls) one RK4 step and one
``TruncationMonitor.observe`` (end stresses and the estimate), and prints their ratio, and the
counted-flop ratio of the estimate (``truncation.estimate_flops``) to an RK4 step of the
matrix-vector products (4 stages of C f, P (s V_x) and G f': 2 (M+1) N + 2 (M+1) N + 2 N^2 flops
each for the local strain, 2 N^2 for the averaged one). In numpy both are dominated by the
per-call overhead (microseconds per numpy call) at these sizes; the flop ratio is what a compiled
kernel sees.

Run:  python benchmarks/bench_truncation.py
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import best_time  # noqa: E402

from viscostring.core.excitation import Constant  # noqa: E402
from viscostring.core.integrate import Stepper  # noqa: E402
from viscostring.core.materials import ThreeParameter  # noqa: E402
from viscostring.core.model import StringModel  # noqa: E402
from viscostring.core.truncation import TruncationMonitor, estimate_flops  # noqa: E402

MODES = (12, 16, 32, 64)
CALLS = 200


def rk4_flops(model):
    n, m1 = model.n_modes, model.basis.x.size
    per_stage = 2 * n * n + (4 * m1 * n if model.local else 2 * n)
    return 4 * per_stage


def measure(n, strain):
    model = StringModel(n, ThreeParameter(20.0, 0.5, 1000.0), strain=strain, excitation=Constant(0.2))
    st = Stepper(model, [0.01])
    st.advance_to(1.0)                      # a developed tail
    monitor = TruncationMonitor(n)
    monitor.observe(st)
    d = st.max_step

    def steps():
        for _ in range(CALLS):
            st._rk4(st.tau, st.y, st.history, st.e_ref, d)

    def estimates():
        for _ in range(CALLS):
            monitor.observe(st)

    t_step, _ = best_time(steps, 5)
    t_est, _ = best_time(estimates, 5)
    return t_step / CALLS, t_est / CALLS, estimate_flops(n) / rk4_flops(model)


def main():
    print(f"{'strain':>9s} {'N':>4s} {'RK4 step [us]':>14s} {'estimate [us]':>14s} {'time ratio':>11s} "
          f"{'flop ratio':>11s}")
    for strain in ("local", "averaged"):
        for n in MODES:
            t_step, t_est, flops = measure(n, strain)
            print(f"{strain:>9s} {n:4d} {1e6 * t_step:14.1f} {1e6 * t_est:14.1f} {t_est / t_step:11.2f} "
                  f"{flops:11.3f}", flush=True)


if __name__ == "__main__":
    main()
