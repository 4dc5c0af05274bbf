"""The validation report's measurements: the paper's claims, the analytic checks of docs/model.md 7 and the misprints, each as an Item.

Everything printed is computed when the report is written: :func:`measure` runs the figures of
:mod:`viscostring.studies.figures` and the checks below and returns the Items (numbers and the
paragraph that states them) and the regime table; ``report_page`` renders the page from them and
writes it with its figures. Stability statements use the Floquet module (:mod:`viscostring.stability`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from . import figures as F
from . import frame_study
from . import markdown as md
from .. import stability as st
from ..core.excitation import Constant, Harmonic
from ..core.integrate import CONVERGENCE_TOLERANCE, Stepper, simulate
from ..core.materials import (Elastic, HereditaryKernel, Prony, PronyDifferential, ThreeParameter,
                        ThreeParameterDifferential, make_material, three_parameter_relaxation)
from ..core.model import StringModel, linear_frequencies
from ..core.parameters import NondimensionalParameters as ND
from ..core.parameters import PhysicalParameters

#: Relative change of a frequency below which two values count as equal in a stated trend
#: (the zero-crossing estimator over tau <= 10 resolves ~1e-4 relative on these signals).
TREND_TOLERANCE = 1e-4

#: Relative N-difference of max|f1| below which a run counts as converged to plotting accuracy
#: (0.1 % is below a line width in the figures) even when the top-mode indicator flags it.
PLOT_ACCURACY = 1e-3


@dataclass(frozen=True)
class ReportSettings:
    """Sizes of the report's own runs (the figures use :class:`figures.Settings`).

    Parameters
    ----------
    sweep_modes : int
        Modes of the extra k3 and k1 sweeps (converged at f1(0) = 0.01 to ~1e-3 of f1 by tau = 10).
    floquet_modes : tuple of int
        Mode counts of the Floquet analysis of the Fig. 9 and 10 cases.
    scan_modes : tuple of int
        Mode counts of the Omega0 scan at small b1 (resonance locations).
    scan_points : int
        Points of that scan.
    reference_check : bool
        Compare the Fig. 4 case with the finite-difference reference solver (about 30 s of CPU).
    energy_modes, energy_span : int, float
        Size of the H / W checks.
    """

    sweep_modes: int = 16
    floquet_modes: tuple = (2, 4, 8, 16, 32)
    scan_modes: tuple = (2, 8)
    scan_points: int = 601
    reference_check: bool = True
    energy_modes: int = 8
    energy_span: float = 5.0


REPORT_FULL = ReportSettings()
REPORT_QUICK = ReportSettings(sweep_modes=4, floquet_modes=(2, 8), scan_modes=(2,), scan_points=301,
                              reference_check=False, energy_modes=4, energy_span=2.0)


@dataclass
class Item:
    """One claim or check with what this model gives.

    Attributes
    ----------
    ident : str
        Stable anchor, e.g. ``"conclusion-2"``, ``"check-7.4"``, ``"erratum-eq15"``.
    title : str
    source : str
        What the paper (or docs/model.md) states.
    measured : str
        Markdown: what this model gives, with the numbers.
    verdict : str
        Short verdict ("holds", "does not hold", "partly", "corrected", ...).
    figures : list of str
        Figure names (see figures.FIGURES) that show it.
    numbers : dict
        The raw measured numbers.
    headline : str
        One line with the key measured number(s), for the summary table.
    """

    ident: str
    title: str
    source: str
    measured: str
    verdict: str
    figures: list = field(default_factory=list)
    numbers: dict = field(default_factory=dict)
    headline: str = ""


def _monotone(values, increasing):
    d = np.diff(np.asarray(values, float))
    scale = TREND_TOLERANCE * np.abs(np.asarray(values[:-1], float))
    return bool(np.all(d > scale)) if increasing else bool(np.all(d < -scale))


def case_runs(data, case):
    return [s for s in data.series if s.case == case]


def cases(data):
    return list(dict.fromkeys(s.case for s in data.series))


# =============================================================================================
# Conclusions of the paper
# =============================================================================================

def conclusion_general_kernel() -> Item:
    """Conclusion 1: the integral method applies to any linear viscoelastic kernel."""
    tau = np.linspace(0.0, 1.0, 11)
    phi = three_parameter_relaxation(0.5, 10.0)
    fast = simulate(StringModel(3, ThreeParameter(20.0, 0.5, 10.0, scheme="lee-rogers")), [0.02], None, tau,
                    max_step=0.01).f
    full = simulate(StringModel(3, HereditaryKernel(20.0, phi)), [0.02], None, tau, max_step=0.01).f
    same = float(np.abs(fast - full).max() / 0.02)

    def power_law(t):
        return 0.5 + 0.5 * (1.0 + np.asarray(t, float) / 0.1) ** -0.5

    steps = (0.02, 0.01, 0.005)
    ref = simulate(StringModel(3, HereditaryKernel(20.0, power_law)), [0.02], None, tau, max_step=0.00125).f
    errs = [float(np.abs(simulate(StringModel(3, HereditaryKernel(20.0, power_law)), [0.02], None, tau,
                                  max_step=d).f - ref).max()) for d in steps]
    ratios = [errs[i] / errs[i + 1] for i in range(len(errs) - 1)]
    g, lam = [0.3, 0.2], [2.0, 40.0]
    p_ref = simulate(StringModel(3, PronyDifferential(20.0, g, lam)), [0.02], None, tau, max_step=1e-3).f
    p_err = float(np.abs(simulate(StringModel(3, Prony(20.0, g, lam)), [0.02], None, tau, max_step=0.005).f
                         - p_ref).max())
    measured = (
        f"The Boltzmann integral is evaluated for any relaxation function. (i) The paper's literal "
        f"Lee-Rogers history sum (`HereditaryKernel`, O(R) per step) with the three-parameter kernel equals "
        f"the O(1) recursion to {md.fmt(same)} of f1(0) (round-off). (ii) A non-exponential kernel, "
        f"E(t)/E(0) = 0.5 + 0.5 (1 + 10 tau)^-1/2 (k1 = 20, N = 3), converges at second order in the step: "
        f"errors {', '.join(md.fmt(e) for e in errs)} at steps {', '.join(str(d) for d in steps)} "
        f"(ratios {', '.join(f'{r:.2f}' for r in ratios)}, 4 expected). (iii) A two-term Prony series "
        f"(integral, linear rule, step 0.005) agrees with its differential form to {md.fmt(p_err)}.")
    ok = same < 1e-12 and all(3.0 < r < 5.0 for r in ratios)
    return Item("conclusion-1", "Conclusion 1: the method applies to a general integral law",
                "“The method of solution can be applied directly to a wide range of problems for a general "
                "linear viscoelastic material with an integral constitutive law.”",
                measured, "holds" if ok else "NOT reproduced", [],
                {"kernel_vs_recursion": same, "power_law_errors": errs, "power_law_ratios": ratios,
                 "prony_error": p_err})


def _min_gap(values) -> float:
    v = np.sort(np.asarray(list(values), float))
    return float(np.diff(v).min()) if v.size > 1 else float("nan")


def _k3_sweep(settings: ReportSettings, fig_settings: F.Settings):
    n = settings.sweep_modes
    cases = [("k3 = 0.1", make_material("three-parameter", ND(20, 0.5, 0.1))),
             ("k3 = 1", make_material("three-parameter", ND(20, 0.5, 1.0))),
             ("k3 = 10", make_material("three-parameter", ND(20, 0.5, 10.0))),
             ("k3 = 100", make_material("three-parameter", ND(20, 0.5, 100.0))),
             ("k3 = 1000", make_material("three-parameter", ND(20, 0.5, 1000.0))),
             ("elastic, relaxed k1^2 (1-k2) (k3 -> inf)", Elastic(20.0 * math.sqrt(0.5))),
             ("elastic, glassy k1^2 (k3 -> 0)", Elastic(20.0))]
    rows = []
    for label, mat in cases:
        s = F.run_case(label, label, label, StringModel(n, mat, excitation=Constant(F.SPEED)), F.F1_SMALL, fig_settings)
        tail = s.values["f1"][-max(2, len(fig_settings.tau) // 5):]
        rows.append((label, s.info["frequency"], float(np.abs(tail).max()), s.info["converged"]))
    return rows


def conclusion_k3(figs, settings, fig_settings) -> Item:
    """Conclusion 2 against section 6.1 (they contradict each other, docs/model.md 5)."""
    paper = figs["fig7"]
    conv = figs.get("fig7_converged")
    order = ["k3 = 0.1", "k3 = 1", "k3 = 10"]
    w_paper = {s.case: s.info["frequency"] for s in paper.series}
    rows = []
    w_fin = {}
    dw = []
    for s in paper.series:
        runs = case_runs(conv, s.case) if conv else []
        fin = runs[-1] if runs else None
        if fin is not None:
            w_fin[s.case] = fin.info["frequency"]
            dw.append(abs(fin.info["frequency"] - runs[-2].info["frequency"]))
        rows.append([s.case, md.fmt(s.info["frequency"], 5), md.fmt(fin.info["frequency"], 5) if fin else "-",
                     md.fmt(dw[-1], 2) if fin else "-",
                     f"{fin.n_modes}: {case_status(fin)}" if fin else "-"])
    sweep = _k3_sweep(settings, fig_settings)
    falls = _monotone([w_fin.get(c, w_paper[c]) for c in order], increasing=False)
    w_sweep = [r[1] for r in sweep]
    k3_values = [0.1, 1.0, 10.0, 100.0, 1000.0]
    i_min = int(np.argmin(w_sweep[:5]))
    measured = (
        "Mean frequency of f1 over the span (zero crossings), Fig. 7 cases (f1(0) = 0.01, c = 0.2):\n\n"
        + md.table(["case", f"omega, N = {paper.series[0].n_modes} (paper)", "omega, finest N",
                  "|omega(finest) - omega(next N)|", "finest N"], rows)
        + (f"\n\nThe frequency moves by at most {md.fmt(max(dw), 2)} between the two finest N; the smallest gap "
           f"between two cases is {md.fmt(_min_gap(w_fin.values()), 2)}, so the ordering is "
           f"{'converged' if max(dw) < _min_gap(w_fin.values()) else 'NOT resolved'} even where the amplitudes "
           "are flagged (see the regime table)." if dw else "")
        + f"\n\nWider sweep at N = {settings.sweep_modes} (same span):\n\n"
        + md.table(["material", "omega", "max |f1| in the last fifth of the span", "converged (indicator)"],
                 [[r[0], md.fmt(r[1], 5), md.fmt(r[2], 4), md.fmt(r[3])] for r in sweep])
        + f"\n\nOver k3 = 0.1, 1, 10 the frequency {'falls' if falls else 'does NOT fall monotonically'} as k3 grows "
        f"(section 6.1's statement), the opposite of conclusion 2. The dependence is not monotone over all k3: "
        f"the lowest frequency of the sweep is at k3 = {k3_values[i_min]:g}, and for k3 -> infinity it returns to "
        f"the relaxed elastic string; k3 -> 0 gives the glassy (stiffest) one. The mechanism: the strain "
        f"oscillates at twice the vibration frequency, dissipation peaks where k3 is comparable to it, and the "
        f"lower amplitude lowers the (hardening) nonlinear frequency. The linear part is undamped, so all these "
        f"shifts are nonlinear (amplitude) effects of order k1^2 f1^2.")
    verdict = ("conclusion 2 contradicted; section 6.1 holds for k3 in [0.1, 10]" if falls
               else "neither statement holds as written")
    return Item("conclusion-2", "Conclusion 2 (and section 6.1): k3 and the vibration frequency",
                "Conclusion 2: “A decrease in the value of parameter k3 is related to a decrease in vibration "
                "frequency.” Section 6.1 (Fig. 7): “an increase in the value of parameter k3 is related to a "
                "decrease in vibration frequency.” The two contradict each other (docs/model.md 5).",
                measured, verdict, ["fig7", "fig7_converged"],
                {"paper_frequencies": w_paper, "finest_frequencies": w_fin, "falls_with_k3": falls,
                 "sweep": sweep, "frequency_N_change": max(dw) if dw else float("nan")})


def conclusion_k1(figs, settings, fig_settings) -> Item:
    """Conclusion 3: frequency rises with k1 (Fig. 8, f1(0) = 0.05), plus the converged small amplitude."""
    paper = figs["fig8"]
    conv = figs.get("fig8_converged")
    rows, w_paper, w_fin = [], [], []
    for s in paper.series:
        fin = case_runs(conv, s.case)[-1] if conv else None
        w_paper.append(s.info["frequency"])
        if fin:
            w_fin.append(fin.info["frequency"])
        rows.append([s.case, md.fmt(s.info["frequency"], 5), md.fmt(fin.info["frequency"], 5) if fin else "-",
                     (f"{fin.n_modes}: {'converged' if fin.info['converged'] else 'NOT converged'}, "
                      f"|N={fin.n_modes} - N={case_runs(conv, s.case)[-2].n_modes}| = "
                      f"{md.fmt(fin.info['diff_to_next_finest'], 2)} of max|f1|") if fin else "-"])
    n = settings.sweep_modes
    small = []
    for k1 in (0.0, 10.0, 20.0, 25.0):
        mat = Elastic(0.0) if k1 == 0 else make_material("three-parameter", ND(k1, 0.5, 1000.0))
        s = F.run_case(f"k1_{k1:g}", "", "", StringModel(n, mat, excitation=Constant(F.SPEED)), F.F1_SMALL, fig_settings)
        small.append((k1, s.info["frequency"], s.info["converged"]))
    rises_paper = _monotone(w_paper, increasing=True)
    rises_fin = _monotone(w_fin, increasing=True) if w_fin else None
    rises_small = _monotone([r[1] for r in small], increasing=True)
    measured = (
        "Fig. 8 cases (f1(0) = 0.05, c = 0.2), mean frequency of f1 (zero crossings):\n\n"
        + md.table(["case", f"omega, N = {paper.series[0].n_modes} (paper)", "omega, finest N", "finest N"], rows)
        + f"\n\nThe same at the small amplitude f1(0) = 0.01 (the Fig. 4 regime: N = 16 is within ~1e-3 of "
        f"N = 64 there, see [Fig. 4](#trend-fig4)), N = {n}:\n\n"
        + md.table(["k1", "omega", "converged (indicator)"], [[md.fmt(r[0]), md.fmt(r[1], 5), md.fmt(r[2])] for r in small])
        + "\n\nThe nonlinearity is hardening (one mode: f'' + pi^2 (1 - c^2) f + 3/8 k1^2 pi^4 f^3 = 0), so the "
        f"frequency rises with k1 at a fixed amplitude: {'yes' if rises_paper else 'NO'} with the paper's four modes, "
        f"{'yes' if rises_fin else 'NO' if rises_fin is not None else '-'} at the finest N, "
        f"{'yes' if rises_small else 'NO'} in the small-amplitude runs. At f1(0) = 0.05 the local-strain "
        f"model is outside its converged regime for k1 = 20, 25 (wave steepening, docs/model.md 6): the paper's Fig. 8 "
        f"curves are not a converged answer, though the frequency trend survives.")
    ok = rises_paper and rises_small
    return Item("conclusion-3", "Conclusion 3: the frequency rises with k1",
                "“As the parameter k1 of the wave propagation increases, the frequency of the transient "
                "amplitude will increase.” (Fig. 8, f1(0) = 0.05)",
                measured, "holds (trend); Fig. 8 itself not converged in N" if ok else "NOT reproduced",
                ["fig8", "fig8_converged"],
                {"paper_frequencies": w_paper, "finest_frequencies": w_fin, "small_amplitude": small,
                 "rises": ok})


def _unstable_intervals(omega, unstable, growth):
    out = []
    edges = np.flatnonzero(np.diff(unstable.astype(int)))
    starts = ([0] if unstable[0] else []) + [e + 1 for e in edges if not unstable[e]]
    ends = [e for e in edges if unstable[e]] + ([len(omega) - 1] if unstable[-1] else [])
    for a, b in zip(starts, ends):
        i = a + int(np.argmax(growth[a:b + 1]))
        out.append((float(omega[a]), float(omega[b]), float(growth[i]), float(omega[i])))
    return out


def _transient_growth(excitation, n_modes, span, amplitude=1e-4):
    """Growth rate of the linear (k1 = 0) string from its transient: slope of log of the energy-like
    amplitude sqrt(sum f'^2 + (n pi)^2 f^2) over the second half of the span (per-period maxima)."""
    period = 2.0 * math.pi / excitation.Omega0
    tau = np.linspace(0.0, span, int(span / period * 200) + 1)
    f0 = np.full(n_modes, amplitude)
    res = simulate(StringModel(n_modes, Elastic(0.0), excitation=excitation), f0, f0, tau, warn=False)
    k2 = (np.arange(1, n_modes + 1) * np.pi) ** 2
    a = np.sqrt(np.sum(res.df ** 2 + k2 * res.f ** 2, axis=1))
    idx = np.floor(tau / period).astype(int)
    ks = [k for k in np.unique(idx) if k >= idx.max() / 2 and np.count_nonzero(idx == k) > 10][:-1]
    t_mid = np.array([tau[idx == k].mean() for k in ks])
    peaks = np.array([a[idx == k].max() for k in ks])
    return float(np.polyfit(t_mid, np.log(peaks), 1)[0])


def conclusion_parametric(figs, settings) -> Item:
    """Conclusion 4: parametric excitation at Omega0 and 2 Omega0; the Fig. 9/10 transients grow."""
    b0 = F.B0
    w1 = {n: float(linear_frequencies(n, b0)[0]) for n in (1, 2, 64)}
    numbers = {"omega1": w1}
    parts = [
        "With the exact c' = b1 Omega0 cos(Omega0 tau) (docs/model.md 5, eq. 16b corrected) the coefficients of the "
        "linear system carry Omega0 (through c and c') and 2 Omega0 (through c^2 = b0^2 + b1^2/2 + "
        "2 b0 b1 sin(Omega0 tau) - b1^2/2 cos(2 Omega0 tau)), as the paper says. The paper's choices "
        f"Omega0 = pi sqrt(1 - b0^2) = {F.FIG9_OMEGA0:.4f} (Fig. 9) and 2 pi sqrt(1 - b0^2) = {F.FIG10_OMEGA0:.4f} "
        f"(Fig. 10) are the one-mode frequency at b0 = 0.5 and its double; the first linear frequency is "
        f"pi (1 - b0^2) = {math.pi * (1 - b0 ** 2):.4f} (N = 64: {w1[64]:.4f}; the paper's two-term system: {w1[2]:.4f}), "
        "so neither figure sits on a principal resonance (docs/model.md 7.1: one mode is wrong for c > 0)."]
    scan_rows = []
    omega = np.linspace(1.0, 7.0, settings.scan_points)
    principal_found = {}
    for n in settings.scan_modes:
        summ = st.summarize(st.monodromy_batch(n, b0=b0, b1=0.1, Omega0=omega), modes=True)
        ivs = _unstable_intervals(omega, np.asarray(summ.unstable), np.asarray(summ.growth_rate))
        numbers[f"scan_N{n}"] = ivs
        wn = linear_frequencies(n, b0)
        widest = max(ivs, key=lambda iv: iv[1] - iv[0]) if ivs else None
        principal_found[n] = bool(widest and abs(0.5 * (widest[0] + widest[1]) - 2 * wn[0]) < 0.1 * wn[0])
        for a, b, g, at in ivs:
            scan_rows.append([n, f"{a:.3f}-{b:.3f}", md.fmt(g, 3), f"{at:.3f}", _nearest_resonance(at, wn)])
    tongue_rows, tongues = [], {}
    for b1 in (0.05, 0.1):
        for label, centre, half in (("Omega0 ~ 2 omega_1 (Omega0 terms)", 2 * w1[2], 0.3),
                                    ("Omega0 ~ omega_1 (2 Omega0 term)", w1[2], 0.05)):
            t = _tongue(2, b1, centre, half)
            tongues[(label, b1)] = t
            tongue_rows.append([label, b1] + ([f"{t[0]:.4f}-{t[1]:.4f}", md.fmt(t[1] - t[0], 3), md.fmt(t[2], 4)]
                                              if t else ["none", "-", "-"]))
    scaling = {}
    for label in ("Omega0 ~ 2 omega_1 (Omega0 terms)", "Omega0 ~ omega_1 (2 Omega0 term)"):
        lo, hi = tongues[(label, 0.05)], tongues[(label, 0.1)]
        scaling[label] = (hi[2] / lo[2], (hi[1] - hi[0]) / (lo[1] - lo[0])) if lo and hi else None
    numbers["tongue_scaling"] = scaling
    sc_p = scaling["Omega0 ~ 2 omega_1 (Omega0 terms)"]
    sc_s = scaling["Omega0 ~ omega_1 (2 Omega0 term)"]
    both = bool(sc_p and sc_s and 1.5 < sc_p[0] < 2.5 and 3.0 < sc_s[0] < 5.0)
    numbers["both_frequencies_resonate"] = both
    parts.append(
        "Resonance tongues of the paper's two-term linear system (Floquet multipliers, stability module, "
        "fine scans around omega_1 and 2 omega_1 of that system):\n\n"
        + md.table(["tongue", "b1", "unstable Omega0", "width", "max growth [1/tau]"], tongue_rows)
        + (f"\n\nDoubling b1 multiplies the growth at Omega0 ~ 2 omega_1 by {sc_p[0]:.2f} and its width by "
           f"{sc_p[1]:.2f} (first order in b1: the Omega0 terms of c, c'), and at Omega0 ~ omega_1 the growth by "
           f"{sc_s[0]:.2f} and the width by {sc_s[1]:.2f} (second order: the 2 Omega0 term "
           f"-b1^2/2 cos(2 Omega0 tau) of c^2). So both frequencies do excite the string parametrically"
           if sc_p and sc_s else "\n\nA tongue was not found; no scaling measured")
        + f" ({'confirmed' if both else 'NOT confirmed'}).\n\n"
        f"Wider scan, b1 = 0.1, Omega0 in [1, 7] ({settings.scan_points} points): unstable intervals\n\n"
        + md.table(["N", "Omega0 interval", "max growth [1/tau]", "at Omega0", "nearest combination"], scan_rows)
        + "\n\nThe widest interval is the principal resonance near 2 omega_1 for N = "
        + ", ".join(f"{n}: {'yes' if ok else 'NO'}" for n, ok in principal_found.items())
        + "; with more modes the evenly spaced spectrum adds summation tongues (docs/model.md 7.6), and the "
        "narrow second-order tongues fall between the scan points.")
    rows = []
    for fig_name, omega0, b1s in (("fig9", F.FIG9_OMEGA0, F.FIG9_B1), ("fig10", F.FIG10_OMEGA0, F.FIG10_B1)):
        for b1 in b1s:
            cells = []
            for n in settings.floquet_modes:
                r = st.floquet(Harmonic(b0, b1, omega0), n)
                numbers[f"{fig_name}_b1_{b1:g}_N{n}"] = (float(r.growth_rate), bool(r.unstable))
                cells.append(f"{md.fmt(r.growth_rate, 3)}{' U' if r.unstable else ''}")
            rows.append([fig_name, md.fmt(b1), "yes" if b0 + b1 >= 1 else "no"] + cells)
    parts.append(
        "Floquet growth rates ln max|mu| / period [1/tau] of the linearized string for the figure cases "
        "(U: unstable):\n\n"
        + md.table(["figure", "b1", "c >= 1 part of the time"] + [f"N = {n}" for n in settings.floquet_modes], rows))
    check_n = 8
    g_tr = _transient_growth(Harmonic(b0, 0.6, F.FIG9_OMEGA0), check_n, 20 * 2 * math.pi / F.FIG9_OMEGA0)
    g_fl = st.floquet(Harmonic(b0, 0.6, F.FIG9_OMEGA0), check_n).growth_rate
    numbers["transient_vs_floquet"] = (g_tr, float(g_fl))
    parts.append(f"Cross-check, Fig. 9 b1 = 0.6, N = {check_n}: growth of a linear transient (RK4, k1 = 0) "
                 f"{md.fmt(g_tr, 4)} against the Floquet rate {md.fmt(g_fl, 4)}.")
    nl_rows = []
    for name in ("fig9", "fig10", "fig9_converged", "fig10_converged"):
        data = figs.get(name)
        if data is None:
            continue
        for s in data.series:
            f1 = s.values["f1"]
            q = max(2, len(f1) // 5)
            ratio = float(np.abs(f1[-q:]).max() / np.abs(f1[:q]).max())
            s.info["growth_ratio"] = ratio
            if name.endswith("converged") and s is not case_runs(data, s.case)[-1]:
                continue
            nl_rows.append([name.replace("_converged", ""), s.case, s.n_modes, md.fmt(ratio, 3),
                            md.fmt(s.info.get("converged"))])
    numbers["nonlinear_growth"] = nl_rows
    grows = [r for r in nl_rows if float(r[3]) > 1.0]
    numbers["n_growing"] = len(grows)
    k_nl = 3.0 / 8.0 * F.K1 ** 2 * math.pi ** 4 * F.F1_LARGE ** 2
    k_lin = math.pi ** 2 * (1 - b0 ** 2)
    unstable_cases = sorted({k.rsplit("_N", 1)[0] for k, v in numbers.items()
                             if isinstance(v, tuple) and len(v) == 2 and isinstance(v[1], bool) and v[1]})
    parts.append(
        "The nonlinear transients of the figures (f1(0) = 0.05, k1 = 20): max|f1| in the last fifth of the span "
        "over that in the first fifth:\n\n"
        + md.table(["figure", "case", "N", "growth ratio", "converged"], nl_rows)
        + f"\n\n{len(grows)} of {len(nl_rows)} runs grow. At this amplitude the one-mode hardening stiffness "
        f"3/8 k1^2 pi^4 f1(0)^2 = {k_nl:.1f} exceeds the linear one pi^2 (1 - b0^2) = {k_lin:.2f}: the string is "
        "detuned from the linear resonances and the viscoelastic dissipation removes energy, so over this span "
        "the nonlinear amplitudes do not grow as the paper says; these runs are also outside the converged "
        "regime (docs/model.md 6). The linearized string (Floquet) is unstable for "
        + _floquet_summary(numbers, settings.floquet_modes) + "; stable otherwise.")
    numbers["unstable_linear_cases"] = unstable_cases
    verdict = ("Omega0 and 2 Omega0 both excite: " + ("holds" if numbers.get("both_frequencies_resonate") else "not shown")
               + f"; growing transients in Figs. 9/10: {len(grows)} of {len(nl_rows)} runs (not reproduced as stated)")
    headline = (f"growth x{numbers['tongue_scaling']['Omega0 ~ 2 omega_1 (Omega0 terms)'][0]:.2f} (2 omega_1) and "
                f"x{numbers['tongue_scaling']['Omega0 ~ omega_1 (2 Omega0 term)'][0]:.2f} (omega_1) per doubled b1; "
                f"{len(grows)}/{len(nl_rows)} figure transients grow"
                if numbers.get("tongue_scaling") and all(numbers["tongue_scaling"].values())
                else f"{len(grows)}/{len(nl_rows)} figure transients grow")
    return Item("conclusion-4", "Conclusion 4: parametric excitation at Omega0 and 2 Omega0, unstable transients",
                "“The parametric excitation occurs at both frequencies Omega0 and 2 Omega0 of the harmonic "
                "variation of the axially traveling velocity. The transient amplitudes increase with time and "
                "the string system is unstable.” (Figs. 9, 10)",
                "\n\n".join(parts), verdict, ["fig9", "fig10", "fig9_converged", "fig10_converged"], numbers,
                headline)


def _floquet_summary(numbers, modes) -> str:
    """Per figure case: at which N the linearized string is unstable, and how the rate moves with N."""
    out = []
    for fig_name, b1s in (("fig9", F.FIG9_B1), ("fig10", F.FIG10_B1)):
        for b1 in b1s:
            res = [(n, *numbers[f"{fig_name}_b1_{b1:g}_N{n}"]) for n in modes if f"{fig_name}_b1_{b1:g}_N{n}" in numbers]
            uns = [(n, g) for n, g, u in res if u]
            if not uns:
                continue
            text = f"{fig_name} b1 = {b1:g} at N = {', '.join(str(n) for n, _ in uns)}"
            if len(uns) == len(res):
                text += " (all N)"
            growth = [g for _, g in uns]
            if _max_speed(b1) >= 1.0 and len(growth) > 1 and all(b > a for a, b in zip(growth, growth[1:])):
                text += (f", growth rising with N ({md.fmt(growth[0], 2)} -> {md.fmt(growth[-1], 2)}): the supercritical "
                         "excursions (c >= 1) make the linear problem ill-posed, no N converges")
            elif len(uns) < len(res):
                text += ", not at the other N: the instability is not converged in N"
            out.append(text)
    return "; ".join(out) if out else "none of the figure cases"


def _max_speed(b1):
    """b0 + |b1|: the largest speed of the harmonic law of Figs. 9 and 10."""
    return F.B0 + abs(b1)


def _tongue(n_modes, b1, centre, half_width, points=1001):
    """(low, high, max growth) of the unstable interval holding the fastest growth within
    centre +- half_width (b0 = 0.5), from a scan of ``points``; None if all stable."""
    omega = np.linspace(centre - half_width, centre + half_width, points)
    summ = st.summarize(st.monodromy_batch(n_modes, b0=F.B0, b1=b1, Omega0=omega), modes=False)
    g, u = np.asarray(summ.growth_rate), np.asarray(summ.unstable)
    i = int(np.argmax(g))
    if not u[i]:
        return None
    a, b = i, i
    while a > 0 and u[a - 1]:
        a -= 1
    while b < points - 1 and u[b + 1]:
        b += 1
    step = omega[1] - omega[0]
    return (float(omega[a] - 0.5 * step), float(omega[b] + 0.5 * step), float(g[i]))


def _nearest_resonance(omega0, wn):
    """Label of the combination (omega_i + omega_j) / k closest to omega0, k = 1, 2."""
    best = None
    for k in (1, 2):
        for i in range(min(len(wn), 4)):
            for j in range(i, min(len(wn), 4)):
                val = (wn[i] + wn[j]) / k
                lab = (f"2 omega_{i + 1}" if i == j else f"omega_{i + 1} + omega_{j + 1}") + ("" if k == 1 else " (/2)")
                if i == j and k == 2:
                    lab = f"omega_{i + 1}"
                if best is None or abs(val - omega0) < best[0]:
                    best = (abs(val - omega0), lab, val)
    return f"{best[1]} = {best[2]:.3f}"


# =============================================================================================
# Section 6 trends
# =============================================================================================

def trend_modes(figs, settings: ReportSettings) -> Item:
    """Fig. 4: more terms improve the result; measured against the finest N (and the FD reference)."""
    paper = figs["fig4"]
    conv = figs.get("fig4_converged")
    numbers = {}
    rows = []
    fin = conv.series[-1] if conv else None
    for s in paper.series:
        if fin is None:
            continue
        err = float(np.abs(s.values["f1"] - fin.values["f1"]).max() / F.F1_SMALL)
        numbers[f"N{s.n_modes}"] = err
        rows.append([s.n_modes, md.fmt(err, 3)])
    for s in (conv.series if conv else []):
        if s.n_modes > 4:
            err = float(np.abs(s.values["f1"] - fin.values["f1"]).max() / F.F1_SMALL)
            rows.append([f"{s.n_modes}{' (finest)' if s is fin else ''}",
                         md.fmt(err, 3) if s is not fin else f"{md.fmt(s.info['diff_to_next_finest'], 2)} (vs N = {conv.series[-2].n_modes})"])
    improves = all(numbers[f"N{a}"] > numbers[f"N{b}"] for a, b in zip((2, 3), (3, 4))) if numbers else False
    text = ("Max |f1 - f1(finest N)| over the span, relative to f1(0) = 0.01:\n\n" + md.table(["N", "error"], rows))
    if fin is not None:
        text += (f"\n\nThe finest run (N = {fin.n_modes}) is "
                 + (f"converged to {CONVERGENCE_TOLERANCE:g} by the truncation-error estimate over the whole span."
                    if fin.info["converged"] else
                    f"above the tolerance {CONVERGENCE_TOLERANCE:g} by the truncation-error estimate from tau = "
                    f"{fin.info['unconverged_from']:.2f} (largest {md.fmt(fin.info['truncation_max'], 2)}"
                    + (f"; no N converges from tau = {fin.info['not_converging_from']:.2f}"
                       if fin.info["not_converging_from"] is not None else "")
                    + "): the local-strain solution steepens slowly even at f1(0) = 0.01 (docs/model.md 6)."))
    if settings.reference_check and fin is not None:
        from ..reference.solver import solve_reference_extrapolated
        import warnings
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ref = solve_reference_extrapolated(F.K1, F.K2, F.K3, [F.F1_SMALL], [0.0], paper.x,
                                               excitation=Constant(F.SPEED), n_intervals=256, n_out=2)
        d_fin = float(np.abs(fin.values["f1"] - ref.f[:, 0]).max() / F.F1_SMALL)
        d_paper = float(np.abs(paper.series[-1].values["f1"] - ref.f[:, 0]).max() / F.F1_SMALL)
        numbers["reference"] = {"finest": d_fin, "paper_N4": d_paper,
                                "reference_error": float(ref.error_estimate[0] / F.F1_SMALL)}
        text += (f"\n\nIndependent check: the finite-difference reference (`viscostring.reference.solver`, J = 256/512 "
                 f"Richardson-extrapolated, its error estimate {md.fmt(numbers['reference']['reference_error'], 2)} of f1(0)) "
                 f"differs from N = {fin.n_modes} by {md.fmt(d_fin, 2)} and from the paper's N = 4 by {md.fmt(d_paper, 2)} "
                 "of f1(0) over the span.")
    text += ("\n\nSo two to four terms agree qualitatively and each added term helps, as the paper says, but "
             f"N = 4 is still off by {md.fmt(numbers.get('N4'), 2)} of the amplitude by the end of the span.")
    return Item("trend-fig4", "Fig. 4: two-, three- and four-term approximations",
                "“While a qualitative agreement is evident among the two-term approximations, increasing the "
                "number of terms in the approximation improves the quantitative results.”",
                text, "holds; four terms are not converged" if improves else "NOT reproduced",
                ["fig4", "fig4_converged"], numbers)


def trend_step(figs) -> Item:
    """Fig. 5: the integral method's error grows with the step."""
    m = figs["fig5"].metrics
    e1, e2, lin = m["lee_rogers_0.01"]["max_error_f1"], m["lee_rogers_0.001"]["max_error_f1"], m["linear_0.01"]["max_error_f1"]
    rows = [[k.replace("_", " "), m[k]["step"], md.fmt(m[k]["max_error_f1"], 3), md.fmt(m[k]["max_error_f2"], 3)]
            for k in ("lee_rogers_0.01", "lee_rogers_0.001", "linear_0.01")]
    text = ("Max error against the differential method (ETDRK4) over the span, four modes, Fig. 4 case:\n\n"
            + md.table(["integral rule", "step", "error f1", "error f2"], rows)
            + f"\n\nThe Lee-Rogers error falls by {e1 / e2:.0f}x from step 0.01 to 0.001 (second order: 100x once "
            f"k3 d << 1; at k3 d = 10 the rule is outside its asymptotic range, docs/model.md 4). The reference's own "
            f"error: {md.fmt(m.get('reference_error_f1'), 1) if math.isfinite(m.get('reference_error_f1', float('nan'))) else 'not measured (quick)'}. The linear product-integration rule (our default) at "
            f"step 0.01 is {e1 / lin:.0f}x more accurate than Lee-Rogers at the same step.")
    return Item("trend-fig5", "Fig. 5: integral method against the differential method",
                "“The result clearly indicates that the error increases with increasing time step size.”",
                text, "holds" if e2 < e1 else "NOT reproduced", ["fig5"],
                {"lee_rogers_0.01": e1, "lee_rogers_0.001": e2, "linear_0.01": lin})


def trend_speed(figs) -> Item:
    """Fig. 6: an increase of the transport speed lowers the frequency."""
    paper = figs["fig6"]
    conv = figs.get("fig6_converged")
    rows, w_p, w_f = [], [], []
    for s, c in zip(paper.series, F.FIG6_SPEEDS):
        fin = case_runs(conv, s.case)[-1] if conv else None
        w_p.append(s.info["frequency"])
        if fin:
            w_f.append(fin.info["frequency"])
        rows.append([f"{c:g}", md.fmt(s.info["frequency"], 5), md.fmt(fin.info["frequency"], 5) if fin else "-",
                     md.fmt(math.pi * (1 - c * c), 5), md.fmt(math.pi * math.sqrt(1 - c * c), 5),
                     f"{fin.n_modes}: {case_status(fin)} ({md.fmt(fin.info['diff_to_next_finest'], 2)})" if fin else "-"])
    falls = _monotone(w_p, increasing=False) and (not w_f or _monotone(w_f, increasing=False))
    text = ("Mean frequency of f1 (zero crossings), f1(0) = 0.01:\n\n"
            + md.table(["c", f"omega, N = {paper.series[0].n_modes}", "omega, finest N", "linear pi (1 - c^2)",
                      "one-mode pi sqrt(1 - c^2)", "finest N: status (N-difference of f1)"], rows)
            + "\n\nThe frequency falls with speed, following the linear value pi (1 - c^2) plus a hardening shift "
            "from the amplitude; the shift grows with c because the linear stiffness pi^2 (1 - c^2) shrinks while "
            "the nonlinear one does not. The one-mode value pi sqrt(1 - c^2) is wrong for c > 0 (docs/model.md 7.1). "
            "At c = 0.5 and 0.8 the amplitudes are not converged in N over tau <= 10 (slope shocks form sooner "
            "at high speed), but the frequency trend is far larger than its N-dependence.")
    return Item("trend-speed", "Section 6.1 (Fig. 6): speed lowers the frequency",
                "“An increase in transport speed is related to a decrease in vibration frequency.”",
                text, "holds" if falls else "NOT reproduced", ["fig6", "fig6_converged"],
                {"paper": w_p, "finest": w_f, "falls": falls})


# =============================================================================================
# docs/model.md section 7
# =============================================================================================

def check_linear_frequencies() -> Item:
    """7.1: omega_n = n pi (1 - c^2), approached from above."""
    rows, worst, above = [], {}, True
    for c in (0.2, 0.5, 0.8):
        exact = np.pi * np.arange(1, 4) * (1 - c * c)
        for n in (1, 4, 16, 64):
            w = linear_frequencies(n, c)[:3]
            err = (w - exact[:w.size]) / exact[:w.size]
            above &= bool(np.all(err >= -1e-12))
            worst[(c, n)] = float(np.abs(err).max())
            rows.append([f"{c:g}", n, ", ".join(f"{x:.6f}" for x in w), ", ".join(f"{x:.6f}" for x in exact[:w.size]),
                         md.fmt(np.abs(err).max(), 2)])
    text = md.table(["c", "N", "omega_1..3 (Galerkin)", "n pi (1 - c^2)", "max rel. error"], rows)
    ok = above and worst[(0.8, 64)] < 1e-3
    text += (f"\n\nAll Galerkin frequencies lie above the exact ones ({'yes' if above else 'NO'}); N = 64 is within "
             f"{md.fmt(max(worst[(c, 64)] for c in (0.2, 0.5, 0.8)), 2)}; one mode gives pi sqrt(1 - c^2).")
    return Item("check-7.1", "7.1 Linear frequencies", "omega_n = n pi (1 - c^2); Galerkin converges from above.",
                text, "passes" if ok else "FAILS", ["fig6"], {"errors": {f"{k[0]}_{k[1]}": v for k, v in worst.items()}})


def check_energy(settings: ReportSettings) -> Item:
    """7.2 and 7.3: H conserved (elastic), W non-increasing with a closed budget (three-parameter)."""
    n, span = settings.energy_modes, settings.energy_span
    tau = np.linspace(0.0, span, 51)
    steps = (0.004, 0.002, 0.001)
    drifts = []
    for d in steps:
        res = simulate(StringModel(n, Elastic(20.0), excitation=Constant(0.3)), [0.01], None, tau, max_step=d,
                       energy=True, warn=False)
        drifts.append(float(np.abs(res.energy - res.energy[0]).max() / res.energy[0]))
    model = StringModel(n, ThreeParameterDifferential(20.0, 0.5, 10.0), excitation=Constant(0.2),
                        track_dissipation=True)
    res = simulate(model, [0.02], None, tau, max_step=0.002, energy=True, warn=False)
    W, D = res.energy, res.dissipated
    rise = float(max(0.0, np.diff(W).max()) / W[0])
    budget = float(np.abs(W + D - W[0]).max() / W[0])
    loss = float(1 - W[-1] / W[0])
    ratios = [drifts[i] / drifts[i + 1] for i in range(len(drifts) - 1)]
    text = (f"7.2, elastic, local strain, k1 = 20, c = 0.3, f1(0) = 0.01, N = {n}, tau <= {span:g}: relative drift "
            f"of H {', '.join(md.fmt(x, 2) for x in drifts)} at steps {', '.join(str(d) for d in steps)} (ratios "
            f"{', '.join(f'{r:.1f}' for r in ratios)} per halving; RK4 is fourth order, >= 16): the semi-discrete "
            "system conserves H, the drift is the integrator's alone.\n\n"
            f"7.3, three-parameter (differential form), k3 = 10, c = 0.2: W falls by {100 * loss:.2f} % over the "
            f"span, its largest rise between outputs is {md.fmt(rise, 2)} of W(0), and W + dissipated - W(0) stays "
            f"within {md.fmt(budget, 2)} of W(0).")
    ok = drifts[-1] < 1e-6 and all(r > 12.0 for r in ratios) and budget < 1e-7 and rise < 1e-10
    return Item("check-7.2-7.3", "7.2 / 7.3 Energy H and dissipation identity W",
                "H conserved for the elastic law at constant c, T; dW/dtau = -k1^2 k2 k3 int (e - z)^2 dx <= 0.",
                text, "passes" if ok else "FAILS", [],
                {"H_drift": drifts, "W_rise": rise, "W_budget": budget, "W_loss": loss})


def _period(model, a, guess, d=1e-3):
    st = Stepper(model, [a], None, max_step=d)
    st.advance_to(0.9 * guess)
    saved = st.get_state()

    def df(t):
        st.set_state(saved)
        st.advance_to(t)
        return st.df[0]

    lo, hi = 0.9 * guess, 1.1 * guess
    flo = df(lo)
    for _ in range(45):
        mid = 0.5 * (lo + hi)
        fm = df(mid)
        if fm * flo > 0:
            lo, flo = mid, fm
        else:
            hi = mid
    return 0.5 * (lo + hi)


def check_elliptic() -> Item:
    """7.4: one-mode elastic period against 4 K(m) / lam."""
    from scipy.special import ellipk
    rows, worst = [], 0.0
    for strain, coeff in (("local", 3.0 / 8.0), ("averaged", 0.25)):
        for a in (0.01, 0.05):
            alpha = coeff * 400.0 * np.pi ** 4
            lam = math.sqrt(np.pi ** 2 + alpha * a * a)
            m = alpha * a * a / (2 * lam * lam)
            exact = 4 * ellipk(m) / lam
            got = _period(StringModel(1, Elastic(20.0), strain=strain), a, exact)
            err = abs(got - exact) / exact
            worst = max(worst, err)
            rows.append([strain, f"{coeff:g}", a, f"{exact:.10f}", f"{got:.10f}", md.fmt(err, 2)])
    text = (md.table(["strain", "cubic coefficient / (k1^2 pi^4)", "f1(0)", "4 K(m) / lam", "measured period", "rel. error"], rows)
            + "\n\nk1 = 20, c = 0; period = time of the second zero of f' (bisection on restored states, RK4 step 1e-3).")
    return Item("check-7.4", "7.4 One-mode period (elliptic integral)", "Period 4 K(m)/lam, lam^2 = w0^2 + alpha a^2, "
                "m = alpha a^2 / (2 lam^2); alpha = 3/8 k1^2 pi^4 (local), 1/4 k1^2 pi^4 (averaged).",
                text, "passes" if worst < 1e-8 else "FAILS", [], {"worst": worst})


def check_tension_floquet() -> Item:
    """7.5: tension tongue at Omega = 2 n pi (1 - b0^2)."""
    b0, nu, n_modes = 0.3, 0.01, 12
    centre = 2 * math.pi * (1 - b0 * b0)
    half = nu * abs(math.sin(math.pi * b0)) / (2 * b0)
    growth_theory = nu * abs(math.sin(math.pi * b0)) / (4 * b0)
    offsets = np.array([0.0, -0.8, 0.8, -1.2, 1.2])
    summ = st.summarize(st.monodromy_batch(n_modes, b0=b0, nu=nu, Omega_f=centre + offsets * half), modes=False)
    g = np.asarray(summ.growth_rate)
    u = np.asarray(summ.unstable)
    text = (f"b0 = {b0}, nu = {nu}, N = {n_modes}, n = 1: growth at the centre Omega_f = {centre:.5f}: {md.fmt(g[0], 4)} "
            f"against nu |sin(pi b0)| / (4 b0) = {md.fmt(growth_theory, 4)} ({100 * (g[0] / growth_theory - 1):+.1f} %); "
            f"at +-0.8 half-widths: {'unstable' if u[1] and u[2] else 'NOT unstable'} (growth {md.fmt(g[1], 3)}, {md.fmt(g[2], 3)}); "
            f"at +-1.2 half-widths: {'stable' if not (u[3] or u[4]) else 'NOT stable'}.")
    ok = abs(g[0] / growth_theory - 1) < 0.05 and u[1] and u[2] and not u[3] and not u[4]
    return Item("check-7.5", "7.5 Tension fluctuation (Floquet)",
                "Unstable for |Omega - 2 n pi (1 - b0^2)| < nu |sin(n pi b0)| / (2 b0), growth nu |sin(n pi b0)| / (4 b0) at the centre.",
                text, "passes" if ok else "FAILS", [], {"growth": float(g[0]), "theory": growth_theory,
                                                       "unstable": [bool(x) for x in u]})


def check_speed_floquet(parametric: Item) -> Item:
    """7.6: principal speed resonance near 2 omega_n (read from the scan of conclusion 4)."""
    scan = parametric.numbers["scan_N2"]
    w = linear_frequencies(2, F.B0)
    widest = max(scan, key=lambda iv: iv[1] - iv[0])
    inside = widest[0] <= 2 * w[0] <= widest[1]
    text = (f"Two modes, b0 = 0.5, b1 = 0.1: the widest unstable interval is Omega0 in [{widest[0]:.3f}, {widest[1]:.3f}] "
            f"(max growth {md.fmt(widest[2], 3)}), which {'contains' if inside else 'does NOT contain'} 2 omega_1 = "
            f"{2 * w[0]:.4f}. Further (narrow) intervals: "
            + ", ".join(f"[{a:.3f}, {b:.3f}]" for a, b, _, _ in scan if (a, b) != (widest[0], widest[1]))
            + ". With many modes the evenly spaced spectrum couples ladders of modes (the N = 8 scan of "
            "conclusion 4), so only the location is compared here, not a single-mode width.")
    return Item("check-7.6", "7.6 Speed fluctuation (Floquet)",
                "Principal resonances near Omega0 = 2 omega_n, also summation resonances.",
                text, "passes" if inside else "FAILS", ["fig9", "fig10"], {"widest": widest, "contains": inside})


def check_decay() -> Item:
    """7.7: the linear part is undamped; free vibration decays algebraically."""
    tau = np.linspace(0.0, 40.0, 4001)
    lin = simulate(StringModel(1, ThreeParameter(0.0, 0.5, 10.0)), [0.01], None, tau, max_step=0.01, warn=False)
    lin_dev = float(abs(np.abs(lin.f[3000:, 0]).max() / 0.01 - 1))
    res = simulate(StringModel(1, ThreeParameter(20.0, 0.5, 10.0), strain="averaged"), [0.05], None, tau,
                   max_step=0.01, warn=False)
    starts = np.arange(0, 4000, 400)
    t_mid = tau[starts + 50]
    amp = np.array([np.abs(res.f[i:i + 100, 0]).max() for i in starts])
    # algebraic a0 / sqrt(1 + kappa tau): 1/A^2 linear in tau; exponential: log A linear in tau
    def resid(y, x):
        p = np.polyfit(x, y, 1)
        return float(np.abs(np.polyval(p, x) - y).max() / np.abs(y).max())
    r_alg = resid(amp ** -2, t_mid)
    r_exp = resid(np.log(amp), t_mid)
    rates = -np.diff(np.log(amp))
    text = (f"k1 = 0 (linear, k3 = 10): after tau = 30 the amplitude is 0.01 x (1 {'+' if lin_dev >= 0 else ''}{md.fmt(lin_dev, 2)}), "
            f"no decay. Nonlinear (k1 = 20, k2 = 0.5, k3 = 10, averaged strain, one mode, f1(0) = 0.05, tau <= 40): "
            f"window amplitudes {', '.join(f'{a:.4f}' for a in amp[::3])} ...; the decay rate per window falls from "
            f"{md.fmt(rates[0], 3)} to {md.fmt(rates[-1], 3)}. A straight-line fit of 1/A^2 against tau (algebraic law "
            f"a0 / sqrt(1 + kappa a0^2 tau)) leaves a max residual {md.fmt(r_alg, 2)}, of log A (exponential) {md.fmt(r_exp, 2)}.")
    ok = lin_dev < 1e-6 and rates[-1] < 0.6 * rates[0]
    return Item("check-7.7", "7.7 Algebraic decay", "The linear part is undamped; free vibration decays like "
                "a0 / sqrt(1 + const a0^2 tau), not exponentially.", text, "passes" if ok else "FAILS", [],
                {"linear_deviation": lin_dev, "rates": rates.tolist(), "residual_algebraic": r_alg,
                 "residual_exponential": r_exp})


# =============================================================================================
# Misprints
# =============================================================================================

def _fit(values, monomials):
    A = np.column_stack(monomials)
    coef, *_ = np.linalg.lstsq(A, values, rcond=None)
    return coef, float(np.abs(A @ coef - values).max() / np.abs(values).max())


def erratum_coefficients() -> Item:
    """Eq. 15 / 17 elastic coefficients and the eq. 15 hereditary term, fitted from the model's Q."""
    rng = np.random.default_rng(1997)
    k1, k2 = 3.0, 0.5
    model = StringModel(2, Elastic(k1))
    p4 = np.pi ** 4
    samples = rng.uniform(-0.02, 0.02, size=(40, 4))
    q_el, q_vis = [], []
    for f1, f2, g1, g2 in samples:
        f = np.array([f1, f2])
        e, vx = model.strain(f)
        q_el.append(-model.generalized_force(f, k1 ** 2 * e, vx) / (k1 ** 2 * p4))
        e_hist, _ = model.strain(np.array([g1, g2]))     # a history strain, h = e(g)
        q_vis.append(model.generalized_force(f, -k1 ** 2 * k2 * e_hist, vx) / (k1 ** 2 * k2 * p4))
    q_el, q_vis = np.array(q_el), np.array(q_vis)
    f1, f2, g1, g2 = samples.T
    el_terms = [f1 ** 3, f1 * f2 ** 2, f1 ** 2 * f2, f2 ** 3]
    el1, r1 = _fit(q_el[:, 0], el_terms)
    el2, r2 = _fit(q_el[:, 1], el_terms)
    vis_terms = [f1 * g1 ** 2, f2 * g1 * g2, f1 * g2 ** 2, f2 * g1 ** 2, f1 * g1 * g2, f2 * g2 ** 2]
    vi1, r3 = _fit(q_vis[:, 0], vis_terms)
    vi2, r4 = _fit(q_vis[:, 1], vis_terms)
    el_rows = [
        ["Q1: f1^3", md.fmt(el1[0], 6), "3/8", "3/4 (eq. 15: 3/2 x 1/2)", "3/16"],
        ["Q1: f1 f2^2", md.fmt(el1[1], 6), "3", "6 (3/2 x 4)", "3/2"],
        ["Q2: f1^2 f2", md.fmt(el2[2], 6), "3", "6 (3/2 x 4)", "3/2"],
        ["Q2: f2^3", md.fmt(el2[3], 6), "6", "12 (3/2 x 8)", "3"],
    ]
    vis_rows = [
        ["Q1: f1 g1^2", md.fmt(vi1[0], 6), "3/8", "3/4 f1^2 g1^2 (extra f1)"],
        ["Q1: f2 g1 g2", md.fmt(vi1[1], 6), "2", "4"],
        ["Q1: f1 g2^2", md.fmt(vi1[2], 6), "1", "2"],
        ["Q2: f2 g1^2", md.fmt(vi2[3], 6), "1", "2"],
        ["Q2: f1 g1 g2", md.fmt(vi2[4], 6), "2", "4"],
        ["Q2: f2 g2^2", md.fmt(vi2[5], 6), "6", "12"],
    ]
    others = max(abs(el1[2]), abs(el1[3]), abs(el2[0]), abs(el2[1]), abs(vi1[3]), abs(vi1[4]), abs(vi1[5]),
                 abs(vi2[0]), abs(vi2[1]), abs(vi2[2]))
    expected = np.array([3 / 8, 3, 3, 6, 3 / 8, 2, 1, 1, 2, 6])
    got = np.array([el1[0], el1[1], el2[2], el2[3], vi1[0], vi1[1], vi1[2], vi2[3], vi2[4], vi2[5]])
    dev = float(np.abs(got - expected).max())
    text = ("Least-squares fit of the model's generalized force (exact quadrature of the pointwise stress, "
            "docs/model.md 3) on 40 random two-mode states, elastic part Q / (-k1^2 pi^4):\n\n"
            + md.table(["term", "fitted", "correct", "printed eq. 15", "printed eq. 17"], el_rows)
            + "\n\nHereditary part: with s = k1^2 e - k1^2 k2 h and h the Lee-Rogers sum of the history strain "
            "e(g) = V_x(g)^2 / 2 (g = the amplitudes at the history points, the sum's weights "
            "exp(-k3(tau - tau_{r+1})) - exp(-k3(tau - tau_r)) and the average (e_{r+1} + e_r)/2), the force is "
            "+k1^2 k2 pi^4 times\n\n"
            + md.table(["term", "fitted", "correct", "printed eq. 15 (per [x(r+1) + x(r)] = 2 x average)"], vis_rows)
            + f"\n\nFit residuals <= {md.fmt(max(r1, r2, r3, r4), 2)}; the terms absent from the correct forms fit to "
            f"<= {md.fmt(others, 2)}; max deviation of the fitted from the correct coefficients {md.fmt(dev, 2)}. "
            "So eq. 15 is twice too large in both its elastic and its hereditary part (its bracket "
            "[f(tau_{r+1}) f(tau_{r+1}) + f(tau_r) f(tau_r)] lacks the 1/2 of eq. 11), and its first row has one "
            "f1 too many in the 3/8 term; eq. 17 is twice too small. The correct two-mode right sides: "
            "Q1 = -k1^2 pi^4 (3/8 f1^3 + 3 f1 f2^2) + k1^2 k2 pi^4 sum_r w_r [3/8 f1 <f1^2> + 2 f2 <f1 f2> + f1 <f2^2>], "
            "Q2 = -k1^2 pi^4 (3 f1^2 f2 + 6 f2^3) + k1^2 k2 pi^4 sum_r w_r [f2 <f1^2> + 2 f1 <f1 f2> + 6 f2 <f2^2>], "
            "<x> = (x(tau_{r+1}) + x(tau_r)) / 2.")
    ok = dev < 1e-9 and others < 1e-9
    return Item("erratum-eq15-17", "Eq. 15 and 17: nonlinear coefficients",
                "Printed: eq. 15 -3/2 k1^2 pi^4 (1/2 f1^3 + 4 f1 f2^2), (4 f1^2 f2 + 8 f2^3) with the hereditary "
                "bracket {2 f2[..] + f1[f2^2 .. + 3/8 f1[f1^2 ..]]}; eq. 17 (3/16 f1^3 + 3/2 f1 f2^2), (3/2 f1^2 f2 + 3 f2^3).",
                text, "misprint confirmed; corrected" if ok else "NOT confirmed", [],
                {"elastic_Q1": el1.tolist(), "elastic_Q2": el2.tolist(), "hereditary_Q1": vi1.tolist(),
                 "hereditary_Q2": vi2.tolist(), "deviation": dev, "absent_terms": float(others)})


def erratum_relaxation() -> Item:
    """Eq. 13 and A3: the relaxation modulus and the differential law."""
    E1, E2 = 3.0e10, 3.0e10
    eta2 = 300e6 * 86400.0                     # 300 MPa day in Pa s
    phys = PhysicalParameters.from_nondimensional(ND(20.0, 0.5, 1000.0), L=1.0, rho=7860.0, A=1.0e-6, T0=100.0)
    nd = phys.to_nondimensional()
    t = np.linspace(0, 5, 101) * phys.eta2 / (phys.E1 + phys.E2)
    a8 = (phys.E1 * phys.E2 / (phys.E1 + phys.E2) + phys.E1 ** 2 / (phys.E1 + phys.E2)
          * np.exp(-(phys.E1 + phys.E2) * t / phys.eta2)) / phys.E1
    ours = three_parameter_relaxation(nd.k2, nd.k3)(phys.tau(t))
    dev13 = float(np.abs(a8 - ours).max())
    # step response of sigma + p sigma' = q0 e + q1 e': sigma(0+) = q1/p, sigma(inf) = q0, rate 1/p
    p_ok, q0_ok, q1_ok = eta2 / (E1 + E2), E1 * E2 / (E1 + E2), E1 * eta2 / (E1 + E2)
    p_pr, q0_pr, q1_pr = (E1 + E2) / eta2, E1, E1 * E2 / eta2
    text = ("Eq. 13 as printed, exp(-(E1+E2) t / eta2^2), has an exponent with units (Pa x s) / (Pa s)^2 = "
            "1/(Pa s): not dimensionless. The corrected exp(-(E1+E2) t / eta2) (as eq. A8) is what the model "
            f"uses: E(t)/E(0) from eq. A8 in SI units against the model's (1 - k2) + k2 exp(-k3 tau) after the "
            f"scaling of docs/model.md 1: max difference {md.fmt(dev13, 2)}. With the paper's E1 = E2 = 30 000 MPa, "
            f"eta2 = 300 MPa day the relaxation time is eta2/(E1+E2) = {300 / 60000:g} day = {300 / 60000 * 1440:.1f} min.\n\n"
            "Eq. A3 written as sigma + p sigma' = q0 e + q1 e' has the unit-step relaxation "
            "sigma(t) = q0 + (q1/p - q0) exp(-t/p):\n\n"
            + md.table(["form", "p", "E(0+) = q1/p", "E(inf) = q0", "relaxation rate 1/p"],
                     [["printed: sigma + (E1+E2)/eta2 sigma' = E1 e + E1 E2/eta2 e'", f"{md.fmt(p_pr, 3)} 1/s (not a time)",
                       f"{q1_pr / p_pr / 1e6:.0f} MPa", f"{q0_pr / 1e6:.0f} MPa", "-"],
                      ["corrected: sigma + eta2/(E1+E2) sigma' = E1E2/(E1+E2) e + E1 eta2/(E1+E2) e'",
                       f"{p_ok:.0f} s", f"{q1_ok / p_ok / 1e6:.0f} MPa", f"{q0_ok / 1e6:.0f} MPa",
                       f"(E1+E2)/eta2 = {1 / p_ok:.3g} 1/s"]])
            + "\n\nThe printed A3 swaps the glassy (E1) and relaxed (E1E2/(E1+E2)) moduli and is dimensionally "
            "inconsistent; the corrected form reproduces eq. A8 (E(0) = E1, E(inf) = E1/2, the paper's Fig. 3).")
    return Item("erratum-eq13-A3", "Eq. 13 and eq. A3: relaxation modulus and differential law",
                "Printed eq. 13: E(t) = E1E2/(E1+E2) + E1^2/(E1+E2) exp(-(E1+E2) t / eta2^2); eq. A3: "
                "sigma + (E1+E2)/eta2 sigma' = E1 e + E1 E2/eta2 e'.",
                text, "misprints confirmed; corrected" if dev13 < 1e-12 else "NOT confirmed", ["fig3"],
                {"eq13_deviation": dev13})


def erratum_acceleration() -> Item:
    """Eq. 16b: c' of c = b0 + b1 sin(Omega0 tau)."""
    b0, b1, om = F.B0, 0.4, F.FIG9_OMEGA0
    tau = np.linspace(0.1, 5.0, 200)
    h = 1e-5
    fd = np.array([(Harmonic(b0, b1, om).at(t + h)[0] - Harmonic(b0, b1, om).at(t - h)[0]) / (2 * h) for t in tau])
    exact = np.array([Harmonic(b0, b1, om).at(t)[1] for t in tau])
    printed = 0.5 * b1 ** 2 * om * np.sin(2 * om * tau)
    e_ok = float(np.abs(exact - fd).max())
    e_pr = float(np.abs(printed - fd).max())
    text = (f"b0 = 0.5, b1 = 0.4, Omega0 = {om:.4f}: max |c' - central difference of c| = {md.fmt(e_ok, 2)} for "
            f"b1 Omega0 cos(Omega0 tau) (the model's), {md.fmt(e_pr, 3)} for the printed 1/2 b1^2 Omega0 sin(2 Omega0 tau) "
            f"(amplitude of c' is b1 Omega0 = {b1 * om:.3f}). The printed form looks like the derivative of "
            "part of c^2 (eq. 16c), not of c.")
    return Item("erratum-eq16b", "Eq. 16b: the acceleration", "Printed: xi_tautau = 1/2 beta1^2 Omega0 sin(2 Omega0 tau).",
                text, "misprint confirmed; corrected" if e_ok < 1e-8 < e_pr else "NOT confirmed", ["fig9", "fig10"],
                {"exact_error": e_ok, "printed_error": e_pr})


def erratum_values() -> Item:
    """Section 6 physical values vs the nondimensional ones of the figures."""
    E1 = E2 = 3.0e10
    eta2 = 300e6 * 86400.0
    T0, rho, L = 100.0, 7860.0, 1.0
    A = 400.0 * T0 / E1                          # the area that gives k1 = 20
    phys = PhysicalParameters(L=L, rho=rho, A=A, E1=E1, E2=E2, eta2=eta2, T0=T0)
    nd = phys.to_nondimensional()
    eta_needed = (E1 + E2) * L / (1000.0 * phys.wave_speed)
    text = (f"With T = 100 N, rho = 7860 kg/m^3, L = 1 m, E1 = E2 = 30 000 MPa, eta2 = 300 MPa day and the area "
            f"that gives k1 = 20 (A = {A:.3g} m^2, the paper gives none): c2 = {phys.wave_speed:.2f} m/s, "
            f"k1 = {nd.k1:.3g}, k2 = {nd.k2:.3g}, k3 = {md.fmt(nd.k3, 3)}; k3 = 1000 would need eta2 = {eta_needed:.3g} Pa s "
            f"= {eta_needed / 86400e6:.3g} MPa day. The figures therefore use the nondimensional values (k1 = 20, "
            f"k2 = 0.5, k3 = 1000) and so does this report.")
    return Item("erratum-values", "Section 6 values vs k3 = 1000",
                "E1 = E2 = 30 000 MPa, eta2 = 300 MPa day, T = 100 N, rho = 7860 kg/m^3 (section 6) alongside k3 = 1000.",
                text, f"inconsistent: k3 off by {math.log10(1000.0 / nd.k3):.1f} orders; nondimensional values used", [],
                {"k3_from_values": float(nd.k3), "eta2_needed": float(eta_needed)})


def erratum_tension() -> Item:
    """Eq. 6, 7 vs 15: sin or cos in the tension term."""
    text = ("T = T0 + T1 cos(omega_f t) gives T/T0 = 1 + nu cos(Omega_f tau), as in eq. 15 and 17; eq. 6, 7 (and "
            "12, 14) print -nu sin(Omega_f tau). The model uses the cosine (`excitation.Harmonic`). All of the "
            "paper's figures have nu = 0 (Fig. 4 caption: Omega_f = 0, v = 0), so the choice does not affect them; "
            "the Floquet check 7.5 uses the cosine.")
    return Item("erratum-tension", "Eq. 6, 7 vs 15: tension term", "sin(Omega_f tau) in eq. 6, 7, 12, 14; cos in eq. 15, 17.",
                text, "inconsistent in the paper; cosine used (no effect on the figures)", [])


# =============================================================================================
# The material frame (docs/material_frame.md)
# =============================================================================================

def _frame_trend(rows, frame, strain, cases, increasing):
    omegas = [next(r[f"omega_{frame}"] for r in rows if r["case"] == c and r["strain"] == strain) for c in cases]
    return _monotone(omegas, increasing), omegas


def frame_comparison(quick: bool = False) -> tuple[Item, list]:
    """The paper's Fig. 4/6 speeds and Fig. 7 rates in both frames of the hereditary law: the change
    of frequency and energy decay, and whether the paper's speed and k3 trends survive
    (``studies.frame_study``). Returns the Item and the rows (for the figures)."""
    rows = frame_study.measure(quick=quick)
    labels = [c[0] for c in frame_study.CASES]
    speed_cases, k3_cases = labels[:3], [labels[3], labels[4], labels[5]]
    k3_all = k3_cases + [labels[0]]              # k3 = 0.1, 1, 10 and the paper's 1000 (c = 0.2)
    table = [[r["case"], r["strain"], md.fmt(r["omega_spatial"], 6), md.fmt(r["omega_material"], 6),
              f"{r['domega_rel']:+.2e} ({md.fmt(r['domega_rel_N'], 1)})", md.fmt(r["decay_spatial"], 3),
              md.fmt(r["decay_material"], 3), f"{r['ddecay_rel']:+.2e} ({md.fmt(r['ddecay_rel_N'], 1)})",
              md.fmt(r["truncation_error"], 2), "yes" if r["converged"] else "**no**"] for r in rows]
    trends = {}
    for strain in frame_study.STRAINS:
        for frame in ("spatial", "material"):
            trends[("speed", frame, strain)] = _frame_trend(rows, frame, strain, speed_cases, increasing=False)
            trends[("k3", frame, strain)] = _frame_trend(rows, frame, strain, k3_cases, increasing=False)
            trends[("k3 to 1000", frame, strain)] = _frame_trend(rows, frame, strain, k3_all, increasing=False)
    survive = {kind: all(trends[(kind, "material", s)][0] == trends[(kind, "spatial", s)][0] == True  # noqa: E712
                         for s in frame_study.STRAINS) for kind in ("speed", "k3")}
    stiff = [r for r in rows if r["k3"] >= 1000.0]
    slow = [r for r in rows if r["k3"] < 1000.0]
    unconverged = [f"{r['case']} ({r['strain']})" for r in rows if not r["converged"]]
    resolved = [r for r in rows if abs(r["domega_rel"]) > r["domega_rel_N"] and abs(r["ddecay_rel"]) > r["ddecay_rel_N"]]

    def trend_text(kind, strain):
        out = []
        for frame in ("spatial", "material"):
            ok, w = trends[(kind, frame, strain)]
            out.append(f"{frame} {', '.join(f'{x:.5f}' for x in w)} ({'falls' if ok else 'does NOT fall'})")
        return "; ".join(out)

    n_lo = "8" if quick else "16"
    measured = (
        "Each case runs in both frames with the same Galerkin model (three-parameter differential law, ETDRK4, "
        f"d = {frame_study.STEP:g}, k1 = {frame_study.K1:g}, k2 = {frame_study.K2:g}, f1(0) = {frame_study.F1:g}, "
        f"tau <= {rows[0]['tau'][-1]:g}) at N = {n_lo} and {rows[0]['N']}; the table gives N = {rows[0]['N']}. "
        "omega: mean angular frequency of f1 (zero crossings). Decay: the mean loss rate of the span's vibration "
        "energy W (kinetic, tension and stored), -(dW/dtau) / W(0) by a least-squares line. Changes are material "
        "over spatial minus 1, with in brackets how much that change moves between the two N. 'error' is the "
        "largest estimated truncation error relative to the peak amplitude (the larger of the two frames); rows "
        f"above {CONVERGENCE_TOLERANCE:g} are not converged in N (`integrate.CONVERGENCE_TOLERANCE`): read them "
        "as indications only.\n\n"
        + md.table(["case", "strain", "omega spatial", "omega material", "d omega / omega (N)", "decay spatial",
                    "decay material", "d decay / decay (N)", "error", "converged in N"], table)
        + "\n\n"
        f"- At the paper's k3 = 1000 the frame hardly moves the frequency: |d omega / omega| <= "
        f"{md.fmt(max(abs(r['domega_rel']) for r in stiff if r['strain'] == 'averaged'), 2)} with the averaged strain, "
        f"<= {md.fmt(max(abs(r['domega_rel']) for r in stiff if r['strain'] == 'local'), 2)} with the local strain; "
        f"the energy decay changes by {md.fmt(min(abs(r['ddecay_rel']) for r in stiff if r['strain'] == 'averaged'), 2)}"
        f"-{md.fmt(max(abs(r['ddecay_rel']) for r in stiff if r['strain'] == 'averaged'), 2)} (averaged) and by "
        f"{md.fmt(min(abs(r['ddecay_rel']) for r in stiff if r['strain'] == 'local'), 2)}-"
        f"{md.fmt(max(abs(r['ddecay_rel']) for r in stiff if r['strain'] == 'local'), 2)} (local strain, not "
        "converged in N at c = 0.5 and 0.8: the wave steepens). The inflow layer is only c / k3 wide: the entering "
        "material relaxes within it, and in the bulk the frame adds a Kelvin-like damping (k1^2 k2 / k3) c e_x.\n"
        f"- For k3 = 0.1-10 (c = 0.2) the entering material is still unrelaxed over much of the span: the material "
        f"frame raises the frequency by {md.fmt(min(r['domega_rel'] for r in slow), 2)} to "
        f"{md.fmt(max(r['domega_rel'] for r in slow), 2)} and slows the energy decay by "
        f"{md.fmt(min(-r['ddecay_rel'] for r in slow), 2)} to {md.fmt(max(-r['ddecay_rel'] for r in slow), 2)} "
        "(relative).\n"
        f"- {len(resolved)} of {len(rows)} rows change by more than their N-dependence in both frequency and decay.\n"
        f"- Speed (Figs. 4 and 6, k3 = 1000): the frequency falls with c in both frames — local strain: "
        f"{trend_text('speed', 'local')}; averaged: {trend_text('speed', 'averaged')}. The frame changes are "
        "orders of magnitude below the speed effect.\n"
        f"- k3 (Fig. 7, c = 0.2; section 6.1: the frequency falls as k3 grows): local strain: "
        f"{trend_text('k3', 'local')}; averaged: {trend_text('k3', 'averaged')}. Extended to the paper's "
        f"k3 = 1000 the frequency falls monotonically in "
        f"{', '.join(f'the {fr} frame ({st})' for st in frame_study.STRAINS for fr in ('spatial', 'material') if trends[('k3 to 1000', fr, st)][0]) or 'no frame'}"
        f"; it has a minimum below k3 = 1000 in "
        f"{', '.join(f'the {fr} frame ({st})' for st in frame_study.STRAINS for fr in ('spatial', 'material') if not trends[('k3 to 1000', fr, st)][0]) or 'none'}.\n\n"
        f"Not converged in N (indicator above the threshold): {', '.join(unconverged) if unconverged else 'none'}."
        " These are the local-strain runs, which steepen late in the span in both frames; their frequency "
        "changes are still resolved against the N-dependence where the table says so, their decay changes only "
        "as indications.")
    verdict = ("the speed and k3 trends survive in the material frame" if survive["speed"] and survive["k3"]
               else "the trends do NOT all survive: " + ", ".join(k for k, v in survive.items() if not v))
    headline = (f"k3 = 1000: |d omega/omega| <= "
                f"{md.fmt(max(abs(r['domega_rel']) for r in stiff if r['strain'] == 'averaged'), 2)} (averaged strain; "
                f"local <= {md.fmt(max(abs(r['domega_rel']) for r in stiff if r['strain'] == 'local'), 2)}, not converged); "
                f"k3 = 0.1-10: d omega/omega +{md.fmt(min(r['domega_rel'] for r in slow), 2)} to "
                f"+{md.fmt(max(r['domega_rel'] for r in slow), 2)}, decay "
                f"-{md.fmt(min(-r['ddecay_rel'] for r in slow), 2)} to -{md.fmt(max(-r['ddecay_rel'] for r in slow), 2)}")
    item = Item("frame-material", "The material frame: the paper's cases with the stress history carried by the material",
                "The paper evaluates the hereditary integral at a fixed point of the span (spatial frame). A "
                "viscoelastic material remembers its own history; in the material frame it travels with the "
                "particles and enters relaxed (docs/material_frame.md; `StringModel(frame=\"material\")`, "
                "`viscostring simulate --frame material`).",
                measured, verdict, ["frame_changes", "frame_f1"],
                {"rows": [{k: v for k, v in r.items() if not isinstance(v, np.ndarray)} for r in rows],
                 "speed_survives": survive["speed"], "k3_survives": survive["k3"],
                 "trends": {f"{k[0]}/{k[1]}/{k[2]}": v for k, v in trends.items()},
                 "unconverged": unconverged}, headline)
    return item, rows


# =============================================================================================
# Regime of validity
# =============================================================================================

def case_status(fin) -> str:
    """'converged' (the truncation-error estimate within the tolerance throughout), 'plot-accurate'
    (the estimate exceeds it late, N-difference <= PLOT_ACCURACY) or 'not converged'."""
    if fin.info["converged"]:
        return "converged"
    if fin.info["diff_to_next_finest"] <= PLOT_ACCURACY:
        return "plot-accurate"
    return "not converged"


def _estimate_text(fin) -> str:
    """When the finest run's estimate leaves the tolerance, and whether no N converges."""
    text = f"estimate above {CONVERGENCE_TOLERANCE:g} from tau = {md.fmt(fin.info['unconverged_from'], 3)}"
    if fin.info["not_converging_from"] is not None:
        text += f", no N converges from tau = {md.fmt(fin.info['not_converging_from'], 3)}"
    elif fin.info["modes_needed"] is not None:
        text += f", N = {fin.info['modes_needed']} predicted to meet it"
    return text


def regime_table(figs) -> tuple:
    """Rows per case of every converged figure (paper N, its difference to the finest N, the finest
    N's own N-difference, the finest N's estimated truncation error, status) and the cases outside
    the converged regime as (figure, case, finest N-difference, estimated error max)."""
    rows, outside = [], []
    for name, data in figs.items():
        if not data.converged_variant:
            continue
        for case in cases(data):
            runs = case_runs(data, case)
            paper, fin = runs[0], runs[-1]
            kind = case_status(fin)
            within = fin.info["diff_to_next_finest"]
            status = {"converged": f"converged to {CONVERGENCE_TOLERANCE:g} (estimate)",
                      "plot-accurate": f"converged to {md.fmt(within, 1)} (N difference); {_estimate_text(fin)}",
                      "not converged": (f"NOT converged (N = {fin.n_modes} vs {runs[-2].n_modes} differ by "
                                        f"{md.fmt(within, 2)}; {_estimate_text(fin)})")}[kind]
            rows.append([name.replace("_converged", ""), case, paper.n_modes, md.fmt(paper.info["diff_to_finest"], 2),
                         fin.n_modes, md.fmt(within, 2), md.fmt(fin.info["truncation_max"], 2), status])
            if kind == "not converged":
                outside.append((name, case, within, fin.info["truncation_max"]))
    return rows, outside


# =============================================================================================
# Assembly
# =============================================================================================

def measure(quick: bool = False, progress=None) -> dict:
    """Run the figures and every check; return {"figures": {name: FigureData}, "items": {...}, ...}.

    Parameters
    ----------
    quick : bool
        Short spans and small N (figures.QUICK, REPORT_QUICK): for tests; the numbers are then
        not the report's real ones.
    progress : callable, optional
        ``progress(step_name, done, total)``.
    """
    fig_settings = F.settings_for(quick)
    settings = REPORT_QUICK if quick else REPORT_FULL
    start, cpu = time.perf_counter(), time.process_time()
    names = list(F.FIGURES)
    steps = names + ["conclusions", "trends", "checks", "errata", "material frame"]
    done = 0

    def tick(label):
        nonlocal done
        done += 1
        if progress is not None:
            progress(label, done, len(steps))

    figs = {}
    for name in names:
        figs[name] = F.compute_figure(name, quick=quick)
        tick(name)
    fig_wall = time.perf_counter() - start
    fig_cpu = time.process_time() - cpu
    parametric = conclusion_parametric(figs, settings)
    conclusions = [conclusion_general_kernel(), conclusion_k3(figs, settings, fig_settings),
                   conclusion_k1(figs, settings, fig_settings), parametric]
    tick("conclusions")
    trends = [trend_modes(figs, settings), trend_step(figs), trend_speed(figs)]
    tick("trends")
    checks = [check_linear_frequencies(), check_energy(settings), check_elliptic(), check_tension_floquet(),
              check_speed_floquet(parametric), check_decay()]
    tick("checks")
    errata = [erratum_relaxation(), erratum_coefficients(), erratum_acceleration(), erratum_tension(),
              erratum_values()]
    tick("errata")
    frame_item, frame_rows = frame_comparison(quick)
    tick("material frame")
    return {"figures": figs, "conclusions": conclusions, "trends": trends, "checks": checks, "errata": errata,
            "frame": [frame_item], "frame_rows": frame_rows,
            "regime": regime_table(figs), "quick": quick, "fig_settings": fig_settings, "settings": settings,
            "timing": {"figures_wall": fig_wall, "figures_cpu": fig_cpu,
                       "total_wall": time.perf_counter() - start, "total_cpu": time.process_time() - cpu}}
