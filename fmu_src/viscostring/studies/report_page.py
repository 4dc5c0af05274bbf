"""The validation page (VALIDATION.md): Markdown rendering of :func:`report.measure`, and writing it with its figures.

:func:`write_validation_report` measures (``report.measure``), writes the figures (PNG + CSV,
``figure_output``) next to the page and renders the page (:func:`render`). Nothing is measured here.
"""

from __future__ import annotations

import os
import platform
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from . import figure_output, frame_study, markdown as md
from . import figures as F
from ..core.integrate import CONVERGENCE_TOLERANCE
from .report import PLOT_ACCURACY, Item, case_runs, case_status, cases, measure

#: Folder of the figures, relative to the report, when ``figures_dir`` is not given.
DEFAULT_FIGURES_DIR = Path("validation") / "figures"


def _regime_text(figs, rows, outside) -> str:
    """Plain statement of which of the paper's cases are outside the converged regime."""
    groups = {"large": [], "small": []}
    for name, data in figs.items():
        if not data.converged_variant:
            continue
        for case in cases(data):
            runs = case_runs(data, case)
            amp = abs(runs[-1].values["f1"][0])
            groups["large" if amp > 0.5 * (F.F1_SMALL + F.F1_LARGE) else "small"].append(
                (name.replace("_converged", ""), case, runs))
    out_keys = {(n.replace("_converged", ""), c) for n, c, _, _ in outside}

    def describe(group):
        bad = [f"{n} {c}" for n, c, _ in group if (n, c) in out_keys]
        late = [f"{n} {c}" for n, c, r in group if case_status(r[-1]) == "plot-accurate"]
        errs = [r[0].info["diff_to_finest"] for _, _, r in group]
        return bad, late, ((min(errs), max(errs)) if errs else (float("nan"), float("nan")))

    bad_l, late_l, err_l = describe(groups["large"])
    bad_s, late_s, err_s = describe(groups["small"])
    n_max = max((r[-1].n_modes for g in groups.values() for _, _, r in g), default=0)
    return (f"Outside the converged regime (the two finest N differ by more than {PLOT_ACCURACY:g} of max|f1|): "
            f"{len(outside)} of {len(rows)} cases.\n\n"
            f"- f1(0) = 0.05 (Figs. 8-10): {len(bad_l)} of {len(groups['large'])} cases outside "
            f"({'; '.join(bad_l) if bad_l else 'none'}). This is the wave-steepening regime of the local-strain "
            f"model (docs/model.md 6): the truncation-error estimate flags it as a regime where no N converges, at every "
            f"N <= {n_max}, and the answer keeps changing with N, so neither the paper's curves nor ours are converged solutions there; "
            f"the paper's 2-4 modes differ from N = {n_max} by {md.fmt(err_l[0], 2)}-{md.fmt(err_l[1], 2)} of max|f1| "
            "(the small value is the linear string).\n"
            f"- f1(0) = 0.01 (Figs. 4-7): {len(bad_s)} of {len(groups['small'])} cases outside "
            f"({'; '.join(bad_s) if bad_s else 'none'}); {len(late_s)} converged to plotting accuracy but above the "
            f"tolerance of the estimate late in the span ({'; '.join(late_s) if late_s else 'none'}): the slow "
            "steepening of the local strain. It comes earlier at higher speed (the linear stiffness 1 - c^2 shrinks "
            f"against the nonlinear one) and with the stiffer glassy modulus (small k3). The paper's four modes differ from N = {n_max} by "
            f"{md.fmt(err_s[0], 2)}-{md.fmt(err_s[1], 2)} of max|f1|.\n\n"
            "The span-averaged strain (`StringModel(strain=\"averaged\")`) has no steepening and is the "
            "converged alternative at large amplitude (a different model: uniform stress along the span).")


def _omegas(values):
    return ", ".join(f"{w:.4f}" for w in values)


