"""History independence of the hereditary integral (issue: solver core, benchmark 1).

Three-parameter integral law with the exact O(1) recursion against the paper's literal
full-history Lee-Rogers sum (HereditaryKernel with the same kernel: O(R) per step, O(R^2) per
run), N = 4, Fig. 4 parameters, the same step d = 0.01, tau in [0, 10] and [0, 100]; the recursion
on the numpy backend and on the compiled kernel (the full sum is numpy-only).
Prints wall time and peak traced memory and the [0,100]/[0,10] ratios (targets for the recursion:
time ratio within 10 % of 10, memory flat).

Run:  python benchmarks/bench_history.py
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import best_time, peak_memory  # noqa: E402

from viscostring.core.excitation import Constant  # noqa: E402
from viscostring.core.integrate import Stepper  # noqa: E402
from viscostring.core.materials import HereditaryKernel, ThreeParameter, three_parameter_relaxation  # noqa: E402
from viscostring.core.model import StringModel  # noqa: E402

STEP = 0.01
SPANS = (10.0, 100.0)


def stepper(material_factory, backend):
    model = StringModel(4, material_factory(), excitation=Constant(0.2))
    return Stepper(model, [0.01], max_step=STEP, backend=backend)


def integrate_time(material_factory, backend, tau_end, repeats):
    """Best wall time of the integration alone (model and stepper built outside the clock, so a
    fixed set-up cost does not distort the ratio of a 0.05 s run to a 0.5 s run)."""
    best = float("inf")
    for _ in range(repeats):
        st = stepper(material_factory, backend)
        wall, _ = best_time(lambda: st.advance_to(tau_end), 1)
        best = min(best, wall)
    return best


def run(material_factory, backend, tau_end):
    st = stepper(material_factory, backend)
    st.advance_to(tau_end)
    return st


#: name -> (material factory, backend, repeats)
LAWS = {
    "recursion (O(1)/step), numpy": (lambda: ThreeParameter(20.0, 0.5, 1000.0), "numpy", 7),
    "recursion (O(1)/step), kernel": (lambda: ThreeParameter(20.0, 0.5, 1000.0), "c", 31),
    "full history sum (paper)": (lambda: HereditaryKernel(20.0, three_parameter_relaxation(0.5, 1000.0)),
                                 "numpy", 1),
}


def main():
    from viscostring.core import kernel
    laws = {k: v for k, v in LAWS.items() if v[1] == "numpy" or kernel.available()}
    print(f"{'law':32s} {'tau_end':>8s} {'wall [s]':>10s} {'peak mem [kB]':>14s}")
    results = {}
    for name, (factory, backend, repeats) in laws.items():
        for tau_end in SPANS:
            wall = integrate_time(factory, backend, tau_end, repeats)
            mem = peak_memory(lambda: run(factory, backend, tau_end))
            results[name, tau_end] = (wall, mem)
            print(f"{name:32s} {tau_end:8.0f} {wall:10.4f} {mem / 1024:14.1f}", flush=True)
    print()
    for name in laws:
        (w1, m1), (w2, m2) = results[name, SPANS[0]], results[name, SPANS[1]]
        print(f"{name:32s} time ratio [0,100]/[0,10] = {w2 / w1:6.2f}   memory ratio = {m2 / m1:6.2f}")
    rec = results["recursion (O(1)/step), numpy", SPANS[1]][0]
    full = results["full history sum (paper)", SPANS[1]][0]
    print(f"\nfull-history sum / numpy recursion on [0,100]: {full / rec:.1f}x slower")


if __name__ == "__main__":
    main()
