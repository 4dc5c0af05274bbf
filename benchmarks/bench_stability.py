"""Stability-chart benchmark, measured in one run: a 100 x 100 Floquet chart with N = 8

1. serial, vectorized (points batched through numpy's stacked matmul), the reference;
2. serial, one point at a time (batch_size = 1): what the vectorization buys;
3. the same chart on a LocalCluster of ``--workers`` single-threaded workers (with and without
   the cluster start-up), checked bitwise equal to 1;
4. the brute-force alternative: a linear transient run per grid point with the solver core
   (StringModel, k1 = 0, RK4, max_step 0.01, tau = ``--tau``), its growth fitted from the
   envelope; timed on ``--brute`` points and extrapolated to the grid, with its growth rates
   compared against Floquet at those points.

    /work/venv/bin/python benchmarks/bench_stability.py [--grid 100] [--modes 8] [--workers 2]

Chart: speed fluctuation c = 0.3 + b1 sin(Omega0 tau), Omega0 in [2, 12], b1 in [0, 0.2].
Items 2 and 4 are timed on a sample and extrapolated (they would take minutes to hours).
Prints the load average: other work on the machine lowers the parallel speed-up.
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "fmu_src"))

from viscostring import stability as st  # noqa: E402
from viscostring.studies import stability_maps as ss  # noqa: E402
from viscostring.core.excitation import Harmonic  # noqa: E402


def chart_spec(grid: int, modes: int) -> st.ChartSpec:
    return st.ChartSpec(x="Omega0", x_values=np.linspace(2.0, 12.0, grid), y="b1",
                        y_values=np.linspace(0.0, 0.2, grid), fixed={"b0": 0.3}, n_modes=modes)


def one_at_a_time(spec: st.ChartSpec, n_points: int) -> tuple[float, int]:
    """Seconds for ``n_points`` grid points evaluated singly (evenly spread over the grid)."""
    pts = spec.point_arrays(np.arange(spec.shape[0]))
    idx = np.linspace(0, pts["b0"].size - 1, n_points).astype(int)
    t0 = time.perf_counter()
    for i in idx:
        batch = st.monodromy_batch(spec.n_modes, batch_size=1, **{k: pts[k][i] for k in st.PARAMETERS})
        st.summarize(batch)
    return time.perf_counter() - t0, idx.size


def brute_force(spec: st.ChartSpec, chart: st.Chart, n_points: int, tau_end: float):
    """Transient runs with the solver core at points spread over the chart (half inside tongues)."""
    from viscostring.core.integrate import simulate
    from viscostring.core.materials import make_material
    from viscostring.core.model import StringModel
    from viscostring.core.parameters import NondimensionalParameters

    unstable = np.flatnonzero(chart["unstable"].ravel())
    stable = np.flatnonzero(~chart["unstable"].ravel())
    rng = np.random.default_rng(0)
    pick = np.concatenate([rng.choice(unstable, n_points // 2, replace=False),
                           rng.choice(stable, n_points - n_points // 2, replace=False)])
    pts = spec.point_arrays(np.arange(spec.shape[0]))
    material = make_material("elastic", NondimensionalParameters(0.0))
    rows, total = [], 0.0
    for i in pick:
        ex = Harmonic(**{k: float(pts[k][i]) for k in st.PARAMETERS})
        T = float(chart["period"].ravel()[i])
        n_per = int(math.ceil(tau_end / T))
        tau = np.linspace(0.0, n_per * T, n_per * 16 + 1)
        f0 = np.zeros(spec.n_modes)
        f0[0] = 1e-3
        t0 = time.perf_counter()
        res = simulate(StringModel(spec.n_modes, material, excitation=ex), f0, np.zeros(spec.n_modes), tau,
                       max_step=0.01, method="rk4", warn=False)
        total += time.perf_counter() - t0
        amp = st.modal_amplitude(res.f, res.df)
        g = st.fit_growth_rate(tau, amp, T, window=(tau[-1] / 2, tau[-1]))
        rows.append((float(pts["Omega0"][i]), float(pts["b1"][i]), g, float(chart["growth_rate"].ravel()[i])))
    return total, rows


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--grid", type=int, default=100)
    p.add_argument("--modes", type=int, default=8)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--single", type=int, default=300, help="points timed one at a time")
    p.add_argument("--brute", type=int, default=6, help="points timed as transient runs")
    p.add_argument("--tau", type=float, default=200.0, help="transient horizon (growth >= 0.01 shows e^2)")
    a = p.parse_args(argv)
    logging.getLogger("distributed").setLevel(logging.WARNING)
    spec = chart_spec(a.grid, a.modes)
    n = a.grid * a.grid
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; chart {a.grid} x {a.grid}, "
          f"N = {a.modes}, {n} points")

    t0 = time.perf_counter()
    srun = ss.run_chart(spec, scheduler="serial")
    serial, t_serial, cpu_serial = srun.chart, time.perf_counter() - t0, srun.task_cpu_time
    steps = serial["steps"]
    print(f"1. serial vectorized:          {t_serial:8.2f} s  (CPU {cpu_serial:.2f} s; {1e3 * t_serial / n:.3f} ms/point, "
          f"Magnus steps per period {steps.min()}-{steps.max()}, mean {steps.mean():.0f}; "
          f"{int(serial['unstable'].sum())} unstable points)")

    t_one, k = one_at_a_time(spec, a.single)
    t_one_full = t_one / k * n
    print(f"2. serial, one point at a time: {t_one_full:8.2f} s  (extrapolated from {k} points, "
          f"{1e3 * t_one / k:.2f} ms/point)   vectorized speed-up {t_one_full / t_serial:.1f}x")

    run = ss.run_chart(spec, n_workers=a.workers)
    same = all(np.array_equal(run.chart[f], serial[f], equal_nan=True) for f in st.CHART_FIELDS)
    print(f"3. LocalCluster, {run.n_workers} workers:   {run.wall_time:8.2f} s wall "
          f"({run.compute_time:.2f} s without start-up; {run.n_tasks} tasks)   speed-up vs serial "
          f"{t_serial / run.wall_time:.2f}x wall, {t_serial / run.compute_time:.2f}x compute; "
          f"bitwise equal to serial: {same}")
    print(f"   task CPU {run.task_cpu_time:.2f} s (serial {cpu_serial:.2f} s): parallelism obtained "
          f"{run.task_cpu_time / run.compute_time:.2f} of {run.n_workers} workers; "
          f"CPU-bound speed-up on idle cores {cpu_serial / (run.task_cpu_time / run.n_workers):.2f}x")

    t_brute, rows = brute_force(spec, serial, a.brute, a.tau)
    t_brute_full = t_brute / len(rows) * n
    print(f"4. brute force (transients):   {t_brute_full:8.0f} s  = {t_brute_full / 3600:.1f} h "
          f"(extrapolated from {len(rows)} runs of tau = {a.tau:g}, {t_brute / len(rows):.2f} s each)   "
          f"Floquet speed-up {t_brute_full / t_serial:.0f}x serial, {t_brute_full / run.compute_time:.0f}x cluster")
    for om, b1, g_t, g_f in rows:
        print(f"     Omega0 = {om:6.3f}, b1 = {b1:.4f}: transient growth {g_t:+.5f}, Floquet {g_f:.5f}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