#: One-line summaries of each item from its measured numbers (summary table of the page).
HEADLINES = {
    "conclusion-1": lambda n: (f"full history sum = recursion to {md.fmt(n['kernel_vs_recursion'], 2)}; power-law kernel "
                               f"error ratios {', '.join(f'{r:.2f}' for r in n['power_law_ratios'])} per halved step"),
    "conclusion-2": lambda n: ("omega(k3 = 0.1, 1, 10) = "
                               + _omegas(n["finest_frequencies"].get(c, n["paper_frequencies"][c])
                                         for c in ("k3 = 0.1", "k3 = 1", "k3 = 10"))
                               + f"; elastic {n['finest_frequencies'].get(_ELASTIC_CASE, n['paper_frequencies'][_ELASTIC_CASE]):.4f}"),
    "conclusion-3": lambda n: (f"omega(k1 = 0, 20, 25) = {_omegas(n['paper_frequencies'])} (f1(0) = 0.05, N = 4); "
                               f"{_omegas(r[1] for r in n['small_amplitude'] if r[0] in (0.0, 20.0, 25.0))} (f1(0) = 0.01)"),
    "trend-fig4": lambda n: (f"max |f1 - f1(finest)| / f1(0): N = 2 {md.fmt(n.get('N2'), 2)}, 3 {md.fmt(n.get('N3'), 2)}, "
                             f"4 {md.fmt(n.get('N4'), 2)}"
                             + (f"; finest vs FD reference {md.fmt(n['reference']['finest'], 2)}" if "reference" in n else "")),
    "trend-fig5": lambda n: (f"max error f1: Lee-Rogers {md.fmt(n['lee_rogers_0.01'], 2)} (step 0.01), "
                             f"{md.fmt(n['lee_rogers_0.001'], 2)} (0.001); linear rule {md.fmt(n['linear_0.01'], 2)} (0.01)"),
    "trend-speed": lambda n: f"omega(c = 0.2, 0.5, 0.8) = {_omegas(n['finest'] or n['paper'])}",
    "check-7.1": lambda n: f"N = 64: max rel. error {md.fmt(max(v for k, v in n['errors'].items() if k.endswith('_64')), 2)}",
    "check-7.2-7.3": lambda n: (f"H drift {md.fmt(n['H_drift'][-1], 2)}; W budget closes to {md.fmt(n['W_budget'], 2)}, "
                                f"largest W rise {md.fmt(n['W_rise'], 2)}"),
    "check-7.4": lambda n: f"period rel. error <= {md.fmt(n['worst'], 2)}",
    "check-7.5": lambda n: (f"growth {md.fmt(n['growth'], 4)} vs {md.fmt(n['theory'], 4)} predicted" if "growth" in n else "-"),
    "check-7.6": lambda n: (f"principal tongue [{n['widest'][0]:.3f}, {n['widest'][1]:.3f}] "
                            f"{'contains' if n['contains'] else 'misses'} 2 omega_1" if "widest" in n else "-"),
    "check-7.7": lambda n: (f"k1 = 0: no decay ({md.fmt(n['linear_deviation'], 2)}); decay rate {md.fmt(n['rates'][0], 3)} -> "
                            f"{md.fmt(n['rates'][-1], 3)} per window; fit residual algebraic {md.fmt(n['residual_algebraic'], 2)} "
                            f"vs exponential {md.fmt(n['residual_exponential'], 2)}"),
    "erratum-eq13-A3": lambda n: f"corrected eq. 13 = model's kernel to {md.fmt(n['eq13_deviation'], 2)}",
    "erratum-eq15-17": lambda n: (f"fitted coefficients 3/8, 3; 3, 6 (elastic) to {md.fmt(n['deviation'], 2)}; "
                                  "eq. 15 x2, eq. 17 x1/2"),
    "erratum-eq16b": lambda n: (f"c' error {md.fmt(n['exact_error'], 2)} (corrected) vs {md.fmt(n['printed_error'], 3)} (printed)"),
    "erratum-values": lambda n: f"the printed values give k3 = {md.fmt(n['k3_from_values'], 2)}",
    "erratum-tension": lambda n: "nu = 0 in all figures",
}

