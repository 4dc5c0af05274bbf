"""Cost per step of the material-frame law against the spatial frame at N = 4, 16, 64 (numpy).

Fig. 4 material (k1 = 20, k2 = 0.5) with k3 = 1 so that the inflow record is in use
(c = 0.6: the first material leaves the span at tau = 1.7), local and span-averaged strain; the
integral law (linear rule) in RK4 and the differential law in ETDRK4; 1000 steps of d = 1e-3
from tau = 1.8 (best of 3, the spatial run of the same case measured in the same loop).
The material frame adds per right-hand side the strain's cosine coefficients, the sine moments
(an O(N^2) matrix product each) and the complex recursion or rates of 4(2N+1) moments per term.

Run:  python benchmarks/bench_material_frame.py
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import best_time  # noqa: E402

from viscostring.core.excitation import Constant  # noqa: E402
from viscostring.core.integrate import Stepper  # noqa: E402
from viscostring.core.material_frame import MaterialFrameModel  # noqa: E402
from viscostring.core.materials import ThreeParameter, ThreeParameterDifferential  # noqa: E402
from viscostring.core.model import StringModel  # noqa: E402

MODES = (4, 16, 64)
STEPS, D, START = 1000, 1e-3, 1.8
LAWS = (("integral/rk4", lambda: ThreeParameter(20.0, 0.5, 1.0), "rk4"),
        ("differential/etdrk4", lambda: ThreeParameterDifferential(20.0, 0.5, 1.0), "etdrk4"))


def per_step(model_cls, make, method, n, strain):
    model = model_cls(n, make(), strain, Constant(0.6))
    st = Stepper(model, [0.005], max_step=D, method=method)
    st.advance_to(START)
    state = st.get_state()

    def go():
        st.set_state(state)
        st.advance_to(START + STEPS * D)
    wall, _ = best_time(go, 3)
    return wall / STEPS


def main():
    print(f"{'law':20s} {'strain':9s} {'N':>3s} {'spatial [us]':>13s} {'material [us]':>14s} {'ratio':>6s}")
    for label, make, method in LAWS:
        for strain in ("local", "averaged"):
            for n in MODES:
                sp = per_step(StringModel, make, method, n, strain)
                ma = per_step(MaterialFrameModel, make, method, n, strain)
                print(f"{label:20s} {strain:9s} {n:3d} {1e6 * sp:13.1f} {1e6 * ma:14.1f} {ma / sp:6.2f}",
                      flush=True)


if __name__ == "__main__":
    main()
