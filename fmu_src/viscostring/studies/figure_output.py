"""PNG plots and CSV tables of the paper's figures (the data come from ``figures``); writes them all.

matplotlib is imported lazily and drawn on Agg canvases (``plotting.new_figure``): no pyplot state
and no backend are touched, so the library never chooses a backend for its caller.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..core.integrate import CONVERGENCE_TOLERANCE
from .figures import FigureData, compute_figure, select_figures
from .plotting import new_figure

LINE_STYLES = ("-", "--", ":", "-.")
LINE_COLORS = ("k", "tab:blue", "tab:orange", "tab:green")
#: Output formats: 8 significant digits resolve the N-differences reported (>= 1e-6 of f1). PNGs
#: are drawn at PNG_DPI and stored with a PNG_COLORS palette (a third of the RGBA size, same look:
#: the figures use a handful of line colours plus their anti-aliasing shades).
CSV_FORMAT = "%.8g"
PNG_DPI = 100
PNG_COLORS = 128


def write_csv(data: FigureData, path) -> Path:
    """Write the figure's columns as CSV.

    Parameters
    ----------
    data : FigureData
    path : str or Path

    Returns
    -------
    Path
        ``path``. One header row (``FigureData.columns()`` names: the abscissa, then
        ``<series key>_<value>``), then one row per abscissa value; missing modes are ``nan``.
    """
    path = Path(path)
    cols = data.columns()
    names = list(cols)
    table = np.column_stack([np.asarray(cols[n], float) for n in names])
    np.savetxt(path, table, delimiter=",", header=",".join(names), comments="", fmt=CSV_FORMAT)
    return path


_PANEL_LABELS = {"f1": "f1", "f2": "f2", "f3": "f3", "f4": "f4", "truncation": "estimated truncation error / peak amplitude",
                 "err1": "|f1 - f1 differential|", "err2": "|f2 - f2 differential|", "E_over_E0": "E(t) / E(0)"}


def _shade_supercritical(ax, data, case_key):
    for iv in data.metrics.get("supercritical", {}).get(case_key, []):
        ax.axvspan(iv[0], iv[1], color="tab:red", alpha=0.08, lw=0)


def _add_notes(fig, data, axis_space=0.6):
    """Print the notes under the axes and leave room for them (``axis_space`` inches for the
    x labels above the notes)."""
    import textwrap
    width = int(17 * fig.get_figwidth())          # characters of 6.5 pt monospace per line
    lines = [line for n in data.notes for line in textwrap.wrap(n, width)]
    if lines:
        fig.text(0.01, 0.005, "\n".join(lines), fontsize=6.5, va="bottom", ha="left", family="monospace")
    needed = 0.08 + 0.112 * len(lines) + axis_space
    fig.subplots_adjust(bottom=min(0.6, needed / fig.get_figheight()))


def plot_figure(data: FigureData, path) -> Path:
    """Draw ``data`` to a PNG.

    Paper figures: one panel per value in ``data.panels`` with the paper's line styles; converged
    variants: one row per case (f1, f2, the estimated truncation error with the tolerance), dashed
    where the estimate exceeds it; supercritical intervals shaded. matplotlib is imported here, on an Agg
    canvas, so no pyplot state or backend is touched.

    Parameters
    ----------
    data : FigureData
    path : str or Path

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    if data.converged_variant:
        fig = _plot_converged(data)
    elif data.name == "fig3":
        fig = _plot_fig3(data)
    else:
        fig = _plot_paper(data)
    import io
    from PIL import Image                      # a matplotlib dependency
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=PNG_DPI)
    buf.seek(0)
    with Image.open(buf) as im:
        im.convert("RGB").quantize(colors=PNG_COLORS, method=Image.Quantize.FASTOCTREE).save(path)
    return path


def _plot_fig3(data):
    fig = new_figure(7, 4.5)
    ax = fig.add_subplot(1, 1, 1)
    s = data.series[0]
    ax.plot(data.x, s.values["E_over_E0"], "k-", label=s.label)
    ax.axhline(s.values["E_over_E0"][-1], color="0.6", ls=":", lw=0.8)
    ax.set_xlabel("k3 tau = (E1 + E2) t / eta2")
    ax.set_ylabel("E(t) / E(0)")
    ax.set_ylim(0, 1.05)
    top = ax.secondary_xaxis("top", functions=(lambda x: x * data.metrics["relaxation_time_days"] * 1440,
                                               lambda m: m / (data.metrics["relaxation_time_days"] * 1440)))
    top.set_xlabel("t [min] for the paper's E1 = E2 = 30 000 MPa, eta2 = 300 MPa day")
    ax.legend(loc="upper right")
    fig.suptitle(data.title, fontsize=10)
    _add_notes(fig, data)
    fig.subplots_adjust(top=0.8)
    return fig


