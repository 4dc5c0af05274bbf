"""Stability studies (viscostring.studies.stability_maps): Dask charts equal to serial, failures reported,
tables and plots, nonlinear saturation against the Floquet growth rate, the paper's Figs. 9-10."""

import math
import os
import sys

import cloudpickle
import numpy as np
import pytest

from viscostring import stability as st
from viscostring.studies import stability_maps as ss
from viscostring.studies import stability_output as so
from viscostring.core.excitation import Harmonic

pytestmark = pytest.mark.slow       # long runs: left out of the fast lane (-m 'not slow')

# worker processes cannot import this test module: ship its task functions by value
cloudpickle.register_pickle_by_value(sys.modules[__name__])

SPEC = st.ChartSpec(x="Omega0", x_values=np.linspace(5.0, 6.5, 9), y="b1",
                    y_values=np.linspace(0.0, 0.12, 6), fixed={"b0": 0.3}, n_modes=4)


@pytest.fixture(scope="module")
def client():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=":0") as cluster, distributed.Client(cluster) as c:
        yield c


def _equal(a, b):
    return all(np.array_equal(a[k], b[k], equal_nan=True) for k in st.CHART_FIELDS)


def test_dask_chart_equals_serial(client):
    serial = st.stability_chart(SPEC)
    run = ss.run_chart(SPEC, scheduler=client, rows_per_task=2)
    assert run.n_workers == 2, f"expected the 2-worker cluster, got {run.n_workers}"
    assert run.n_tasks == 3, f"6 rows in chunks of 2 make 3 tasks, got {run.n_tasks}"
    for k in st.CHART_FIELDS:
        assert np.array_equal(run.chart[k], serial[k], equal_nan=True), f"field {k}: Dask != serial"
    assert serial["unstable"].sum() >= 3, f"test premise: the grid crosses a tongue ({serial['unstable'].sum()})"
    assert not run.failures and not run.retried, f"no failures expected: {run.failures}, {run.retried}"


def test_local_cluster_started_by_run_chart():
    spec = st.ChartSpec(x="Omega_f", x_values=np.linspace(5.6, 5.8, 4), y="nu",
                        y_values=[0.0, 0.02, 0.04], fixed={"b0": 0.3}, n_modes=3)
    run = ss.run_chart(spec)                       # its own LocalCluster, one worker per core
    assert run.n_workers == (os.cpu_count() or 1), f"default cluster: one worker per core, got {run.n_workers}"
    assert _equal(run.chart, st.stability_chart(spec)), "own-cluster chart differs from serial"


def _fail_on_row_two(spec, rows):
    if 2 in rows:
        raise RuntimeError("injected failure on row 2")
    return st.chart_rows(spec, rows)


@pytest.mark.parametrize("where", ["serial", "dask"])
def test_failed_chunk_is_reported_not_dropped(where, client):
    scheduler = "serial" if where == "serial" else client
    with pytest.raises(ss.ChartTaskError) as info:
        ss.run_chart(SPEC, scheduler=scheduler, rows_per_task=2, retries=1, task=_fail_on_row_two)
    failures = info.value.failures
    assert [f["rows"] for f in failures] == [[2, 3]], f"failed chunks reported: {failures}"
    assert "injected failure" in failures[0]["error"], f"error text lost: {failures[0]['error']}"
    run = ss.run_chart(SPEC, scheduler=scheduler, rows_per_task=2, retries=0, task=_fail_on_row_two,
                       allow_partial=True)
    serial = st.stability_chart(SPEC)
    assert np.isnan(run.chart["growth_rate"][2:4]).all(), "failed rows must be NaN, not zeros"
    keep = [0, 1, 4, 5]
    assert np.array_equal(run.chart["growth_rate"][keep], serial["growth_rate"][keep]), \
        "rows of the chunks that succeeded must equal serial"


class FlakyOnce:
    """Fails the first attempt of each chunk (a marker file per chunk remembers the attempt)."""

    def __init__(self, folder):
        self.folder = str(folder)

    def __call__(self, spec, rows):
        marker = os.path.join(self.folder, f"attempt-{rows[0]}")
        if not os.path.exists(marker):
            open(marker, "w").close()
            raise RuntimeError("transient failure")
        return st.chart_rows(spec, rows)


def test_transient_failures_are_retried(client, tmp_path):
    run = ss.run_chart(SPEC, scheduler=client, rows_per_task=3, retries=2, task=FlakyOnce(tmp_path))
    assert _equal(run.chart, st.stability_chart(SPEC)), "retried chart differs from serial"
    assert sorted(run.attempts) == [0, 3], f"chunks {sorted(run.attempts)}"
    assert run.retried == {0: 2, 3: 2}, f"each chunk needed exactly two attempts: {run.attempts}"


