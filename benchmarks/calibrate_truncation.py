"""Calibration of the truncation-error estimate against runs with many more modes (docs/truncation.md).

For each case (the converged ones of the validation report's regime table, their elastic and
span-averaged variants, the belt drive's tight span in the drive's periodic steady state, and the
steepening Fig. 8 cases) the N-mode run is compared with a run at 4N modes (at most 256): the measured error max_x |w_N - w_4N| / max_x |w_N| against the
estimate of :class:`viscostring.core.truncation.TruncationMonitor`, at the output times (every
0.02) where max_x |w_N| is at least half its peak over the window. Then the mode counts the
estimate predicts for 1e-2, 1e-3, 1e-4 are rerun and measured, and the steepening cases are
checked for the "not converging" flag. Prints Markdown tables (the ones in docs/truncation.md).

Run:  python benchmarks/calibrate_truncation.py            (about 25 min of CPU)
      python benchmarks/calibrate_truncation.py --quick    (N = 12, 16 only; about 4 min)
Options: --csv PATH (the calibration table), --plot PATH (estimate and measurement in time),
--tables calibration,belt,varying,predictions,steepening (a subset).
"""

from __future__ import annotations

import argparse
import csv
import io
import math
import sys
import time
from dataclasses import dataclass

import numpy as np

from viscostring.core.excitation import Constant, Harmonic
from viscostring.core.integrate import Stepper
from viscostring.studies.belt import BeltStudyConfig, held_input_run
from viscostring.core.materials import Elastic, ThreeParameter
from viscostring.core.model import StringModel
from viscostring.core.parameters import MAX_MODES
from viscostring.core.truncation import run_with_estimates, series_difference

OUTPUT_STEP = 0.02
#: The reference has REF_FACTOR times the modes (capped at MAX_MODES); with the N^-2 error of the
#: boundary tail its own error is 1/16 of the measured one (checked against 8N where possible).
REF_FACTOR = 4
TOLERANCES = (1e-2, 1e-3, 1e-4)
#: Largest admissible factor between estimate and measurement (the issue's requirement).
FACTOR = 3.0
K1, K2 = 20.0, 0.5


@dataclass(frozen=True)
class Case:
    """One physical case: material, strain, constant speed, f1(0), calibration window in tau."""

    label: str
    material: object
    strain: str
    speed: object
    f1: float
    window: tuple
    late: tuple | None = None

    def model(self, n: int) -> StringModel:
        exc = self.speed if isinstance(self.speed, Harmonic) else Constant(self.speed)
        return StringModel(n, self.material(), strain=self.strain, excitation=exc)

    def run(self, n: int, tau_end: float):
        """(tau, f, estimates) from f1(0) at the automatic step, the monitor fed every output."""
        tau = np.linspace(0.0, tau_end, int(round(tau_end / OUTPUT_STEP)) + 1)
        f, _, est = run_with_estimates(Stepper(self.model(n), [self.f1]), tau)
        return tau, f, est


#: Communication step of the belt runs [s] (the belt study's default).
BELT_STEP = 2.0e-4


@dataclass(frozen=True)
class BeltCase:
    """A belt-drive span in the drive's periodic steady state (one-way, the study's defaults at
    ``rpm``): speed, acceleration and tension held over each communication step BELT_STEP as the
    co-simulation feeds them, the span's Stepper monitoring itself (the FMU's path). ``window``
    is in seconds; the estimate is read at every communication point."""

    label: str
    rpm: float
    window: tuple
    span: str = "tight"
    late: tuple | None = None

    def run(self, n: int, tau_end: float):
        phys = BeltStudyConfig().at_rpm(self.rpm).span_parameters(self.span)
        return held_input_run(BeltStudyConfig(step=BELT_STEP), self.rpm, self.span, n, phys.t(tau_end))

    def tau_window(self, window):
        phys = BeltStudyConfig().at_rpm(self.rpm).span_parameters(self.span)
        return (phys.tau(window[0]), phys.tau(window[1]))


