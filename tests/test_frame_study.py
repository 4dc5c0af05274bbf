"""The frame study's measurements (viscostring.studies.frame_study) on known signals and one case."""

import csv

import numpy as np

from viscostring.studies import frame_study


def test_decay_rate_is_the_mean_relative_energy_loss():
    """A linear trend of 3 % per unit tau under an oscillation (the exchange with the stored
    energy) of 0.05 % of W: the fitted rate is 0.03 to 1 %."""
    tau = np.linspace(0.0, 10.0, 2001)
    W = 2.0 * (1.0 - 0.03 * tau) + 1e-3 * np.sin(40.0 * tau)
    rate = frame_study.decay_rate(tau, W)
    assert abs(rate / 0.03 - 1.0) < 1e-2, f"decay rate {rate:.5f}, expected 0.03"


def test_one_case_row_and_its_files(tmp_path):
    """k3 = 1, c = 0.2, span-averaged strain, quick settings: the material frame raises the
    frequency (measured +2.1e-3 at tau <= 10), far more than the frame change moves with N; the
    CSV and the figure are written."""
    rows = frame_study.measure(quick=True, cases=[("Fig. 7, k3 = 1", 1.0, 0.2)], strains=["averaged"])
    (row,) = rows
    assert row["domega_rel"] > 5e-4, f"frequency change {row['domega_rel']:.2e}"
    assert row["domega_rel_N"] < 1e-2 * row["domega_rel"], (
        f"frame change moves by {row['domega_rel_N']:.1e} with N, against {row['domega_rel']:.1e}")
    assert row["converged"], f"estimated truncation error {row['truncation_error']:.1e}"
    written = frame_study.write_outputs(rows, tmp_path)
    with written[0].open() as fh:
        table = list(csv.DictReader(fh))
    assert len(table) == 1 and float(table[0]["domega_rel"]) == row["domega_rel"]
    assert all(p.suffix == ".png" and p.stat().st_size > 5000 for p in written[1:3]), written
    with written[3].open() as fh:
        traces = list(csv.reader(fh))
    n_rows = -(-row["tau"].size // frame_study.TRACE_STRIDE)
    assert len(traces) == 1 + n_rows and len(traces[0]) == 3, (len(traces), traces[0])
