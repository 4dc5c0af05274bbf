"""How much the material-frame hereditary law changes the paper's cases: decay and frequency.

For each case (the paper's Fig. 4 / Fig. 6 speeds c = 0.2, 0.5, 0.8 and the Fig. 7 rates
k3 = 0.1, 1, 10 at c = 0.2; k1 = 20, k2 = 0.5, f1(0) = 0.01, tau in [0, 10]) the same Galerkin
model (differential three-parameter law, ETDRK4) runs in the spatial frame (``StringModel``, the
paper's law) and in the material frame (``MaterialFrameModel``), at two mode counts, and the
script prints:

* the mean angular frequency of f1 (zero crossings) and its relative change between the frames;
* the decay rate: the mean loss per unit time of the vibration energy of the span
  W = int [V_t^2/2 + (T^ - c^2) V_x^2/2 + Phi] dx (kinetic, tension and stored energy; the
  gyroscopic terms do no work on it), fitted by least squares over the run and divided by W(0),
  and its relative change. (The envelope of f1 alone is modulated by the coupled modes at c > 0,
  and the decay is algebraic, not exponential, so an energy trend is the robust measure.)
* the change of both between the two mode counts and the convergence indicator, so a frame
  difference is only read where it exceeds the truncation error.

Run ``python -m viscostring.studies.frame_study [--quick] [--out DIR]``; with --out it writes
frame_study.csv and one PNG per case (f1 in both frames and their difference).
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
from ..core.material_frame import MaterialFrameModel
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
    cls = MaterialFrameModel if frame == "material" else StringModel
    res = simulate(cls(n_modes, law, strain, Constant(c)), [F1], None, tau, max_step=STEP,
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


def write_outputs(rows: list[dict], out: Path) -> list[Path]:
    """frame_study.csv and one PNG per row (f1 in both frames and the difference)."""
    out.mkdir(parents=True, exist_ok=True)
    written = [out / "frame_study.csv"]
    with written[0].open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(COLUMNS)
        for r in rows:
            w.writerow([r[c] for c in COLUMNS])
    from matplotlib.figure import Figure
    for r in rows:
        fig = Figure(figsize=(7, 5))
        ax1, ax2 = fig.subplots(2, 1, sharex=True)
        ax1.plot(r["tau"], r["f1_spatial"], label="spatial frame (paper)")
        ax1.plot(r["tau"], r["f1_material"], "--", label="material frame")
        ax1.set_ylabel("f1")
        ax1.legend(loc="upper right")
        ax1.set_title(f"{r['case']}, {r['strain']} strain, N = {r['N']}")
        ax2.plot(r["tau"], r["f1_material"] - r["f1_spatial"])
        ax2.set_ylabel("f1 material - spatial")
        ax2.set_xlabel("tau")
        name = f"frame_{r['case']}_{r['strain']}".replace(" ", "").replace(",", "_").replace("/", "-")
        path = out / f"{name.replace('.', '').replace('=', '')}.png"
        fig.savefig(path, dpi=90)
        written.append(path)
    return written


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
