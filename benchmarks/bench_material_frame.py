"""Cost per step of the material-frame law against the spatial frame at N = 4, 16, 64, on numpy and
on the compiled kernel.

Fig. 4 material (k1 = 20, k2 = 0.5) with k3 = 1 so that the inflow record is in use
(c = 0.6: the first material leaves the span at tau = 1.7), local and span-averaged strain; the
integral law (linear rule) in RK4 and the differential law in ETDRK4; STEPS steps of d = 1e-3
from tau = 1.8, restored from the same saved state each time. The spatial and the material run
of one case are timed in turns (best of ROUNDS each), so the machine's load hits both alike; the
ratio material / spatial is the figure to read (the machine is shared). The material frame adds
per right-hand side the strain's cosine coefficients, the sine moments and the projection of the
moments (three O(N^2) matrix products) and the complex recursion or rates of 4(2N+1) moments per
term; per step one record entry and, per stage, one binary search of the record.

Run:  python benchmarks/bench_material_frame.py [--quick]
"""

import argparse
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import best_times_interleaved  # noqa: E402

from viscostring.core import kernel  # noqa: E402
from viscostring.core.excitation import Constant  # noqa: E402
from viscostring.core.integrate import Stepper  # noqa: E402
from viscostring.core.materials import ThreeParameter, ThreeParameterDifferential  # noqa: E402
from viscostring.core.model import StringModel  # noqa: E402

MODES = (4, 16, 64)
D, START = 1e-3, 1.8
#: Steps per timed run: numpy, kernel (the kernel is ~10-50x faster; more steps keep the timer
#: resolution and the per-call overhead out of the figure).
STEPS = {"numpy": 500, "c": 5000}
ROUNDS = 3
LAWS = (("integral/rk4", lambda: ThreeParameter(20.0, 0.5, 1.0), "rk4"),
        ("differential/etdrk4", lambda: ThreeParameterDifferential(20.0, 0.5, 1.0), "etdrk4"))


def timed_run(frame, make, method, n, strain, backend, steps):
    """A function that runs ``steps`` steps from the saved state at START (and the stepper)."""
    model = StringModel(n, make(), strain, Constant(0.6), frame=frame)
    st = Stepper(model, [0.005], max_step=D, method=method, backend=backend)
    st.advance_to(START)
    state = st.get_state()

    def go():
        st.set_state(state)
        st.advance_to(START + steps * D)
    return go


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="N = 4 and 16 only, one round")
    args = parser.parse_args(argv)
    modes = MODES[:2] if args.quick else MODES
    rounds = 1 if args.quick else ROUNDS
    backends = ["numpy"] + (["c"] if kernel.available() else [])
    if "c" not in backends:
        print(f"compiled kernel not available ({kernel.unavailable_reason()}): numpy only")
    print(f"load average (1, 5, 15 min): {', '.join(f'{x:.2f}' for x in os.getloadavg())} on "
          f"{os.cpu_count()} cores")
    print(f"{'backend':7s} {'law':20s} {'strain':9s} {'N':>3s} {'spatial [us]':>13s} {'material [us]':>14s} "
          f"{'ratio':>6s}")
    for backend in backends:
        steps = STEPS[backend]
        for label, make, method in LAWS:
            for strain in ("local", "averaged"):
                for n in modes:
                    runs = [timed_run(frame, make, method, n, strain, backend, steps)
                            for frame in ("spatial", "material")]
                    (sp, ma), _ = best_times_interleaved(runs, rounds)
                    sp, ma = sp / steps, ma / steps
                    print(f"{backend:7s} {label:20s} {strain:9s} {n:3d} {1e6 * sp:13.2f} {1e6 * ma:14.2f} "
                          f"{ma / sp:6.2f}", flush=True)
    print(f"load average after: {', '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
