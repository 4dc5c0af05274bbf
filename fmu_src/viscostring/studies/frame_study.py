"""How much the material-frame hereditary law changes the paper's cases: decay and frequency.

For each case (the paper's Fig. 4 / Fig. 6 speeds c = 0.2, 0.5, 0.8 and the Fig. 7 rates
k3 = 0.1, 1, 10 at c = 0.2; k1 = 20, k2 = 0.5, f1(0) = 0.01, tau in [0, 10]) the same Galerkin
model (differential three-parameter law, ETDRK4) runs in the spatial frame (``StringModel``, the
paper's law) and in the material frame (``StringModel(frame="material")``), at two mode counts, and the
script prints:

* the mean angular frequency of f1 (zero crossings) and its relative change between the frames;
* the decay rate: the mean loss per unit time of the vibration energy of the span
  W = int [V_t^2/2 + (T^ - c^2) V_x^2/2 + Phi] dx (kinetic, tension and stored energy; the
  gyroscopic terms do no work on it), fitted by least squares over the run and divided by W(0),
  and its relative change. (The envelope of f1 alone is modulated by the coupled modes at c > 0,
  and the decay is algebraic, not exponential, so an energy trend is the robust measure.)
* the change of both between the two mode counts and the truncation-error estimate, so a frame
  difference is only read where it exceeds the truncation error.

Run ``python -m viscostring.studies.frame_study [--quick] [--out DIR]``; with --out it writes
frame_study.csv, frame_f1.csv and two figures (``write_outputs``). The validation report runs the
same measurement (``viscostring validate``, section "The material frame").
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core.excitation import Constant
from ..core.integrate import simulate
from ..core.materials import ThreeParameterDifferential
from ..core.model import StringModel
from .figures import mean_frequency

K1, K2 = 20.0, 0.5
F1 = 0.01
#: (label, k3, c): Fig. 4 is the first Fig. 6 case.
CASES = (("Fig. 4/6, c = 0.2", 1000.0, 0.2), ("Fig. 6, c = 0.5", 1000.0, 0.5),
         ("Fig. 6, c = 0.8", 1000.0, 0.8), ("Fig. 7, k3 = 0.1", 0.1, 0.2),
         ("Fig. 7, k3 = 1", 1.0, 0.2), ("Fig. 7, k3 = 10", 10.0, 0.2))
STRAINS = ("local", "averaged")
#: Time step: ETDRK4 on the differential law, measured time error < 1e-9 of f1 at this step.
STEP = 1e-3


@dataclass
class Run:
    """One run's measured numbers."""

    frequency: float
    decay: float
    truncation_error: float
    converged: bool
    f1: np.ndarray


def decay_rate(tau: np.ndarray, energy: np.ndarray) -> float:
    """-(dW/dtau) / W(0) from a least-squares line through W(tau) (1 / unit tau)."""
    slope, _ = np.polyfit(tau, energy, 1)
    return float(-slope / energy[0])


def run_case(k3: float, c: float, frame: str, strain: str, n_modes: int, tau: np.ndarray) -> Run:
    law = ThreeParameterDifferential(K1, K2, k3)
    res = simulate(StringModel(n_modes, law, strain, Constant(c), frame=frame), [F1], None, tau, max_step=STEP,
                   method="etdrk4", energy=True, warn=False)
    f1 = res.f[:, 0]
    return Run(mean_frequency(tau, f1), decay_rate(tau, res.energy),
               float(np.max(res.truncation.peak_error)), res.converged, f1)


