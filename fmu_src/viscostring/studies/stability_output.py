"""Tables (CSV) and plots (PNG) of the stability studies: charts, saturation maps, the Figs. 9-10 verdicts."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from .. import stability as st
from .plotting import subplots


def _meta_path(path: Path) -> Path:
    return path.with_name(path.name + ".meta.json")


def save_chart_csv(chart: st.Chart, path) -> Path:
    """One row per grid point: the two axes and CHART_FIELDS, a plain CSV (header row, no comment
    lines); the chart's description goes to the sidecar ``<path>.meta.json``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    spec = chart.spec
    meta = {"study": "stability chart", "x": spec.x, "y": spec.y, "fixed": dict(spec.fixed),
            "n_modes": spec.n_modes, "nx": len(spec.x_values), "ny": len(spec.y_values),
            "columns": {"growth_rate": "ln max|mu| / period [1/tau]",
                        "mode": "travelling mode (1-based) with the largest energy share; 0 = stable"}}
    yy, xx = np.meshgrid(spec.y_values, spec.x_values, indexing="ij")
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow([spec.y, spec.x, *st.CHART_FIELDS])
        for i in range(yy.shape[0]):
            for j in range(yy.shape[1]):
                vals = []
                for k in st.CHART_FIELDS:
                    v = chart[k][i, j]
                    vals.append(int(v) if chart[k].dtype.kind in "bi" else repr(float(v)))
                w.writerow([repr(float(yy[i, j])), repr(float(xx[i, j])), *vals])
    _meta_path(path).write_text(json.dumps(meta, indent=1, sort_keys=True) + "\n")
    return path


def load_chart_csv(path) -> st.Chart:
    """Inverse of :func:`save_chart_csv` (values round-trip exactly; needs the sidecar)."""
    path = Path(path)
    try:
        meta = json.loads(_meta_path(path).read_text())
    except FileNotFoundError:
        raise ValueError(f"{path} has no sidecar {_meta_path(path).name}: not a stability chart table") from None
    with path.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    ny, nx = meta["ny"], meta["nx"]
    if len(rows) != nx * ny:
        raise ValueError(f"{path}: expected {nx * ny} rows, found {len(rows)}")
    y_vals = [float(rows[i * nx][meta["y"]]) for i in range(ny)]
    x_vals = [float(rows[j][meta["x"]]) for j in range(nx)]
    spec = st.ChartSpec(x=meta["x"], x_values=x_vals, y=meta["y"], y_values=y_vals,
                        fixed=meta["fixed"], n_modes=meta["n_modes"])
    fields = {}
    for k in st.CHART_FIELDS:
        kind = bool if k == "unstable" else (int if k in ("mode", "second_mode", "sine_mode", "steps") else float)
        vals = [float(r[k]) for r in rows]
        fields[k] = np.array(vals, dtype=float).astype(kind).reshape(ny, nx)
    return st.Chart(spec, fields)


def stability_summary(chart: st.Chart) -> str:
    """One line: how many points are unstable and where the fastest growth is, or 'all stable'."""
    spec = chart.spec
    unstable = chart["unstable"]
    total = unstable.size
    if not unstable.any():
        return (f"all stable: none of the {total} points is unstable (N = {spec.n_modes}; largest "
                f"ln max|mu| per period {np.nanmax(chart['growth_rate'] * chart['period']):.2g})")
    g = np.where(unstable, chart["growth_rate"], -np.inf)
    i, j = np.unravel_index(int(np.argmax(g)), g.shape)
    return (f"{int(unstable.sum())} of {total} points unstable (N = {spec.n_modes}); fastest growth "
            f"{g[i, j]:.4g} 1/tau at {spec.x} = {spec.x_values[j]:.4g}, {spec.y} = {spec.y_values[i]:.4g}")


# --------------------------------------------------------------------------------------------
# Plots (matplotlib, Agg)
# --------------------------------------------------------------------------------------------

_FREQUENCY_AXES = ("Omega0", "Omega_f")
_LABELS = {"b0": "mean speed $b_0$", "b1": "speed amplitude $b_1$", "Omega0": r"speed frequency $\Omega_0$",
           "nu": r"tension amplitude $\nu$", "Omega_f": r"tension frequency $\Omega_f$"}


