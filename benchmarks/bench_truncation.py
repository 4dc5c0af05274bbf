"""Cost of the truncation-error estimate against a step (issue 11: at most a few percent of a step in C).

Fig. 4 parameters (k1 = 20, k2 = 0.5, k3 = 1000, c = 0.2), local and span-averaged strain, the
automatic step, N = 12, 16, 32, 64.

Compiled kernel (the figures that count): the cost of one step (one vs_advance call over many
steps) against the cost of one monitor update (vs_end_stress + vs_trunc_update, through ctypes,
minus the ctypes cost of the same call on a 1-mode basis); the update comes every
ceil(0.1 / d) steps inside long advances and at every output, so its cost per step is
update / (steps per update) there. Also simulate with outputs every 0.02 in tau (an update at
every output) with the monitor against vs_run without it: the overhead a user sees.

numpy: one RK4 step against one ``TruncationMonitor.observe`` (both dominated by the per-call
overhead of ~20 numpy calls at these sizes), and the counted-flop ratio
(``truncation.estimate_flops`` against 4 stages of the products with the slope matrix, the
projection and G).

Run:  python benchmarks/bench_truncation.py
"""

import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import best_time, best_times_interleaved  # noqa: E402

from viscostring.core import kernel  # noqa: E402
from viscostring.core.excitation import Constant  # noqa: E402
from viscostring.core.integrate import TRUNCATION_INTERVAL, Stepper, simulate  # noqa: E402
from viscostring.core.materials import ThreeParameter  # noqa: E402
from viscostring.core.model import StringModel  # noqa: E402
from viscostring.core.truncation import TruncationMonitor, estimate_flops  # noqa: E402

MODES = (12, 16, 32, 64)
CALLS = 200
TAU_END = 20.0
ROUNDS = 5


def model(n, strain):
    return StringModel(n, ThreeParameter(20.0, 0.5, 1000.0), strain=strain, excitation=Constant(0.2))


def rk4_flops(m):
    n, m1 = m.n_modes, m.basis.x.size
    per_stage = 2 * n * n + (4 * m1 * n if m.local else 2 * n)
    return 4 * per_stage


def _ctypes_loop(fn, args, calls):
    """Seconds per call of a ctypes function with prepared arguments (best of ROUNDS)."""
    def go():
        for _ in range(calls):
            fn(*args)
    t, _ = best_time(go, ROUNDS)
    return t / calls


def measure_c(n, strain):
    """(seconds per step, seconds per update, steps per update, simulate time ratio) on the kernel.

    The step: one vs_advance call over STEPS steps (the ctypes call amortized). The update: the
    end stresses (vs_end_stress) and the estimate (vs_trunc_update) called through ctypes
    UPDATES times, minus the same number of calls of vs_trunc_update on a 1-mode basis (the
    ctypes cost of the same arguments, no work to speak of)."""
    import ctypes
    m = model(n, strain)
    st = Stepper(m, [0.01], backend="c", truncation=False)
    st.advance_to(1.0)
    d = st.max_step
    steps = max(200, int(2e5 / n))

    def advance():
        st.advance_to(st.tau + steps * d)
    t_adv, _ = best_time(advance, ROUNDS)
    per_step = t_adv / steps
    lib, ks = kernel.library(), st._kernel
    ks._sync_in(st)
    memory = np.zeros(kernel.TRUNC_MEMORY_SIZE)
    out = np.zeros(kernel.TRUNC_ESTIMATE_SIZE)
    sigma = np.zeros(2)
    f, g = np.ascontiguousarray(st.y[:n]), np.ascontiguousarray(st.y[n:2 * n])
    one = kernel._TruncBasis()
    lib.vs_trunc_basis_init(ctypes.addressof(one), 1)
    calls = 20000
    update = (ks._trunc_basis_address, memory.ctypes.data, 1.0, f.ctypes.data, g.ctypes.data, 0.2, 0.0, 1.0,
              0.0, 0.0, out.ctypes.data)
    baseline = (ctypes.addressof(one),) + update[1:]
    t_update = _ctypes_loop(lib.vs_trunc_update, update, calls)
    t_base = _ctypes_loop(lib.vs_trunc_update, baseline, calls)
    t_stress = _ctypes_loop(lib.vs_end_stress, (ks._model, ks._state_address, sigma.ctypes.data), calls)
    t_stress_base = _ctypes_loop(lib.vs_trunc_crossing, (memory.ctypes.data, out.ctypes.data, 1e-3,
                                                         ctypes.addressof(ctypes.c_int())), calls)
    per_update = max(t_update - t_base, 0.0) + max(t_stress - t_stress_base, 0.0)
    every = math.ceil(TRUNCATION_INTERVAL / d * (1.0 - 1e-9))
    tau = np.linspace(0.0, TAU_END, int(TAU_END / 0.02) + 1)
    (s_plain, s_mon), _ = best_times_interleaved(
        [lambda: _plain_run(m, tau), lambda: simulate(m, [0.01], tau_eval=tau, backend="c", warn=False)], ROUNDS)
    return per_step, per_update, every, s_mon / s_plain


def _plain_run(m, tau):
    """simulate's kernel path without the monitor (vs_run): the baseline of the overhead."""
    st = Stepper(m, [0.01], backend="c", truncation=False)
    f = np.empty((tau.size, m.n_modes))
    df = np.empty_like(f)
    st._kernel.run(st, np.ascontiguousarray(tau), f, df, {})
    return f


def measure_numpy(n, strain):
    m = model(n, strain)
    st = Stepper(m, [0.01], backend="numpy", truncation=False)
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
    return t_step / CALLS, t_est / CALLS, estimate_flops(n) / rk4_flops(m)


def main():
    if kernel.available():
        print("compiled kernel: cost of one step and of one monitor update (end stresses + estimate); "
              "simulate over tau in [0, 20] (outputs every 0.02) with the monitor / without it")
        print(f"{'strain':>9s} {'N':>4s} {'step [us]':>10s} {'update [us]':>12s} {'steps/upd':>8s} "
              f"{'update / step':>14s} {'overhead/step':>17s} {'simulate ratio':>15s}")
        for strain in ("local", "averaged"):
            for n in MODES:
                per_step, per_update, every, ratio = measure_c(n, strain)
                print(f"{strain:>9s} {n:4d} {1e6 * per_step:10.3f} {1e6 * per_update:12.3f} {every:8d} "
                      f"{per_update / per_step:14.3f} {per_update / (every * per_step):17.4f} {ratio:15.3f}",
                      flush=True)
    else:
        print(f"compiled kernel not available ({kernel.unavailable_reason()})")
    print("\nnumpy: one RK4 step against one TruncationMonitor.observe")
    print(f"{'strain':>9s} {'N':>4s} {'RK4 step [us]':>14s} {'estimate [us]':>14s} {'time ratio':>11s} "
          f"{'flop ratio':>11s}")
    for strain in ("local", "averaged"):
        for n in MODES:
            t_step, t_est, flops = measure_numpy(n, strain)
            print(f"{strain:>9s} {n:4d} {1e6 * t_step:14.1f} {1e6 * t_est:14.1f} {t_est / t_step:11.2f} "
                  f"{flops:11.3f}", flush=True)


if __name__ == "__main__":
    main()
