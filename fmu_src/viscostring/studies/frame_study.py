"""How much the material-frame hereditary law changes the paper's cases: decay and frequency.

For each case (the paper's Fig. 4 / Fig. 6 speeds c = 0.2, 0.5, 0.8 and the Fig. 7 rates
k3 = 0.1, 1, 10 at c = 0.2; k1 = 20, k2 = 0.5, f1(0) = 0.01, tau in [0, 10]) the same Galerkin
model (differential three-parameter law, ETDRK4) runs in the spatial frame (``StringModel``, the
paper's law) and in the material frame (``MaterialFrameModel``), at two mode counts, and the
script prints:

* the mean angular frequency of f1 (zero crossings) and its relative change between the frames;
* the decay rate of the envelope, -da/dtau fitted by least squares to the peak amplitudes of f1
  between zero crossings (the linear part is undamped and the decay algebraic, not exponential,
  so a mean amplitude loss per unit time is the robust measure), and its relative change (nan
  where the fit does not resolve a trend);
* the change of both between the two mode counts and the convergence indicator, so a frame
  difference is only read where it exceeds the truncation error.

Run ``python -m viscostring.studies.frame_study [--quick] [--out DIR]``; with --out it writes
frame_study.csv and one PNG per case (f1 in both frames and their difference).
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core.excitation import Constant
from ..core.integrate import CONVERGENCE_THRESHOLD, simulate
from ..core.material_frame import MaterialFrameModel
from ..core.materials import ThreeParameterDifferential
from ..core.model import StringModel
from .figures import mean_frequency, zero_crossings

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
    top_fraction: float
    f1: np.ndarray


def envelope(tau: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(times, amplitudes) of the largest |x| between successive zero crossings."""
    tc = zero_crossings(tau, x)
    t_out, a_out = [], []
    for t0, t1 in zip(tc[:-1], tc[1:]):
        inside = (tau > t0) & (tau < t1)
        if inside.any():
            i = np.flatnonzero(inside)[np.argmax(np.abs(x[inside]))]
            t_out.append(tau[i])
            a_out.append(abs(x[i]))
    return np.array(t_out), np.array(a_out)


#: A fitted decay rate counts as resolved when its standard error is below this share of it (the
#: envelope is modulated by the coupled modes; a weakly damped run has no measurable trend).
DECAY_RESOLUTION = 0.2


def decay_rate(tau: np.ndarray, x: np.ndarray) -> float:
    """-da/dtau of the envelope peaks by least squares (amplitude per unit tau); nan below 4 peaks
    or when the standard error of the slope exceeds DECAY_RESOLUTION of it."""
    t, a = envelope(tau, x)
    if t.size < 4:
        return float("nan")
    (slope, _), cov = np.polyfit(t, a, 1, cov=True)
    if math.sqrt(cov[0, 0]) > DECAY_RESOLUTION * abs(slope):
        return float("nan")
    return float(-slope)


def run_case(k3: float, c: float, frame: str, strain: str, n_modes: int, tau: np.ndarray) -> Run:
    law = ThreeParameterDifferential(K1, K2, k3)
    cls = MaterialFrameModel if frame == "material" else StringModel
    res = simulate(cls(n_modes, law, strain, Constant(c)), [F1], None, tau, max_step=STEP,
                   method="etdrk4", warn=False)
    f1 = res.f[:, 0]
    return Run(mean_frequency(tau, f1), decay_rate(tau, f1),
               float(np.nanmax(res.top_energy_fraction)), f1)


def measure(quick: bool = False, progress=None) -> list[dict]:
    """Rows of the frame comparison, one per case x strain (see the module docstring)."""
    tau = np.linspace(0.0, 4.0 if quick else 10.0, 801 if quick else 2001)
    modes = (8, 16) if quick else (16, 32)
    rows = []
    jobs = [(case, strain) for case in CASES for strain in STRAINS]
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
            "top_fraction": max(sp.top_fraction, ma.top_fraction),
            "converged": max(sp.top_fraction, ma.top_fraction) <= CONVERGENCE_THRESHOLD,
            "max_df1": float(np.abs(ma.f1 - sp.f1).max()),
            "tau": tau, "f1_spatial": sp.f1, "f1_material": ma.f1,
        })
        if progress is not None:
            progress(k + 1, len(jobs))
    return rows


COLUMNS = ("case", "strain", "k3", "c", "N", "omega_spatial", "omega_material", "domega_rel",
           "domega_rel_N", "decay_spatial", "decay_material", "ddecay_rel", "ddecay_rel_N",
           "omega_N_change", "top_fraction", "converged", "max_df1")


def format_table(rows: list[dict]) -> str:
    head = (f"{'case':20s} {'strain':8s} {'omega sp':>9s} {'d omega/omega':>14s} {'(N chg)':>9s} "
            f"{'decay sp':>9s} {'d decay/decay':>14s} {'(N chg)':>9s} {'omega N chg':>11s} "
            f"{'top frac':>9s} {'max|df1|':>9s}")
    lines = [head]
    for r in rows:
        lines.append(f"{r['case']:20s} {r['strain']:8s} {r['omega_spatial']:9.5f} "
                     f"{r['domega_rel']:14.3e} {r['domega_rel_N']:9.1e} {r['decay_spatial']:9.2e} "
                     f"{r['ddecay_rel']:14.3e} {r['ddecay_rel_N']:9.1e} {r['omega_N_change']:11.1e} "
                     f"{r['top_fraction']:9.1e} {r['max_df1']:9.2e}"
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
