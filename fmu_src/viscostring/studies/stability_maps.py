"""Stability studies above the physics line: charts on the studies' TaskRunner, nonlinear saturation runs, the paper's Figs. 9-10.

The numbers come from :mod:`viscostring.stability` (linear Floquet theory) and from the
nonlinear solver (:mod:`viscostring.core.model`, :mod:`viscostring.core.integrate`); this module only
distributes and measures. Tables and plots: ``stability_output``; on the command line:

    viscostring stability chart --x Omega0 --x-range 2 12 --y b1 --y-range 0 0.2 \\
        --fixed b0=0.3 --modes 8 --grid 100 100 --out out/stability
    viscostring stability paper --out out/stability
    viscostring stability saturation --out out/stability
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from .. import stability as st
from ..core.excitation import Harmonic
from .tasks import TaskRunner, check_retries

# --------------------------------------------------------------------------------------------
# Charts on Dask
# --------------------------------------------------------------------------------------------


class ChartTaskError(RuntimeError):
    """Some row chunks of a chart failed after all retries; ``partial`` holds the rest (NaN rows)."""

    def __init__(self, failures, partial):
        self.failures = failures
        self.partial = partial
        lines = "; ".join(f"rows {f['rows'][0]}-{f['rows'][-1]}: {f['error']}" for f in failures)
        super().__init__(f"{len(failures)} chart task(s) failed after retries: {lines}")


@dataclass
class ChartRun:
    """A chart with its execution record.

    Attributes
    ----------
    chart : stability.Chart
    wall_time : float
        Seconds including cluster start-up.
    compute_time : float
        Seconds from the first submission to the last result.
    n_tasks, n_workers : int
    task_cpu_time : float or None
        CPU seconds summed over the successful tasks (None if none succeeded): against
        compute_time it gives the parallelism actually obtained, which other load on the
        machine limits.
    attempts : dict
        Row chunk (first row) -> attempts made (> 1 means retried).
    failures : list of dict
        Chunks that failed after the retries (empty unless ``allow_partial``).
    """

    chart: st.Chart
    wall_time: float
    compute_time: float
    n_tasks: int
    n_workers: int
    task_cpu_time: float | None = None
    attempts: dict = field(default_factory=dict)
    failures: list = field(default_factory=list)

    @property
    def retried(self) -> dict:
        """Chunks that needed more than one attempt."""
        return {k: v for k, v in self.attempts.items() if v > 1}


def chart_chunks(spec: st.ChartSpec, rows_per_task: int | None = None, n_workers: int = 2) -> list:
    """Row chunks (arrays of row indices) for the tasks; default about 4 tasks per worker."""
    ny = spec.shape[0]
    if rows_per_task is None:
        rows_per_task = max(1, math.ceil(ny / (4 * max(1, n_workers))))
    rows_per_task = int(rows_per_task)
    if rows_per_task < 1:
        raise ValueError(f"rows_per_task must be >= 1, got {rows_per_task!r}")
    return [np.arange(i, min(i + rows_per_task, ny)) for i in range(0, ny, rows_per_task)]


class _ChunkTask:
    """TaskRunner task of a chart: ``rows`` -> ``task(spec, rows)`` (picklable; the spec is shared)."""

    def __init__(self, task):
        self.task = task

    def __call__(self, rows, spec):
        return self.task(spec, rows)


def run_chart(spec: st.ChartSpec, *, scheduler=None, n_workers: int | None = None,
              threads_per_worker: int = 1, rows_per_task: int | None = None, retries: int = 2,
              allow_partial: bool = False, progress: bool = False, task=None) -> ChartRun:
    """Compute a stability chart with the studies' TaskRunner, one task per chunk of grid rows.

    Parameters
    ----------
    spec : stability.ChartSpec
    scheduler, n_workers, threads_per_worker
        See :class:`tasks.TaskRunner` (None: a local cluster, one worker per core; "serial":
        this process, the reference: the result is bitwise identical).
    rows_per_task : int, optional
        Grid rows per task (default about four tasks per worker).
    retries : int
        Extra attempts per failing task.
    allow_partial : bool
        Return a chart with NaN rows for chunks that still fail (listed in ``failures``) instead of
        raising ChartTaskError.
    progress : bool
        Progress bar over the tasks.
    task : callable, optional
        Replacement for the per-chunk function ``(spec, rows) -> fields`` (fault injection in tests).

    Returns
    -------
    ChartRun
    """
    check_retries(retries)
    t_start = time.perf_counter()
    with TaskRunner(scheduler, n_workers, threads_per_worker) as runner:
        chunks = chart_chunks(spec, rows_per_task, runner.n_workers)
        t0 = time.perf_counter()
        outcomes = runner.run(_ChunkTask(st.chart_rows if task is None else task), chunks,
                              shared={"spec": spec}, retries=retries, progress=progress,
                              desc="chart", unit="task")
        compute = time.perf_counter() - t0
        workers = runner.n_workers
    pieces = [(chunks[o.index], o.value) for o in outcomes if o.ok]
    failures = [{"rows": chunks[o.index].tolist(), "error": o.error} for o in outcomes if not o.ok]
    cpu = [o.cpu_s for o in outcomes if o.ok]
    chart = _finish(spec, pieces, failures, allow_partial)
    return ChartRun(chart, time.perf_counter() - t_start, compute, len(chunks), workers,
                    float(sum(cpu)) if cpu else None,
                    {int(chunks[o.index][0]): o.attempts for o in outcomes}, failures)


def _finish(spec, pieces, failures, allow_partial):
    if failures:
        ny, nx = spec.shape
        filler = {k: np.full((1, nx), np.nan) for k in ("growth_rate", "max_multiplier", "mode_share",
                                                        "period")}
        filler.update({k: np.zeros((1, nx), int) for k in ("mode", "second_mode", "sine_mode", "steps")})
        filler["unstable"] = np.zeros((1, nx), bool)
        for f in failures:
            rows = np.asarray(f["rows"])
            pieces.append((rows, {k: np.repeat(v, rows.size, axis=0) for k, v in filler.items()}))
        partial = st.assemble_chart(spec, pieces)
        if not allow_partial:
            raise ChartTaskError(failures, partial)
        return partial
    return st.assemble_chart(spec, pieces)


# --------------------------------------------------------------------------------------------
# Nonlinear saturation
# --------------------------------------------------------------------------------------------

#: The paper's material (Fig. 4): k1 = 20, k2 = 0.5, k3 = 1000.
PAPER_MATERIAL = {"kind": "three-parameter", "k1": 20.0, "k2": 0.5, "k3": 1000.0}

#: Linear-phase window for the growth fit: from LINEAR_FROM e-folds after the start until the
#: amplitude first reaches LINEAR_UNTIL times its peak (the cubic terms are then < 1e-4 of the
#: linear ones, since they scale with the amplitude squared relative to saturation). The rate is
#: that of the dominant Floquet component (stability.fit_floquet_growth): a real initial state
#: excites a complex pair mu, conj(mu) whose beating biased an envelope fit by up to 14 % near
#: tongue edges.
LINEAR_FROM = 1.0
LINEAR_UNTIL = 0.01


@dataclass
class SaturationResult:
    """One nonlinear transient at a point of a tongue.

    Attributes
    ----------
    point : dict
        Harmonic parameters.
    floquet_growth : float
        Linear growth rate from the multipliers [1/tau].
    measured_growth : float
        Growth rate of the dominant Floquet component of the nonlinear run in its small-amplitude
        phase [1/tau] (LINEAR_FROM, LINEAR_UNTIL).
    peak_displacement : float
        Largest |V| = |w| / L over the span and the run.
    saturated_displacement : float
        Mean over the last third of the run of the per-period maxima of max_x |V|.
    tau, amplitude, displacement : ndarray
        Output times, energy-like modal amplitude, max_x |V|.
    converged : bool
        The solver's modal-convergence verdict (the truncation-error estimate within the
        default tolerance, docs/truncation.md).
    truncation_error : float
        Largest estimated truncation error in N relative to the peak amplitude.
    saturated : bool
        The run reached its peak before its last third (otherwise still growing: extend tau_end).
    """

    point: dict
    floquet_growth: float
    measured_growth: float
    peak_displacement: float
    saturated_displacement: float
    tau: np.ndarray
    amplitude: np.ndarray
    displacement: np.ndarray
    converged: bool
    truncation_error: float
    saturated: bool
    wall_time: float = 0.0


def _material(spec: dict):
    from ..core.materials import make_material
    from ..core.parameters import NondimensionalParameters
    spec = dict(spec)
    kind = spec.pop("kind")
    return make_material(kind, NondimensionalParameters(spec["k1"], spec.get("k2", 0.5), spec.get("k3", 1000.0)))


def saturation_run(excitation: Harmonic, n_modes: int = 8, material: dict | None = None,
                   strain: str = "local", a0: float = 1e-7, tau_end: float | None = None,
                   max_step: float = 0.01, method: str = "rk4", samples_per_period: int = 32,
                   floquet_modes: int | None = None) -> SaturationResult:
    """Nonlinear transient from a small multiple of the dominant Floquet solution.

    Parameters
    ----------
    excitation : Harmonic
        A point inside a tongue (unstable in the N-mode linear theory).
    n_modes : int
        Galerkin modes of the nonlinear run (and of its Floquet analysis unless ``floquet_modes``).
    material : dict
        ``{"kind": "three-parameter" | "elastic" | "three-parameter-differential", "k1":, "k2":, "k3":}``;
        default PAPER_MATERIAL. k1 = 0 gives the linear string.
    strain : {"local", "averaged"}
    a0 : float
        Initial largest modal amplitude (f units, i.e. w / L); small enough that the run has a
        clean linear phase below LINEAR_UNTIL times its peak (1e-7: about 5 e-folds at k1 = 20).
    tau_end : float, optional
        Default 1.5 ln(1/a0) / growth: the growth to O(1) at the Floquet rate and half as long again
        (saturation at k1 = 20 sets in near w/L ~ 1e-2, well before).
    max_step, method
        Passed to ``integrate.simulate``.
    """
    from ..core.integrate import simulate
    from ..core.model import StringModel

    material = dict(PAPER_MATERIAL if material is None else material)
    fl = st.floquet(excitation, n_modes if floquet_modes is None else floquet_modes)
    if not fl.unstable:
        raise ValueError(f"point {excitation!r} is linearly stable (growth {fl.growth_rate:.3g}): "
                         "nothing to saturate")
    T = fl.period
    if tau_end is None:
        tau_end = 1.5 * math.log(1.0 / a0) / fl.growth_rate
    n_periods = max(3, int(math.ceil(tau_end / T)))
    tau = np.linspace(0.0, n_periods * T, n_periods * samples_per_period + 1)
    # real part of the dominant Floquet solution at tau = 0 (normalised so its largest entry is 1)
    y0 = np.real(fl.eigenvector)
    nf = y0.size // 2
    n = n_modes
    f0, df0 = np.zeros(n), np.zeros(n)
    m = min(n, nf)
    f0[:m], df0[:m] = y0[:m], y0[nf:nf + m]
    scale = a0 / np.abs(f0).max()
    model = StringModel(n, _material(material), strain=strain, excitation=excitation)
    t0 = time.perf_counter()
    res = simulate(model, f0 * scale, df0 * scale, tau, max_step=max_step, method=method, warn=False)
    wall = time.perf_counter() - t0
    amp = st.modal_amplitude(res.f, res.df)
    x = np.linspace(0.0, 1.0, 4 * n + 1)
    disp = np.abs(res.f @ np.sin(np.outer(np.arange(1, n + 1) * np.pi, x))).max(axis=1)
    peak = float(amp.max())
    k_peak = int(np.argmax(amp))
    start = LINEAR_FROM / fl.growth_rate
    reach = np.flatnonzero(amp >= LINEAR_UNTIL * peak)
    stop = tau[reach[0]] if reach.size else tau[-1]
    try:
        g = st.fit_floquet_growth(fl, tau, res.f, res.df, window=(start, stop))[0]
    except ValueError:
        g = float("nan")
    last = tau >= tau[-1] * 2.0 / 3.0
    kk = np.floor(tau[last] / T).astype(int)
    per_max = [disp[last][kk == j].max() for j in np.unique(kk)]
    return SaturationResult(
        point={"b0": excitation.b0, "b1": excitation.b1, "Omega0": excitation.Omega0,
               "nu": excitation.nu, "Omega_f": excitation.Omega_f},
        floquet_growth=fl.growth_rate, measured_growth=g, peak_displacement=float(disp.max()),
        saturated_displacement=float(np.mean(per_max)), tau=tau, amplitude=amp, displacement=disp,
        converged=bool(res.converged), truncation_error=float(np.max(res.truncation.peak_error)),
        saturated=bool(tau[k_peak] < tau[-1] * 2.0 / 3.0), wall_time=wall)


SATURATION_COLUMNS = ("floquet_growth", "measured_growth", "peak_displacement", "saturated_displacement",
                      "saturated", "converged", "truncation_error", "sim_wall_s")


def saturation_point(point: dict, n_modes: int, material: dict, strain: str, a0: float,
                     max_step: float, method: str, tau_end) -> dict:
    """run_sweep task: one saturation run; linearly stable points give zeros (not an error)."""
    ex = Harmonic(**{k: float(point.get(k, 0.0)) for k in st.PARAMETERS})
    fl = st.floquet(ex, n_modes)
    if not fl.unstable:
        return {"floquet_growth": fl.growth_rate, "measured_growth": float("nan"), "peak_displacement": 0.0,
                "saturated_displacement": 0.0, "saturated": True, "converged": True,
                "truncation_error": 0.0, "sim_wall_s": 0.0}
    r = saturation_run(ex, n_modes, material, strain, a0, tau_end, max_step, method)
    return {"floquet_growth": r.floquet_growth, "measured_growth": r.measured_growth,
            "peak_displacement": r.peak_displacement, "saturated_displacement": r.saturated_displacement,
            "saturated": r.saturated, "converged": r.converged,
            "truncation_error": r.truncation_error, "sim_wall_s": r.wall_time}


def saturation_map(spec: st.ChartSpec, path, *, material: dict | None = None, strain: str = "local",
                   a0: float = 1e-7, max_step: float = 0.01, method: str = "rk4", tau_end=None,
                   scheduler=None, n_workers: int | None = None, retries: int = 1, progress: bool = False):
    """Saturated amplitude over a (small) grid: one nonlinear run per unstable point via sweep.run_sweep.

    The table at ``path`` is written incrementally and resumed if the call is repeated; failed
    points are retried, then kept as ``status = failed`` rows. Returns (SweepReport, arrays) with
    arrays a dict of (ny, nx) arrays of SATURATION_COLUMNS.
    """
    from .sweep import run_sweep

    material = dict(PAPER_MATERIAL if material is None else material)
    pts = spec.point_arrays(np.arange(spec.shape[0]))
    points = [{spec.y: float(pts[spec.y][i]), spec.x: float(pts[spec.x][i])} for i in range(pts["b0"].size)]
    fixed = dict(spec.fixed)
    shared = {"n_modes": spec.n_modes, "material": material, "strain": strain, "a0": a0,
              "max_step": max_step, "method": method, "tau_end": tau_end}
    meta = {"study": "saturation", "fixed": fixed, **{k: v for k, v in shared.items()}}
    report = run_sweep(_SaturationTask(fixed), points, path, columns=SATURATION_COLUMNS, meta=meta,
                       shared=shared, scheduler=scheduler, n_workers=n_workers, retries=retries,
                       progress=progress, desc="saturation")
    ny, nx = spec.shape
    arrays = {c: np.full((ny, nx), np.nan) for c in SATURATION_COLUMNS}
    for idx, row in enumerate(report.rows):
        i, j = divmod(idx, nx)
        for c in SATURATION_COLUMNS:
            v = row.get(c, "")
            arrays[c][i, j] = (1.0 if v == "true" else 0.0 if v == "false" else float(v)) if v != "" else np.nan
    return report, arrays


class _SaturationTask:
    """Picklable callable: adds the fixed chart parameters to a sweep point."""

    def __init__(self, fixed: dict):
        self.fixed = dict(fixed)
        self.__name__ = "saturation_point"

    def __call__(self, point, **shared):
        return saturation_point({**self.fixed, **point}, **shared)


# --------------------------------------------------------------------------------------------
# The paper's Figs. 9 and 10
# --------------------------------------------------------------------------------------------

#: Fung, Huang & Chen (1997), section 6: beta0 = 0.5 and Omega0 = pi sqrt(1 - beta0^2) (Fig. 9) or
#: 2 pi sqrt(1 - beta0^2) (Fig. 10); the paper: "the transient amplitudes increase with time and
#: the string system is unstable" (conclusion 4).
PAPER_CASES = (
    ("Fig. 9", 0.5, math.pi * math.sqrt(0.75), (0.0, 0.4, 0.6)),
    ("Fig. 10", 0.5, 2.0 * math.pi * math.sqrt(0.75), (0.0, 0.3, 0.4)),
)
PAPER_STATEMENT = "unstable: the transient amplitudes increase with time"

#: Continuum round-trip growth above this counts as unstable (see stability.CONTINUUM_GROWTH_TOL).
CONTINUUM_GROWTH_TOL = st.CONTINUUM_GROWTH_TOL


def paper_verdicts(mode_counts=(2, 4, 8, 16, 32)) -> list[dict]:
    """Floquet multipliers of the Figs. 9-10 conditions for several N, the continuum round-trip map, a verdict.

    Returns one dict per case: figure, b0, b1, Omega0, c_max, growth (dict N -> rate),
    unstable (dict N -> bool), modes (dict N -> dominant travelling mode), continuum rotation
    and growth (NaN if supercritical), verdict text, and agreement with the paper (True/False).
    """
    out = []
    for fig, b0, om, b1s in PAPER_CASES:
        for b1 in b1s:
            ex = Harmonic(b0=b0, b1=b1, Omega0=om)
            growth, unstable, modes = {}, {}, {}
            for n in mode_counts:
                r = st.floquet(ex, n)
                growth[n], unstable[n], modes[n] = r.growth_rate, r.unstable, (r.dominant_mode if r.unstable else 0)
            c_max = b0 + abs(b1)
            if c_max < 1.0 and b1 != 0.0:
                rot, cg = st.round_trip_map(b0, b1, om)
                rot, cg = float(rot), float(cg)
            else:
                rot, cg = (float(2.0 / (1 - b0 ** 2) / (2 * math.pi / om)), 0.0) if b1 == 0.0 else (math.nan, math.nan)
            verdict, agrees = _verdict(b1, c_max, growth, unstable, rot, cg)
            out.append({"figure": fig, "b0": b0, "b1": b1, "Omega0": om, "c_max": c_max,
                        "growth": growth, "unstable": unstable, "modes": modes,
                        "continuum_rotation": rot, "continuum_growth": cg,
                        "verdict": verdict, "agrees_with_paper": agrees})
    return out


def _verdict(b1, c_max, growth, unstable, rot, cg):
    ns = sorted(growth)
    flags = "".join("U" if unstable[n] else "s" for n in ns)
    if b1 == 0.0:
        return ("neutral: constant speed, multipliers on the unit circle for every N (the paper's "
                "reference curve, not a claim)"), None
    if c_max >= 1.0:
        rates = ", ".join(f"N={n}: {growth[n]:.3g}" for n in ns)
        return (f"unstable: the speed exceeds the wave speed for part of each cycle (c_max = {c_max:.2f}); "
                f"the linear string diverges there with a rate that grows with N ({rates})"), True
    if cg > CONTINUUM_GROWTH_TOL:
        return (f"unstable in the continuum: the round-trip map locks (round trip = {rot:.4f} periods) and "
                f"compresses waves, amplitude growth {cg:.3g}/tau (energy norm); the N-mode multipliers do not "
                f"converge (N = {', '.join(map(str, ns))}: {flags})"), True
    return (f"stable (linear): round trip {rot:.4f} periods, not locked; N-mode Floquet "
            f"N = {', '.join(map(str, ns))}: {flags}"), False