def measure(quick: bool = False, progress=None, cases=CASES, strains=STRAINS) -> list[dict]:
    """Rows of the frame comparison, one per case x strain (see the module docstring).

    Parameters
    ----------
    quick : bool
        tau <= 4 and N = 8, 16 instead of tau <= 10 and N = 16, 32.
    progress : callable, optional
        progress(k, n) after each row.
    cases : sequence of (label, k3, c)
    strains : sequence of {"local", "averaged"}
    """
    tau = np.linspace(0.0, 4.0 if quick else 10.0, 801 if quick else 2001)
    modes = (8, 16) if quick else (16, 32)
    rows = []
    jobs = [(case, strain) for case in cases for strain in strains]
    for k, ((label, k3, c), strain) in enumerate(jobs):
        runs = {(frame, n): run_case(k3, c, frame, strain, n, tau)
                for frame in ("spatial", "material") for n in modes}
        lo, hi = modes
        sp, ma = runs[("spatial", hi)], runs[("material", hi)]
        rows.append({
            "case": label, "strain": strain, "k3": k3, "c": c, "N": hi,
            "omega_spatial": sp.frequency, "omega_material": ma.frequency,
            "domega_rel": ma.frequency / sp.frequency - 1.0,
            "domega_rel_N": abs(runs[("material", lo)].frequency / runs[("spatial", lo)].frequency
                                - ma.frequency / sp.frequency),
            "decay_spatial": sp.decay, "decay_material": ma.decay,
            "ddecay_rel": ma.decay / sp.decay - 1.0,
            "ddecay_rel_N": abs(runs[("material", lo)].decay / runs[("spatial", lo)].decay
                                - ma.decay / sp.decay),
            "omega_N_change": abs(sp.frequency - runs[("spatial", lo)].frequency) / sp.frequency,
            "truncation_error": max(sp.truncation_error, ma.truncation_error),
            "converged": sp.converged and ma.converged,
            "max_df1": float(np.abs(ma.f1 - sp.f1).max()),
            "tau": tau, "f1_spatial": sp.f1, "f1_material": ma.f1,
        })
        if progress is not None:
            progress(k + 1, len(jobs))
    return rows


COLUMNS = ("case", "strain", "k3", "c", "N", "omega_spatial", "omega_material", "domega_rel",
           "domega_rel_N", "decay_spatial", "decay_material", "ddecay_rel", "ddecay_rel_N",
           "omega_N_change", "truncation_error", "converged", "max_df1")


def format_table(rows: list[dict]) -> str:
    head = (f"{'case':20s} {'strain':8s} {'omega sp':>9s} {'d omega/omega':>14s} {'(N chg)':>9s} "
            f"{'decay sp':>9s} {'d decay/decay':>14s} {'(N chg)':>9s} {'omega N chg':>11s} "
            f"{'trunc err':>9s} {'max|df1|':>9s}")
    lines = [head]
    for r in rows:
        lines.append(f"{r['case']:20s} {r['strain']:8s} {r['omega_spatial']:9.5f} "
                     f"{r['domega_rel']:14.3e} {r['domega_rel_N']:9.1e} {r['decay_spatial']:9.2e} "
                     f"{r['ddecay_rel']:14.3e} {r['ddecay_rel_N']:9.1e} {r['omega_N_change']:11.1e} "
                     f"{r['truncation_error']:9.1e} {r['max_df1']:9.2e}"
                     + ("" if r["converged"] else "  not converged in N"))
    return "\n".join(lines)


#: Files write_outputs writes into its folder.
TABLE_FILE, TRACES_FILE = "frame_study.csv", "frame_f1.csv"
#: The traces' CSV keeps every TRACE_STRIDE-th output (tau step 0.02 at the full settings).
TRACE_STRIDE = 4
CHANGES_FIGURE, TRACES_FIGURE = "frame_changes.png", "frame_f1.png"


def _row_label(r: dict) -> str:
    return f"{r['case']}, {r['strain']}"


def write_outputs(rows: list[dict], out: Path) -> list[Path]:
    """The frame comparison as files in ``out``: frame_study.csv (one row per case x strain),
    frame_f1.csv (f1 in both frames at every TRACE_STRIDE-th output), frame_changes.png (the relative change of
    frequency and decay rate per row, with its N-dependence; rows not converged in N hatched) and
    frame_f1.png (f1 material - spatial per case). Returns the paths, the table first."""
    out.mkdir(parents=True, exist_ok=True)
    written = [out / TABLE_FILE, out / CHANGES_FIGURE, out / TRACES_FIGURE, out / TRACES_FILE]
    with written[0].open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(COLUMNS)
        for r in rows:
            w.writerow([r[c] for c in COLUMNS])
    with written[3].open("w", newline="") as fh:
        w = csv.writer(fh)
        names = [f"{_row_label(r)}, {frame}".replace(",", ";") for r in rows for frame in ("spatial", "material")]
        w.writerow(["tau"] + names)
        for k in range(0, rows[0]["tau"].size, TRACE_STRIDE):
            t = rows[0]["tau"][k]
            w.writerow([f"{t:.6g}"] + [f"{r[f'f1_{frame}'][k]:.10g}" for r in rows for frame in ("spatial", "material")])
    _plot_changes(rows, written[1])
    _plot_traces(rows, written[2])
    return written