# Local strain at f1(0) = 0.01: the boundary tail dominates until tau ~ 4; the slope then steepens
# (N-independent: at N = 256 the spectrum is m^-2 by tau = 7), the "late" window.
CASES = {
    "fig4": Case("Fig. 4 case (k3 = 1000), local", lambda: ThreeParameter(K1, K2, 1000.0), "local", 0.2, 0.01,
                 (0.1, 3.5), (3.5, 10.0)),
    "fig7-elastic": Case("Fig. 7 elastic (relaxed), local", lambda: Elastic(K1 * math.sqrt(1 - K2)), "local",
                         0.2, 0.01, (0.1, 3.5), (3.5, 10.0)),
    "fig7-k3-10": Case("Fig. 7 k3 = 10, local", lambda: ThreeParameter(K1, K2, 10.0), "local", 0.2, 0.01,
                       (0.1, 3.5), (3.5, 10.0)),
    "fig8-linear": Case("Fig. 8 linear (k1 = 0)", lambda: Elastic(0.0), "local", 0.2, 0.05, (0.1, 10.0)),
    "fig4-averaged": Case("Fig. 4 case, averaged strain", lambda: ThreeParameter(K1, K2, 1000.0), "averaged",
                          0.2, 0.01, (0.1, 10.0)),
    "fig7-elastic-averaged": Case("Fig. 7 elastic, averaged strain", lambda: Elastic(K1 * math.sqrt(1 - K2)),
                                  "averaged", 0.2, 0.01, (0.1, 10.0)),
    "fig8-k1-20-averaged": Case("Fig. 8 k1 = 20 (f1 = 0.05), averaged strain",
                                lambda: ThreeParameter(K1, K2, 1000.0), "averaged", 0.2, 0.05, (0.1, 10.0)),
}
STEEP = {
    "fig8-k1-20": Case("Fig. 8 k1 = 20, f1 = 0.05, local", lambda: ThreeParameter(K1, K2, 1000.0), "local",
                       0.2, 0.05, (0.0, 3.0)),
    "fig8-k1-25": Case("Fig. 8 k1 = 25, f1 = 0.05, local", lambda: ThreeParameter(25.0, K2, 1000.0), "local",
                       0.2, 0.05, (0.0, 3.0)),
    "steep-c0": Case("k3 = 1, c = 0, f1 = 0.05, local (steepening note)", lambda: ThreeParameter(K1, K2, 1.0),
                     "local", 0.0, 0.05, (0.0, 3.0)),
}

# The belt drive's tight span (docs/belt_drive.md defaults): at 3000 rpm, the drive's default speed
# and that of the shipped system, the seed vibrates freely (the drift grows linearly); at 4632 rpm,
# the centre of the principal parametric resonance, it grows ~e^2.9 per second, locked to the
# excitation. 1 s of physical time is 220 in tau.
BELT = {
    "belt-3000rpm": BeltCase("belt drive, tight span, 3000 rpm (free)", 3000.0, (0.0005, 1.0)),
    "belt-4632rpm": BeltCase("belt drive, tight span, 4632 rpm (parametric resonance)", 4632.0, (0.0005, 1.0)),
}