_ELASTIC_CASE = "elastic (k3 -> inf, modulus k1^2 (1-k2))"


def headline(item: Item) -> str:
    if item.headline:
        return item.headline
    fn = HEADLINES.get(item.ident)
    if fn is None:
        return "-"
    try:
        return fn(item.numbers)
    except (KeyError, TypeError, ValueError, IndexError):
        return "-"


def _link(name, fig_rel):
    return f"[{name}]({(fig_rel / (name + '.png')).as_posix()})"


def _render_item(item: Item, fig_rel) -> str:
    figs = ", ".join(_link(n, fig_rel) for n in item.figures) or "-"
    return (f'<a id="{item.ident}"></a>\n### {item.title}\n\n**Paper / model note:** {item.source}\n\n'
            f"**This model:**\n\n{item.measured}\n\n**In short:** {headline(item)}. **Verdict:** {item.verdict}. "
            f"**Figures:** {figs}\n")


def render(results: dict, fig_rel: Path = DEFAULT_FIGURES_DIR) -> str:
    """Markdown of :func:`measure`'s results; figure links are relative to the page (``fig_rel``)."""
    figs = results["figures"]
    fs = results["fig_settings"]
    t = results["timing"]
    quick = results["quick"]
    lines = [
        "# Validation of viscostring against Fung, Huang & Chen (1997)",
        "",
        "Generated by `viscostring validate` (`viscostring.studies.report_page.write_validation_report`) "
        f"({'QUICK settings: short span and few modes, numbers NOT representative' if quick else 'full settings'}) "
        f"on {datetime.now(timezone.utc).strftime('%Y-%m-%d %H:%M UTC')}, Python {platform.python_version()}, "
        f"numpy {np.__version__}. Every number on this page is measured when the page is written. "
        "The model, its scaling and the paper's misprints: [docs/model.md](docs/model.md) in the repository (sections cited as "
        "docs/model.md n).",
        "",
        f"Runs: tau in [0, {fs.tau_end:g}] (the paper states no span), outputs every {fs.output_step:g}; the paper's "
        f"mode counts (2/3/4 in Fig. 4, {fs.paper_modes} in Figs. 5-8, {fs.harmonic_modes} in Figs. 9-10) and the "
        f"converged variants at N = {', '.join(str(n) for n in fs.converged_modes)}; integral three-parameter law "
        "with the linear product-integration rule in RK4 unless stated; Fig. 5 uses the paper's Lee-Rogers rule. "
        "Convergence in N: the solver's a-posteriori truncation-error estimate (max_x |w_N - w| relative to "
        f"the peak amplitude, docs/truncation.md), tolerance {CONVERGENCE_TOLERANCE:g} "
        "(`integrate.CONVERGENCE_TOLERANCE`).",
        "",
        f"Runtime: figures {t['figures_wall']:.0f} s wall / {t['figures_cpu']:.0f} s CPU, whole report "
        f"{t['total_wall']:.0f} s wall / {t['total_cpu']:.0f} s CPU (2-core machine shared with other jobs; "
        "the CPU time is the figure to compare).",
        "",
        "## Summary",
        "",
    ]
    summary = []
    for group in ("conclusions", "trends", "checks", "errata", "frame"):
        for it in results.get(group, []):
            summary.append([f"[{it.title}](#{it.ident})", headline(it), it.verdict,
                            ", ".join(_link(n, fig_rel) for n in it.figures) or "-"])
    lines += [md.table(["item", "this model gives", "verdict", "figures"], summary), ""]
    rows, outside = results["regime"]
    lines += [
        '<a id="regime"></a>',
        "## Where the paper's cases are outside the converged regime",
        "",
        "Each case at the paper's N and at increasing N (the converged variants of the figures). "
        "'paper N error' = max |f1(paper N) - f1(finest N)| / max |f1(finest N)|; 'finest N estimate' = the "
        "same between the two finest N; 'estimated error' = the largest truncation-error estimate over the span for "
        "the finest N (relative to the peak amplitude).",
        "",
        md.table(["figure", "case", "paper N", "paper N error", "finest N", "finest N difference", "estimated error",
                  "status"], rows),
        "",
        _regime_text(results["figures"], rows, outside),
        "",
        "## The paper's conclusions",
        "",
    ]
    lines += [_render_item(it, fig_rel) for it in results["conclusions"]]
    lines += ["## Trends stated in section 6", ""]
    lines += [_render_item(it, fig_rel) for it in results["trends"]]
    lines += ["The k3, k1 and parametric-excitation trends of section 6 are conclusions 2, 3 and 4 above.", "",
              "## Analytic checks (docs/model.md 7)", ""]
    lines += [_render_item(it, fig_rel) for it in results["checks"]]
    lines += ["## Misprints in the paper and the corrected forms (docs/model.md 5)", "",
              "The rows of docs/model.md 5, each verified here. (The k3 contradiction between conclusion 2 and "
              "section 6.1 is [conclusion 2](#conclusion-2).)", ""]
    lines += [_render_item(it, fig_rel) for it in results["errata"]]
    if results.get("frame"):
        files = (frame_study.CHANGES_FIGURE, frame_study.TRACES_FIGURE, frame_study.TABLE_FILE, frame_study.TRACES_FILE)
        links = ", ".join(f"[{name}]({(fig_rel / name).as_posix()})" for name in files)
        lines += ['<a id="material-frame"></a>', "## The material frame (docs/material_frame.md)", "",
                  "Beyond the paper: the same cases with the hereditary law in the material frame, validated "
                  "against an independent finite-volume reference in the test suite. Figures and tables: "
                  f"{links}.", ""]
        lines += [_render_item(it, fig_rel) for it in results["frame"]]
    lines += ['<a id="figures"></a>', "## Figures", "",
              "PNG and CSV (first column the abscissa, then `<case>_<quantity>`; `truncation` = the estimated "
              "truncation error in N, docs/truncation.md) per figure. Recompute with `viscostring figures` (`viscostring.studies.figure_output.reproduce_figures(out_dir)`).", ""]
    for name, data in figs.items():
        lines.append(f"- **{name}** — {data.title}: [png]({(fig_rel / (name + '.png')).as_posix()}), "
                     f"[csv]({(fig_rel / (name + '.csv')).as_posix()}); {data.metrics.get('cpu_time', 0):.1f} s CPU.")
        for note in data.notes:
            lines.append(f"  - {note}")
    lines += ["", "## Regenerate", "",
              "```python",
              "from viscostring.studies.report_page import write_validation_report",
              "write_validation_report(\"VALIDATION.md\")            # full settings, writes validation/figures/",
              "```", ""]
    return "\n".join(lines)


