"""PNG plots and CSV tables of the belt study: one run's time series, the resonance map."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Sequence

import numpy as np

from ..core.belt_drive import span_length
from .belt import SPANS, BeltRun, BeltStudyConfig, predicted_bands
from .plotting import subplots


#: Modes per span drawn in the one-run plot (the lowest ones; the CSV has every one).
PLOT_MODES = 4


def plot_run(run: BeltRun, path) -> Path:
    """PNG of one run: span speed, tensions, and the modal amplitudes of both spans over time."""
    fig, axes = subplots(4, 1, figsize=(9, 10), sharex=True)
    t = run.time
    axes[0].plot(t, run.signals["tight"]["speed"], lw=0.8)
    axes[0].set_ylabel("span speed [m/s]")
    for span in SPANS:
        axes[1].plot(t, run.signals[span]["tension"], lw=0.8, label=f"{span} span")
    axes[1].set_ylabel("tension [N]")
    axes[1].legend(loc="upper right")
    for ax, span in zip(axes[2:], SPANS):
        amp = run.amplitude(span)
        shown = min(amp.shape[1], PLOT_MODES)
        for i in range(shown):
            ax.plot(t, 1e3 * amp[:, i], lw=0.7, label=f"mode {i + 1}")
        ax.set_ylabel(f"{span}: L f_n [mm]")
        title = f"modes 1-{shown} of {amp.shape[1]} (all in the CSV)" if amp.shape[1] > shown else None
        ax.legend(loc="upper right", ncol=shown, fontsize=8, title=title, title_fontsize=8)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(f"Belt drive at {run.rpm:g} rpm (order {run.config.drive.order:g}, "
                 f"eps = {run.config.drive.eps:.3g}), seed f1(0) = {run.config.seed:g}")
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    return path


def write_run_csv(run: BeltRun, path) -> Path:
    """CSV of one run's time series (SI units)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    cols = ["time_s"]
    data = [run.time]
    for span in SPANS:
        s = run.signals[span]
        for key, unit in (("speed", "m_s"), ("tension", "N"), ("dynamic_tension", "N"), ("w_mid", "m")):
            cols.append(f"{span}_{key}_{unit}")
            data.append(s[key])
        for i in range(s["amplitude"].shape[1]):
            cols.append(f"{span}_amplitude_{i + 1}_m")
            data.append(s["amplitude"][:, i])
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        w.writerows(np.column_stack(data).tolist())
    return path


#: Colours of the regime bands on the resonance map.
REGIME_COLOURS = {"slack": "tab:purple", "supercritical": "tab:brown"}


def regime_bands(rows: Sequence[dict]) -> list[tuple[float, float, str, str]]:
    """(rpm_low, rpm_high, regime, span) of each run of neighbouring sweep points in the same
    non-taut regime; the band reaches halfway to the neighbouring points."""
    done = sorted((r for r in rows if r["status"] == "ok"), key=lambda r: float(r["rpm"]))
    rpm = [float(r["rpm"]) for r in done]
    bands, k = [], 0
    while k < len(done):
        kind = done[k].get("regime", "taut")
        if kind in ("taut", ""):
            k += 1
            continue
        j = k
        while j + 1 < len(done) and done[j + 1].get("regime") == kind:
            j += 1
        lo = rpm[k] if k == 0 else 0.5 * (rpm[k - 1] + rpm[k])
        hi = rpm[j] if j == len(done) - 1 else 0.5 * (rpm[j] + rpm[j + 1])
        bands.append((lo, hi, kind, str(done[k].get("regime_span", ""))))
        k = j + 1
    return bands


def plot_resonance_map(rows: Sequence[dict], config: BeltStudyConfig, path, modes: Sequence[int] = (1, 2)) -> Path:
    """PNG of the resonance map: steady-state peak amplitude and growth rate against rpm per span
    and mode, with the linear-theory bands shaded, the slack and supercritical regimes shaded and
    labelled, and failed points marked."""
    ok = [r for r in rows if r["status"] == "ok" and r.get("regime", "taut") == "taut"]
    bad = [r for r in rows if r["status"] != "ok"]
    regimes = regime_bands(rows)
    bands = predicted_bands(config, modes)
    fig, axes = subplots(2, 2, figsize=(12, 8), sharex=True)
    rpm = np.array([r["rpm"] for r in ok], float)
    for col, span in enumerate(SPANS):
        ax_a, ax_g = axes[0, col], axes[1, col]
        n = sum(1 for k in (ok[0] if ok else {}) if k.startswith(f"{span}_peak_"))
        for i in range(1, n + 1):
            ax_a.semilogy(rpm, [1e3 * r[f"{span}_peak_{i}_m"] for r in ok], ".-", lw=0.7, ms=3,
                          label=f"mode {i}")
            ax_g.plot(rpm, [r[f"{span}_growth_{i}_per_s"] for r in ok], ".-", lw=0.7, ms=3, label=f"mode {i}")
        for (s, m), (lo, c, hi) in bands.items():
            if s != span:
                continue
            for ax in (ax_a, ax_g):
                ax.axvspan(lo, hi, color="orange", alpha=0.3, lw=0)
                ax.axvline(c, color="orange", lw=0.8, ls="--")
            ax_a.annotate(f"2 f{m}(1-c²)", (c, 1.0), xycoords=("data", "axes fraction"),
                          ha="center", va="top", fontsize=8, color="darkorange")
        for lo, hi, kind, where in regimes:
            for ax in (ax_a, ax_g):
                ax.axvspan(lo, hi, color=REGIME_COLOURS[kind], alpha=0.25, lw=0)
            ax_g.annotate(f"{kind}\n({where} span)", (0.5 * (lo + hi), 0.02), xycoords=("data", "axes fraction"),
                          ha="center", va="bottom", fontsize=7, color=REGIME_COLOURS[kind])
        for r in bad:
            for ax in (ax_a, ax_g):
                ax.axvline(r["rpm"], color="red", lw=0.5, alpha=0.5)
        ax_a.set_title(f"{span} span (L = {span_length(config.drive, span):g} m)")
        ax_a.set_ylabel("steady-state peak L f_n [mm]")
        ax_g.set_ylabel("envelope growth rate [1/s]")
        ax_g.set_xlabel("engine speed [rpm]")
        ax_a.legend(loc="upper left", fontsize=8)
    if bad:
        fig.text(0.01, 0.005, f"red lines: {len(bad)} failed point(s), e.g. {bad[0]['error'][:140]}",
                 fontsize=7, color="red")
    fig.suptitle(f"Resonance map: order {config.drive.order:g}, eps_idle = {config.drive.eps_idle:g}, "
                 f"seed f1(0) = {config.seed:g}, {config.t_end:g} s per point; orange: linear theory, "
                 f"purple / brown: slack / supercritical span (no taut-belt result)")
    fig.tight_layout(rect=(0, 0.02, 1, 1))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    return path