# Outside the calibration set: time-varying speed and tension, and higher constant speeds
# (the linear string; the local strain at c = 0.5, 0.8 is not converged). At b0 = 0.2, Omega0 = 3 the
# speed pumps the difference resonance of every pair of neighbouring modes (spacing
# pi (1 - c^2) = 3.02), so energy climbs the mode ladder; at b0 = 0.5 +- 0.2 the spacing sweeps
# through Omega0 = 2.
VARYING = {
    "speed-averaged": Case("c = 0.2 + 0.1 sin(3 tau), averaged strain", lambda: ThreeParameter(K1, K2, 1000.0),
                           "averaged", Harmonic(b0=0.2, b1=0.1, Omega0=3.0), 0.01, (0.1, 8.0)),
    "speed-local": Case("c = 0.2 + 0.1 sin(3 tau), local strain", lambda: ThreeParameter(K1, K2, 1000.0),
                        "local", Harmonic(b0=0.2, b1=0.1, Omega0=3.0), 0.01, (0.1, 3.5)),
    "tension-averaged": Case("c = 0.3, T = 1 + 0.2 cos(5 tau), averaged strain",
                             lambda: ThreeParameter(K1, K2, 1000.0), "averaged",
                             Harmonic(b0=0.3, nu=0.2, Omega_f=5.0), 0.01, (0.1, 8.0)),
    "speed-linear": Case("linear, c = 0.5 + 0.2 sin(2 tau)", lambda: Elastic(0.0), "averaged",
                         Harmonic(b0=0.5, b1=0.2, Omega0=2.0), 0.05, (0.1, 8.0)),
    "linear-c0.5": Case("linear, c = 0.5", lambda: Elastic(0.0), "averaged", 0.5, 0.05, (0.1, 10.0)),
    "linear-c0.8": Case("linear, c = 0.8", lambda: Elastic(0.0), "averaged", 0.8, 0.05, (0.1, 10.0)),
}

_RUNS: dict = {}


def run(key: str, case, n: int, tau_end: float, log):
    """(tau, f, estimates) of an n-mode run of the case, memoized."""
    memo = (key, n, tau_end)
    if memo not in _RUNS:
        start = time.perf_counter()
        _RUNS[memo] = case.run(n, tau_end)
        log(f"  ran {key} N={n} to tau={tau_end:g} in {time.perf_counter() - start:.1f} s")
    return _RUNS[memo]


def reference_modes(n: int) -> int:
    return min(MAX_MODES, REF_FACTOR * n)


def selected(tau, f, window):
    """Output times in the window where max_x |w_N| is at least half its peak over the window."""
    amp = np.abs(f @ np.sin(np.outer(np.arange(1, f.shape[1] + 1) * math.pi, np.linspace(0, 1, 257))))
    amp = amp.max(axis=1)
    inside = (tau >= window[0]) & (tau <= window[1])
    return inside & (amp >= 0.5 * amp[inside].max())


def calibration_row(key, case, n, window, log):
    if isinstance(case, BeltCase):
        window = case.tau_window(window)
        tau_end = window[1]
    else:
        tau_end = case.late[1] if case.late else case.window[1]
    tau, f, est = run(key, case, n, tau_end, log)
    n_ref = reference_modes(n)
    _, f_ref, _ = run(key, case, n_ref, tau_end, log)
    sel = selected(tau, f, window)
    measured = series_difference(f, f_ref)[sel]
    estimate = np.array([e.error for e in est])[sel]
    converging = np.array([e.converging for e in est])[sel]
    factor = estimate / measured
    within = (factor >= 1 / FACTOR) & (factor <= FACTOR)
    ref_check = math.nan
    if 2 * n_ref <= MAX_MODES:
        _, f_ref2, _ = run(key, case, 2 * n_ref, tau_end, log)
        finer = series_difference(f, f_ref2)[sel]
        ref_check = float(np.max(np.abs(measured - finer) / finer))
    flagged = np.flatnonzero(~np.array([e.converging for e in est]) & (tau >= window[0]) & (tau <= window[1]))
    return {"case": key, "N": n, "N_ref": n_ref, "window": f"{window[0]:.3g}-{window[1]:.3g}",
            "times": int(sel.sum()), "measured_median": float(np.median(measured)),
            "measured_max": float(measured.max()), "estimate_median": float(np.median(estimate)),
            "estimate_max": float(estimate.max()), "factor_min": float(factor.min()),
            "factor_max": float(factor.max()), "within": float(np.mean(within)),
            "within_converging": float(np.mean(within[converging])) if converging.any() else math.nan,
            "converging_share": float(converging.mean()), "ref_check": ref_check,
            "first_flag": float(tau[flagged[0]]) if flagged.size else math.nan}