def write_validation_report(path="VALIDATION.md", figures_dir=None, quick: bool = False, progress=None,
                            results: dict | None = None) -> Path:
    """Measure everything, write the figures and the Markdown report.

    Parameters
    ----------
    path : str or Path
        The Markdown file to write (the repository's is ``VALIDATION.md`` at the top level).
    figures_dir : str or Path, optional
        Where the figures (PNG + CSV) go; default ``validation/figures`` next to ``path``. The page
        links to them relative to its own folder.
    quick : bool
        Short spans and few modes (seconds, for tests and smoke runs); the page says so.
    progress : callable, optional
        ``progress(step_name, done, total)`` after each figure and check group.
    results : dict, optional
        Output of :func:`measure` to write instead of measuring again (``quick`` is then ignored).

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figures_dir = path.parent / DEFAULT_FIGURES_DIR if figures_dir is None else Path(figures_dir)
    if results is None:
        results = measure(quick=quick, progress=progress)
    for data in results["figures"].values():
        figure_output.save_figure(data, figures_dir)
    if results.get("frame_rows"):
        frame_study.write_outputs(results["frame_rows"], figures_dir)
    rel = Path(os.path.relpath(figures_dir.resolve(), path.parent.resolve()))
    path.write_text(render(results, rel), encoding="utf-8")
    return path
