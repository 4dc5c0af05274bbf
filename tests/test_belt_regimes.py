"""Belt study regimes: a span that goes slack or supercritical is a physical result. The regime
comes from the drive's exact periodic steady state; a sweep across the slack band (1550-1825 rpm
with the defaults) records it in its own column, without retries or failures; the resonance map
shades and labels it; ``belt run`` at such a speed explains it in one line and exits 1."""

import math
import subprocess
import sys

import numpy as np
import pytest

from viscostring.core.belt_drive import PeriodicSteadyState
from viscostring.studies.belt import BeltStudyConfig, DriveRegimeError, drive_regime, resonance_sweep, run_belt
from viscostring.studies.belt_output import plot_resonance_map, regime_bands

CONFIG = BeltStudyConfig(t_end=0.02, block=0.004)


@pytest.mark.parametrize("rpm, kind, span", [(1700.0, "slack", "tight"), (1530.0, "supercritical", "tight"),
                                             (1840.0, "supercritical", "tight"), (7500.0, "supercritical", "slack"),
                                             (1500.0, None, None), (3000.0, None, None), (6000.0, None, None)])
def test_regime_from_the_periodic_steady_state(rpm, kind, span):
    """The regime's numbers against the steady state sampled densely (10^5 points a period)."""
    regime = drive_regime(BeltStudyConfig(), rpm)
    if kind is None:
        assert regime is None, regime
        return
    assert (regime.kind, regime.span) == (kind, span), regime
    cfg = BeltStudyConfig().at_rpm(rpm)
    pss = PeriodicSteadyState(cfg.drive)
    t = np.linspace(0.0, 2 * math.pi / cfg.drive.excitation_frequency, 100001)
    sig = pss.signals(t)
    tension = sig[f"tension_{span}"]
    if kind == "slack":
        assert abs(regime.value - tension.min()) < 1e-3 * abs(tension.min()), (regime.value, tension.min())
        first = t[np.argmax(tension <= 0.0)]
    else:
        ratio = sig["speed"] / np.sqrt(tension / cfg.span.rho_A)
        assert abs(regime.value - ratio.max()) < 1e-3 * ratio.max(), (regime.value, ratio.max())
        first = t[np.argmax(ratio >= 1.0)]
    assert abs(regime.time - first) <= t[1], (regime.time, first)
    with pytest.raises(DriveRegimeError, match=f"{span} span"):
        run_belt("unused.ssp", BeltStudyConfig(), rpm)


@pytest.mark.slow
def test_a_sweep_across_the_slack_band_records_the_regime(belt_ssp, tmp_path):
    rpms = [1450.0, 1500.0, 1530.0, 1600.0, 1700.0, 1800.0, 1840.0, 1900.0]
    report = resonance_sweep(belt_ssp, CONFIG, rpms, tmp_path / "band.csv", scheduler="serial", retries=1,
                             progress=False)
    rows = {r["rpm"]: r for r in report.rows}
    assert not report.failed and all(r["status"] == "ok" and r["attempts"] == 1 for r in report.rows), report.rows
    regime = {rpm: rows[rpm]["regime"] for rpm in rpms}
    assert regime == {1450.0: "taut", 1500.0: "taut", 1530.0: "supercritical", 1600.0: "slack", 1700.0: "slack",
                      1800.0: "slack", 1840.0: "supercritical", 1900.0: "taut"}, regime
    for rpm in (1600.0, 1700.0, 1800.0):
        r = rows[rpm]
        assert r["regime_span"] == "tight" and r["regime_value"] < 0.0 and 0.0 <= r["regime_time_s"] < 0.02, r
        value = r["tight_peak_1_m"]
        assert value == "" or math.isnan(value), f"no amplitude is reported for a slack point, got {value!r}"
    for rpm in (1450.0, 1500.0, 1900.0):
        assert rows[rpm]["tight_peak_1_m"] > 0.0, rows[rpm]
    bands = regime_bands(report.rows)
    assert [(b[2], b[3]) for b in bands] == [("supercritical", "tight"), ("slack", "tight"), ("supercritical", "tight")]
    assert bands[1][:2] == (1565.0, 1820.0), bands
    png = plot_resonance_map(report.rows, CONFIG, tmp_path / "band.png")
    assert png.stat().st_size > 10000


@pytest.mark.slow
def test_belt_run_explains_the_regime_in_one_line_and_fails(belt_ssp, tmp_path):
    proc = subprocess.run([sys.executable, "-m", "viscostring.app.cli", "belt", "run", "--rpm", "1700",
                           "--ssp", str(belt_ssp), "--out", str(tmp_path)], capture_output=True, text=True)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 1 and len(lines) == 1, (proc.returncode, proc.stderr)
    assert lines[0].startswith("viscostring belt run: error: at 1700 rpm the tight span goes slack at t = 0.01"), lines
    assert "minimum tension -878.1 N" in lines[0] and not list(tmp_path.iterdir()), lines