def prediction_rows(key, case, n0, log):
    window = case.window
    tau, f, est = run(key, case, n0, window[1], log)
    sel = selected(tau, f, window)
    rows = []
    for tol in TOLERANCES:
        counts = [e.modes_needed(tol) for e, s in zip(est, sel) if s]
        if any(c is None for c in counts):
            rows.append({"case": key, "N0": n0, "tol": tol, "N_pred": None, "measured_max": math.nan, "ok": False})
            continue
        n_pred = max(counts)
        if n_pred > MAX_MODES // 2:
            rows.append({"case": key, "N0": n0, "tol": tol, "N_pred": n_pred, "measured_max": math.nan,
                         "ok": None})
            continue
        tau2, f2, _ = run(key, case, n_pred, window[1], log)
        _, f_ref, _ = run(key, case, max(reference_modes(n_pred), 2 * n_pred), window[1], log)
        sel2 = selected(tau2, f2, window)
        measured = float(series_difference(f2, f_ref)[sel2].max())
        rows.append({"case": key, "N0": n0, "tol": tol, "N_pred": n_pred, "measured_max": measured,
                     "ok": measured <= tol})
    return rows


def steep_row(key, case, n, log):
    tau, f, est = run(key, case, n, case.window[1], log)
    conv = np.array([e.converging for e in est])
    flagged = np.flatnonzero(~conv)
    after = tau >= 1.0
    none_after = all(e.modes_needed(1e-3) is None for e, a in zip(est, after) if a and not e.converging)
    return {"case": key, "N": n, "first_flag": float(tau[flagged[0]]) if flagged.size else math.nan,
            "flagged_after_1": float(np.mean(~conv[after])), "no_count": none_after,
            "decay_median_after_1": float(np.nanmedian([e.decay_rate for e, a in zip(est, after) if a]))}


def fmt(v, digits=2):
    if v is None:
        return "-"
    if isinstance(v, float):
        if math.isnan(v):
            return "-"
        return f"{v:.{digits}g}"
    return str(v)


def percent(share):
    return "-" if math.isnan(share) else f"{100 * share:.0f} %"


def print_table(headers, rows):
    print("| " + " | ".join(headers) + " |")
    print("|" + "---|" * len(headers))
    for r in rows:
        print("| " + " | ".join(r) + " |")
    print(flush=True)


