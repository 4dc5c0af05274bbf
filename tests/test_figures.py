"""The paper's figures (quick settings): physics numbers of each figure's data, and readable PNG/CSV files."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from viscostring.studies import figure_output
from viscostring.studies import figures as F
from viscostring.core.model import linear_frequencies

pytestmark = pytest.mark.slow       # long runs: left out of the fast lane (-m 'not slow')


@pytest.fixture(scope="module")
def data():
    """All figures' data at the quick settings (runs are memoized, so the files fixture reuses them)."""
    return F.compute_figures(quick=True)


@pytest.fixture(scope="module")
def files(tmp_path_factory, data):
    out = tmp_path_factory.mktemp("figures")
    return out, figure_output.reproduce_figures(out, quick=True)


def _freq(fig, key):
    return fig.get(key).info["frequency"]


# -- physics of each figure ---------------------------------------------------------------------
def test_fig3_relaxation_modulus_at_k3_tau_one(data):
    fig = data["fig3"]
    phi = fig.get("k2_0.5").values["E_over_E0"]
    expected = (1 - F.K2) + F.K2 * math.exp(-1.0)
    assert np.interp(1.0, fig.x, phi) == pytest.approx(expected, rel=1e-12), "E/E(0) at k3 tau = 1"
    assert phi[0] == pytest.approx(1.0, rel=1e-15), "E(0)/E(0) must be 1"
    assert phi[-1] == pytest.approx(1 - F.K2, abs=F.K2 * math.exp(-fig.x[-1]) * 1.0001), "relaxed limit 1 - k2"
    days = fig.get("paper_units").values["t_days"]
    assert np.interp(1.0, fig.x, days) == pytest.approx(300.0 / 60000.0), "relaxation time eta2/(E1+E2) in days"


def test_fig4_more_terms_are_closer_to_the_converged_run(data):
    paper, conv = data["fig4"], data["fig4_converged"]
    finest = conv.series[-1].values["f1"]
    errs = [np.abs(paper.get(f"N{n}").values["f1"] - finest).max() for n in (2, 3, 4)]
    assert errs[0] > errs[1] > errs[2], f"errors of the 2-, 3-, 4-term runs against N = {conv.series[-1].n_modes}: {errs}"
    assert np.all(np.isnan(paper.get("N2").values["f3"])), "the two-term run has no f3"
    assert paper.get("N4").values["f1"][0] == pytest.approx(F.F1_SMALL), "f1(0)"


def test_fig5_error_at_the_small_step_below_the_large_step(data):
    m = data["fig5"].metrics
    coarse, fine = m["lee_rogers_0.01"]["max_error_f1"], m["lee_rogers_0.001"]["max_error_f1"]
    assert fine < coarse / 10.0, f"Lee-Rogers error {coarse:.2e} at 0.01, {fine:.2e} at 0.001"
    assert m["linear_0.01"]["max_error_f1"] < coarse / 10.0, "the linear rule must beat Lee-Rogers at the same step"
    assert coarse < 1e-2 * F.F1_SMALL, f"Lee-Rogers at 0.01 off by {coarse:.2e}: not the same solution"


def test_fig6_frequency_falls_with_speed_near_the_linear_value(data):
    fig = data["fig6"]
    w = [_freq(fig, f"c{c:g}") for c in F.FIG6_SPEEDS]
    assert w[0] > w[1] > w[2], f"frequency must fall with speed: {w}"
    for c, wc in zip(F.FIG6_SPEEDS, w):
        lin = math.pi * (1 - c * c)
        # hardening: above the linear value, by a few per cent at f1(0) = 0.01
        assert 1.0 < wc / lin < 1.12, f"c = {c}: omega {wc:.4f} vs linear {lin:.4f}"


def test_fig7_frequency_ordering_in_k3(data):
    fig = data["fig7"]
    w = {k: _freq(fig, k) for k in ("k3_0.1", "k3_1", "k3_10", "elastic")}
    assert w["k3_0.1"] > w["k3_1"] > w["k3_10"], f"frequency must fall as k3 grows 0.1 -> 10 (section 6.1): {w}"
    assert w["elastic"] < w["k3_1"], f"the relaxed elastic string must be softer than k3 = 1: {w}"


def test_fig8_frequency_rises_with_k1(data):
    fig = data["fig8"]
    w = [_freq(fig, f"k1_{k1:g}") for k1 in F.FIG8_K1]
    assert w[0] < w[1] < w[2], f"frequency must rise with k1: {w}"
    lin = linear_frequencies(4, F.SPEED)[0]
    assert w[0] == pytest.approx(lin, rel=5e-3), f"linear string: {w[0]:.4f} vs eigenfrequency {lin:.4f}"