def plot_chart(chart: st.Chart, path, title: str | None = None, resonances: int = 3,
               continuum: dict | None = None) -> Path:
    """PNG of :func:`chart_figure` at ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    chart_figure(chart, title, resonances, continuum).savefig(path)
    return path


def chart_figure(chart: st.Chart, title: str | None = None, resonances: int = 3,
                 continuum: dict | None = None):
    """Growth-rate map with the stability boundary and the resonance lines 2 omega_n, omega_m + omega_n.

    The resonance lines use the Galerkin natural frequencies at the mean speed b0 (a row value if
    b0 is the y axis) and are drawn when x is an excitation frequency. ``continuum`` (from
    stability.continuum_chart) adds the boundary of the continuum's locked, unstable zones
    (speed fluctuation only) as a dashed cyan line. A chart without any unstable point says
    "all stable" on the plot and has no colour bar.
    """
    spec = chart.spec
    x = np.asarray(spec.x_values)
    y = np.asarray(spec.y_values)
    fig, ax = subplots(figsize=(7.5, 5.0), dpi=120)
    ax.set_facecolor("#f4f4f4")
    if chart["unstable"].any():
        g = np.where(chart["unstable"], chart["growth_rate"], np.nan)
        mesh = ax.pcolormesh(x, y, g, shading="nearest", cmap="magma_r")
        fig.colorbar(mesh, ax=ax, label=r"growth rate $\ln\max|\mu| / T$  [1/$\tau$]")
    else:
        for lim, v in ((ax.set_xlim, x), (ax.set_ylim, y)):
            pad = 0.5 if v.size == 1 else 0.0      # a single row or column still gets an axis span
            lim(v.min() - pad, v.max() + pad)
        ax.text(0.5, 0.5, f"all stable\n(none of the {chart['unstable'].size} points is unstable)",
                transform=ax.transAxes, ha="center", va="center", fontsize=14, color="0.3")
    if chart["unstable"].any() and not chart["unstable"].all() and min(x.size, y.size) > 1:
        ax.contour(x, y, chart["unstable"].astype(float), levels=[0.5], colors="k", linewidths=0.6)
    if continuum is not None and continuum["unstable"].any() and min(x.size, y.size) > 1:
        ax.contour(x, y, continuum["unstable"].astype(float), levels=[0.5], colors="c",
                   linewidths=1.0, linestyles="--")
        ax.plot([], [], "c--", lw=1.0, label="continuum (round-trip map) unstable")
    resonances = min(resonances, spec.n_modes)       # lines of the modes the chart has
    if spec.x in _FREQUENCY_AXES and resonances > 0:
        fixed = dict(spec.fixed)
        system = st.LinearizedString(spec.n_modes)
        speeds = y if spec.y == "b0" else np.full(y.size, fixed.get("b0", 0.0))
        sub = np.abs(speeds) < 1.0
        if sub.any():
            w = np.array([system.natural_frequencies(c) if s else np.full(spec.n_modes, np.nan)
                          for c, s in zip(speeds, sub)])
            for m in range(resonances):
                for n in range(m, resonances):
                    line = w[:, m] + w[:, n]
                    style = "-" if m == n else "--"
                    label = (rf"$2\omega_{m + 1}$" if m == n else rf"$\omega_{m + 1}+\omega_{n + 1}$")
                    ax.plot(line, y, style, color="tab:blue" if m == n else "tab:green", lw=0.8,
                            alpha=0.8, label=label)
            ax.set_xlim(x.min(), x.max())
            ax.legend(loc="upper right", fontsize=7, framealpha=0.8)
    ax.set_xlabel(_LABELS.get(spec.x, spec.x))
    ax.set_ylabel(_LABELS.get(spec.y, spec.y))
    fixed_txt = ", ".join(f"{k} = {v:g}" for k, v in spec.fixed)
    ax.set_title(title or f"Floquet stability, N = {spec.n_modes}" + (f" ({fixed_txt})" if fixed_txt else ""),
                 fontsize=10)
    fig.tight_layout()
    return fig




def plot_saturation(spec: st.ChartSpec, arrays: dict, path, chart: st.Chart | None = None) -> Path:
    """Map of the saturated displacement max|w|/L (grey: linearly stable; hatched: not converged)."""
    x, y = np.asarray(spec.x_values), np.asarray(spec.y_values)
    sat = np.where(arrays["peak_displacement"] > 0, arrays["saturated_displacement"], np.nan)
    fig, ax = subplots(figsize=(7.0, 4.8), dpi=120)
    ax.set_facecolor("#e8e8e8")
    mesh = ax.pcolormesh(x, y, sat, shading="nearest", cmap="viridis")
    fig.colorbar(mesh, ax=ax, label="saturated displacement max$_x|w|/L$ (last third)")
    bad = (arrays["converged"] == 0.0) & np.isfinite(sat)
    if bad.any():
        yy, xx = np.meshgrid(y, x, indexing="ij")
        ax.plot(xx[bad], yy[bad], "rx", ms=4, label="modal series not converged")
        ax.legend(loc="upper right", fontsize=7)
    if chart is not None and chart["unstable"].any() and min(x.size, y.size) > 1:
        cx, cy = np.asarray(chart.spec.x_values), np.asarray(chart.spec.y_values)
        ax.contour(cx, cy, chart["unstable"].astype(float), levels=[0.5], colors="w", linewidths=0.7)
    ax.set_xlabel(_LABELS.get(spec.x, spec.x))
    ax.set_ylabel(_LABELS.get(spec.y, spec.y))
    ax.set_title(f"Nonlinear saturation, N = {spec.n_modes}", fontsize=10)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path)
    return path




def write_paper_verdicts(rows: list[dict], path) -> Path:
    """CSV of :func:`paper_verdicts` (one row per case, one growth/flag column per N)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    ns = sorted(rows[0]["growth"])
    cols = ["figure", "b0", "b1", "Omega0", "c_max", *[f"growth_N{n}" for n in ns],
            *[f"unstable_N{n}" for n in ns], *[f"mode_N{n}" for n in ns],
            "continuum_rotation", "continuum_growth", "agrees_with_paper", "verdict"]
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for r in rows:
            w.writerow([r["figure"], r["b0"], r["b1"], repr(r["Omega0"]), r["c_max"],
                        *[repr(r["growth"][n]) for n in ns], *[int(r["unstable"][n]) for n in ns],
                        *[r["modes"][n] for n in ns], repr(r["continuum_rotation"]),
                        repr(r["continuum_growth"]), r["agrees_with_paper"], r["verdict"]])
    return path