def _plot_paper(data):
    panels = data.panels
    ncol = 2
    nrow = math.ceil(len(panels) / ncol)
    fig = new_figure(11, 3.4 * nrow + 1.0)
    for i, p in enumerate(panels):
        ax = fig.add_subplot(nrow, ncol, i + 1)
        for j, s in enumerate(data.series):
            if p not in s.values:
                continue
            y = s.values[p]
            if p in ("err1", "err2"):
                if s.key == "differential":
                    continue
                ax.semilogy(data.x, np.maximum(y, 1e-16), LINE_STYLES[j % 4], color=LINE_COLORS[j % 4],
                            label=s.label, lw=1)
            else:
                ax.plot(data.x, y, LINE_STYLES[j % 4], color=LINE_COLORS[j % 4], lw=1, label=s.label)
        if "supercritical" in data.metrics:
            for s in data.series:
                _shade_supercritical(ax, data, s.key)
        ax.set_xlabel("tau")
        ax.set_ylabel(_PANEL_LABELS.get(p, p))
        ax.set_title(f"({chr(97 + i)}) {_PANEL_LABELS.get(p, p)}", fontsize=9)
        ax.grid(alpha=0.3)
        if i == 0:
            ax.legend(fontsize=7, loc="upper right")
    fig.suptitle(data.title, fontsize=10)
    _add_notes(fig, data)
    fig.subplots_adjust(hspace=0.45, wspace=0.3, top=0.9)
    return fig


def _plot_converged(data):
    cases = list(dict.fromkeys(s.case for s in data.series))
    fig = new_figure(14, 2.9 * len(cases) + 1.6)
    colors = ("0.55", "tab:blue", "tab:orange", "tab:green", "tab:red")
    for r, case in enumerate(cases):
        runs = [s for s in data.series if s.case == case]
        case_key = runs[0].key.rsplit("_N", 1)[0]
        for c, p in enumerate(data.panels):
            ax = fig.add_subplot(len(cases), len(data.panels), r * len(data.panels) + c + 1)
            for j, s in enumerate(runs):
                if p not in s.values:
                    continue
                style = "--" if s.info.get("converged") is False else "-"
                kw = dict(color=colors[j % len(colors)], lw=1.0 if j else 1.4, ls=style, label=s.label)
                if p == "truncation":
                    ax.semilogy(data.x, np.maximum(s.values[p], 1e-16), **kw)
                else:
                    ax.plot(data.x, s.values[p], **kw)
            if p == "truncation":
                ax.axhline(CONVERGENCE_TOLERANCE, color="k", ls=":", lw=0.8)
                ax.set_ylim(1e-8, 1.0)
            _shade_supercritical(ax, data, case_key)
            ax.set_title(f"{case}: {_PANEL_LABELS.get(p, p)}", fontsize=9)
            ax.grid(alpha=0.3)
            if r == len(cases) - 1:
                ax.set_xlabel("tau")
            if c == 0:
                ax.legend(fontsize=6.5, loc="upper right")
    fig.suptitle(data.title + "  (dashed: estimated truncation error above the tolerance; dotted line: "
                 f"tolerance {CONVERGENCE_TOLERANCE:g})", fontsize=10)
    _add_notes(fig, data)
    fig.subplots_adjust(hspace=0.5, wspace=0.25, top=1.0 - 0.75 / (2.9 * len(cases) + 1.6))
    return fig


def save_figure(data: FigureData, out_dir) -> list:
    """Write ``<name>.png`` and ``<name>.csv`` of ``data`` into ``out_dir`` (created if missing).

    Returns
    -------
    list of Path
        [png, csv].
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    return [plot_figure(data, out_dir / f"{data.name}.png"), write_csv(data, out_dir / f"{data.name}.csv")]



def reproduce_figures(out_dir, which=None, quick: bool = False, progress=None) -> list:
    """Compute the paper's figures and write each as PNG and CSV under ``out_dir``.

    Parameters
    ----------
    out_dir : str or Path
        Output folder (created if missing).
    which : None, str, int or iterable, optional
        Figures to make: names from FIGURES (``"fig6"``, ``"fig6_converged"``, ...) or paper
        figure numbers 3-10 (a number selects the figure and its converged variant); None: all.
    quick : bool
        Short span (tau <= 4) and N = 8 for the converged variants: seconds instead of minutes.
    progress : callable, optional
        ``progress(name, done, total)`` after each figure.

    Returns
    -------
    list of Path
        The files written, PNG then CSV per figure, in the paper's order.
    """
    files = []
    for name in select_figures(which):
        data = compute_figure(name, quick=quick)
        files += save_figure(data, out_dir)
        if progress is not None:
            progress(name, len(files) // 2, len(select_figures(which)))
    return files