def test_fig9_supercritical_intervals_are_where_c_exceeds_one(data):
    fig = data["fig9"]
    sup = fig.metrics["supercritical"]
    assert list(sup) == ["b1_0.6"], f"only b1 = 0.6 reaches c >= 1: {list(sup)}"
    start, end = sup["b1_0.6"][0]
    # c = 0.5 + 0.6 sin(Omega0 tau) >= 1  <=>  sin >= 5/6
    t0 = math.asin(5.0 / 6.0) / F.FIG9_OMEGA0
    t1 = (math.pi - math.asin(5.0 / 6.0)) / F.FIG9_OMEGA0
    assert (start, end) == pytest.approx((t0, t1), abs=1e-3), f"supercritical interval {start, end}"
    assert any("supercritical" in n for n in fig.notes), "the figure must say that the speed is supercritical"
    assert not data["fig10"].metrics["supercritical"], "Fig. 10 stays subcritical (b0 + b1 <= 0.9)"


def test_converged_variants_mark_the_steepening_runs(data):
    conv = data["fig8_converged"]
    k1_20 = [s for s in conv.series if s.case == "k1 = 20"]
    linear = [s for s in conv.series if s.case.startswith("linear")]
    # quick settings stop at N = 8, below the 12 modes the steepening check needs: the estimate
    # still ranks them (measured 7.1e-3 for k1 = 20 against 2.5e-3 for the linear string at N = 8,
    # whose predicted count is 15 modes)
    assert k1_20[-1].info["converged"] is False and "NOT converged" in k1_20[-1].label, k1_20[-1].label
    assert k1_20[-1].info["truncation_max"] > 2.0 * linear[-1].info["truncation_max"], (k1_20[-1].info, linear[-1].info)
    assert linear[-1].info["truncation_max"] < 3e-3 and linear[-1].info["modes_needed"] <= 16, linear[-1].info
    assert k1_20[0].info["diff_to_finest"] > 0.05, "four modes at f1(0) = 0.05 must differ visibly from the finest N"
    two_mode = data["fig9_converged"].series[0]
    assert two_mode.n_modes == 2 and "steepening unchecked at N < 12" in two_mode.label, two_mode.label


def test_mean_frequency_of_a_sine():
    tau = np.linspace(0, 10, 1001)
    assert F.mean_frequency(tau, np.cos(3.0 * tau)) == pytest.approx(3.0, rel=1e-4)
    assert math.isnan(F.mean_frequency(tau, np.ones_like(tau))), "no crossings: nan"


def test_select_figures():
    assert F.select_figures([6]) == ["fig6", "fig6_converged"]
    assert F.select_figures("fig3") == ["fig3"]
    with pytest.raises(ValueError, match="which"):
        F.select_figures(["fig11"])


# -- files -------------------------------------------------------------------------------------
def test_every_figure_written_as_png_and_csv(files):
    out, written = files
    names = {p.name for p in written}
    for fig in F.FIGURES:
        assert f"{fig}.png" in names and f"{fig}.csv" in names, f"{fig} missing from {sorted(names)}"
        assert (out / f"{fig}.png").stat().st_size > 0


def test_png_files_open(files):
    import matplotlib.image as mpimg
    _, written = files
    for p in written:
        if p.suffix == ".png":
            img = mpimg.imread(p)
            assert img.ndim == 3 and img.shape[0] > 200 and img.shape[1] > 400, f"{p.name}: shape {img.shape}"


def test_csv_files_have_the_data_columns(files, data):
    _, written = files
    for p in written:
        if p.suffix != ".csv":
            continue
        fig = data[p.stem]
        with open(p, newline="") as fh:
            rows = list(csv.reader(fh))
        header = rows[0]
        assert header == list(fig.columns()), f"{p.name}: columns {header[:4]}..."
        table = np.array(rows[1:], float)
        assert table.shape == (fig.x.size, len(header)), f"{p.name}: shape {table.shape}"
        assert np.allclose(table[:, 0], fig.x), f"{p.name}: first column must be {fig.x_name}"
        first_f1 = next(i for i, h in enumerate(header) if h.endswith("_f1") or h.endswith("E_over_E0"))
        assert np.isfinite(table[:, first_f1]).all(), f"{p.name}: non-finite {header[first_f1]}"