def plot(path, log):
    """Estimate and measurement against tau for three N = 16 runs."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    panels = [("fig4", CASES["fig4"], (0.0, 10.0)),
              ("fig8-k1-20-averaged", CASES["fig8-k1-20-averaged"], (0.0, 10.0)),
              ("fig8-k1-20", STEEP["fig8-k1-20"], (0.0, 3.0)),
              ("belt-3000rpm", BELT["belt-3000rpm"], BELT["belt-3000rpm"].tau_window((0.0, 1.0)))]
    fig, axes = plt.subplots(len(panels), 1, figsize=(8, 12), sharex=False)
    for ax, (key, case, window) in zip(axes, panels):
        tau, f, est = run(key, case, 16, window[1], log)
        _, f_ref, _ = run(key, case, 64, window[1], log)
        ax.semilogy(tau, series_difference(f, f_ref), "k-", lw=1, label="measured |w_16 - w_64| / max|w_16|")
        ax.semilogy(tau, [e.error for e in est], "tab:blue", lw=1, label="estimate")
        ax.set_ylim(1e-6, 10.0)
        bad = [t for t, e in zip(tau, est) if not e.converging]
        if bad:
            ax.plot(bad, np.full(len(bad), 4.0), "|", color="tab:red", label="not converging")
        ax.set_title(case.label + ", N = 16", fontsize=10)
        ax.set_xlabel("tau")
        ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    buf.seek(0)
    from PIL import Image                       # matplotlib's own dependency
    with Image.open(buf) as im:                 # a 64-colour palette: a third of the RGBA size
        im.convert("RGB").quantize(colors=64, method=Image.Quantize.FASTOCTREE).save(path)
    log(f"wrote {path}")


def calibration_table(cases, modes, csv_path, log, title):
    rows = []
    for key, case in cases.items():
        for window in (case.window,) + ((case.late,) if case.late else ()):
            for n in modes:
                rows.append(calibration_row(key, case, n, window, log))
    print(f"## {title}\n")
    print_table(["case", "N", "N_ref", "tau window", "times", "measured (median / max)", "estimate (median / max)",
                 "factor est/measured (min - max)", "within x3", "converging share",
                 "within x3 where converging", "first flag", "ref check"],
                [[r["case"], str(r["N"]), str(r["N_ref"]), r["window"], str(r["times"]),
                  f"{fmt(r['measured_median'])} / {fmt(r['measured_max'])}",
                  f"{fmt(r['estimate_median'])} / {fmt(r['estimate_max'])}",
                  f"{fmt(r['factor_min'])} - {fmt(r['factor_max'])}", percent(r["within"]),
                  f"{100 * r['converging_share']:.0f} %", percent(r["within_converging"]),
                  fmt(r["first_flag"], 3), fmt(r["ref_check"])] for r in rows])
    if csv_path:
        with open(csv_path, "w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)
        log(f"wrote {csv_path}")


def prediction_table(log):
    preds = []
    for key in ("fig8-linear", "fig4-averaged", "fig8-k1-20-averaged", "fig4", "fig7-elastic", "fig7-k3-10"):
        preds += prediction_rows(key, CASES[key], 16, log)
    print("## Predicted mode counts, rerun and measured (from N0 = 16, worst time of the window)\n")
    print_table(["case", "tol", "predicted N", "measured max error at that N", "meets tol"],
                [[p["case"], f"{p['tol']:g}", fmt(p["N_pred"]), fmt(p["measured_max"]),
                  {True: "yes", False: "NO", None: "not rerun (N > 128)"}[p["ok"]]] for p in preds])


def steep_table(modes, log):
    steep = [steep_row(key, case, n, log) for key, case in STEEP.items() for n in modes]
    print("## Steepening cases: the regime flag\n")
    print_table(["case", "N", "first 'not converging'", "flagged share, tau in [1, 3]", "median decay p",
                 "no mode count predicted"],
                [[s["case"], str(s["N"]), fmt(s["first_flag"], 3), f"{100 * s['flagged_after_1']:.0f} %",
                  fmt(s["decay_median_after_1"], 3), "yes" if s["no_count"] else "NO"] for s in steep])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="N = 12, 16 only")
    ap.add_argument("--csv", help="write the calibration table to this CSV file")
    ap.add_argument("--plot", help="write a PNG of estimate and measurement against tau")
    ap.add_argument("--tables", default="calibration,belt,predictions,steepening,varying",
                    help="comma-separated subset of the tables to compute (default: all)")
    args = ap.parse_args(argv)
    tables = set(args.tables.split(","))
    modes = (12, 16) if args.quick else (12, 16, 32, 64)
    start = time.perf_counter()

    def log(msg):
        print(f"[{time.perf_counter() - start:6.0f} s]{msg}", file=sys.stderr, flush=True)

    if "calibration" in tables:
        calibration_table(CASES, modes, args.csv, log,
                          "Calibration: estimate against the measured difference to 4N modes")
    if "belt" in tables:
        calibration_table(BELT, modes, None, log, "Belt drive: the tight span in the drive's periodic steady "
                                                   "state (1 s), estimate against 4N modes")
    if "varying" in tables:
        calibration_table(VARYING, modes[:3], None, log,
                          "Outside the calibration set: time-varying speed and tension, higher speed")
    if "predictions" in tables:
        prediction_table(log)
    if "steepening" in tables:
        steep_table(modes, log)
    if args.plot:
        plot(args.plot, log)
    log(" done")


if __name__ == "__main__":
    main()