def test_chart_csv_round_trip_and_plot(tmp_path):
    chart = st.stability_chart(SPEC)
    path = so.save_chart_csv(chart, tmp_path / "chart.csv")
    back = so.load_chart_csv(path)
    assert back.spec == chart.spec, f"spec lost in the table: {back.spec} vs {chart.spec}"
    for k in st.CHART_FIELDS:
        assert np.array_equal(back[k], chart[k], equal_nan=True), f"field {k} does not round-trip"
    png = so.plot_chart(chart, tmp_path / "chart.png")
    head = png.read_bytes()[:8]
    assert head == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000, \
        f"plot is not a PNG with content ({png.stat().st_size} bytes)"


# a point inside the mode-1 speed tongue of the 4-mode model (Floquet growth 0.0391)
TONGUE_POINT = Harmonic(b0=0.3, b1=0.1, Omega0=5.7)


def test_nonlinear_growth_matches_floquet_and_saturates():
    r = ss.saturation_run(TONGUE_POINT, n_modes=4, material=ss.PAPER_MATERIAL, tau_end=400.0)
    rel = r.measured_growth / r.floquet_growth - 1
    assert abs(rel) < 1e-4, f"small-amplitude growth {r.measured_growth:.7g} vs Floquet {r.floquet_growth:.7g}"
    assert r.saturated, "the amplitude must peak before the last third of the run"
    assert 2e-3 < r.peak_displacement < 5e-2, f"peak |w|/L = {r.peak_displacement:.3g}, measured 8.2e-3"
    assert r.displacement[-1] < 0.7 * r.peak_displacement or r.saturated_displacement < r.peak_displacement, \
        "after the peak the amplitude must stay bounded below it"
    growth_needed = math.log(r.peak_displacement / r.displacement[0])
    assert growth_needed > 8.0, f"the run must grow by > e^8 from a0 (grew e^{growth_needed:.1f})"


def test_linear_core_solver_grows_at_the_floquet_rate():
    """k1 = 0 through the nonlinear solver (StringModel + simulate): pure exponential growth."""
    lin = {"kind": "three-parameter", "k1": 0.0, "k2": 0.5, "k3": 1000.0}
    r = ss.saturation_run(TONGUE_POINT, n_modes=4, material=lin, tau_end=150.0)
    assert abs(r.measured_growth / r.floquet_growth - 1) < 1e-4, \
        f"linear core-solver growth {r.measured_growth:.7g} vs Floquet {r.floquet_growth:.7g}"
    assert not r.saturated, "a linear string must not saturate"


def test_saturation_map_serial(tmp_path):
    spec = st.ChartSpec(x="Omega0", x_values=[5.0, 5.7], y="b1", y_values=[0.1], fixed={"b0": 0.3},
                        n_modes=4)
    report, arrays = ss.saturation_map(spec, tmp_path / "sat.csv", scheduler="serial", tau_end=400.0,
                                       progress=False)
    assert not report.failed, f"failed points: {report.failed}"
    assert arrays["peak_displacement"][0, 0] == 0.0, "Omega0 = 5 is stable: no saturation run"
    assert 2e-3 < arrays["peak_displacement"][0, 1] < 5e-2, f"peak at the tongue point {arrays['peak_displacement']}"
    again, _ = ss.saturation_map(spec, tmp_path / "sat.csv", scheduler="serial", tau_end=400.0, progress=False)
    assert len(again.reused) == 2 and not again.computed, "a repeated call must reuse the table"
    png = so.plot_saturation(spec, arrays, tmp_path / "sat.png")
    assert png.stat().st_size > 5_000, "saturation plot missing"


def test_paper_figs_9_10_verdicts(tmp_path):
    rows = ss.paper_verdicts(mode_counts=(2, 4, 8))
    by = {(r["figure"], r["b1"]): r for r in rows}
    assert len(rows) == 6, f"six cases expected, got {len(rows)}"
    for fig in ("Fig. 9", "Fig. 10"):
        r0 = by[(fig, 0.0)]
        assert not any(r0["unstable"].values()) and r0["agrees_with_paper"] is None, f"{fig} b1=0: {r0['verdict']}"
    r = by[("Fig. 9", 0.6)]
    assert r["c_max"] > 1 and r["agrees_with_paper"] and r["growth"][8] > r["growth"][4] > 0.1, \
        f"Fig. 9 b1=0.6 is supercritical and diverges faster with N: {r['growth']}"
    r = by[("Fig. 9", 0.4)]
    assert abs(r["continuum_rotation"] - 1.0) < 1e-9 and r["continuum_growth"] > 0.3, \
        f"Fig. 9 b1=0.4: round-trip map locked 1:1 with growth 0.416, got {r['continuum_rotation']}, {r['continuum_growth']}"
    r = by[("Fig. 10", 0.3)]
    assert r["agrees_with_paper"] is False and not any(r["unstable"].values()), \
        f"Fig. 10 b1=0.3 is linearly stable for every N: {r['verdict']}"
    assert abs(r["continuum_rotation"] - round(r["continuum_rotation"])) > 0.1, \
        f"Fig. 10 b1=0.3: round trip {r['continuum_rotation']} periods must not be locked"
    path = so.write_paper_verdicts(rows, tmp_path / "paper.csv")
    assert len(path.read_text().splitlines()) == 7, "header + 6 rows"