def _plot_changes(rows: list[dict], path: Path) -> None:
    from .plotting import subplots
    fig, axes = subplots(1, 2, figsize=(11, 0.45 * len(rows) + 1.8))
    y = np.arange(len(rows))
    for ax, key, title in ((axes[0], "domega_rel", "frequency: omega(material) / omega(spatial) - 1"),
                           (axes[1], "ddecay_rel", "energy decay rate: material / spatial - 1")):
        values = np.array([r[key] for r in rows])
        spread = np.array([r[key + "_N"] for r in rows])
        colours = ["tab:blue" if r["strain"] == "local" else "tab:orange" for r in rows]
        bars = ax.barh(y, values, xerr=spread, color=colours, ecolor="k", capsize=2)
        for bar, r in zip(bars, rows):
            if not r["converged"]:
                bar.set_hatch("//")
        ax.set_xscale("symlog", linthresh=1e-5)
        top = max(1e-4, float(np.abs(values).max()) * 1.5)
        ticks = [t for t in (1e-4, 1e-2, 1.0) if t <= top]
        ax.set_xticks([-t for t in ticks[::-1]] + [0.0] + ticks,
                      [f"-{t:g}" for t in ticks[::-1]] + ["0"] + [f"{t:g}" for t in ticks], fontsize=7)
        ax.axvline(0.0, color="k", lw=0.8)
        ax.set_title(title, fontsize=9)
        ax.grid(alpha=0.3, axis="x")
    axes[0].set_yticks(y, [_row_label(r) for r in rows], fontsize=8)
    axes[1].set_yticks(y, [""] * len(rows))
    axes[0].invert_yaxis()
    axes[1].invert_yaxis()
    fig.suptitle(f"Material frame against the paper's spatial frame (N = {rows[0]['N']}; error bars: change "
                 "between the two N; hatched: not converged in N)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=90)


def _plot_traces(rows: list[dict], path: Path) -> None:
    from .plotting import subplots
    labels = list(dict.fromkeys(r["case"] for r in rows))
    fig, axes = subplots(len(labels), 1, figsize=(8, 1.5 * len(labels) + 0.6), sharex=True)
    for ax, label in zip(np.atleast_1d(axes), labels):
        for r in rows:
            if r["case"] == label:
                ax.plot(r["tau"], r["f1_material"] - r["f1_spatial"], lw=0.8, label=f"{r['strain']} strain")
        ax.set_ylabel("df1", fontsize=8)
        ax.set_title(label, fontsize=8, loc="left")
        ax.grid(alpha=0.3)
    np.atleast_1d(axes)[0].legend(fontsize=7, loc="upper right")
    np.atleast_1d(axes)[-1].set_xlabel("tau")
    fig.suptitle("f1 in the material frame minus f1 in the spatial frame", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=90)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="tau <= 4 and N = 8, 16 (a smoke run)")
    parser.add_argument("--out", type=Path, help="folder for frame_study.csv and the PNG figures")
    args = parser.parse_args(argv)
    start = time.perf_counter()

    def progress(k, n):
        print(f"\r  {k}/{n} cases", end="", file=sys.stderr, flush=True)

    rows = measure(quick=args.quick, progress=progress)
    print(file=sys.stderr)
    print(format_table(rows))
    if args.out:
        for p in write_outputs(rows, args.out):
            print(f"wrote {p}")
    print(f"({time.perf_counter() - start:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
