"""Validation report (quick settings): every claim section is written with measured numbers and working links."""

from __future__ import annotations

import re

import pytest

from viscostring.studies import figures as F
from viscostring.studies import report as R
from viscostring.studies import report_page as P

pytestmark = pytest.mark.slow       # long runs: left out of the fast lane (-m 'not slow')

SECTIONS = ["conclusion-1", "conclusion-2", "conclusion-3", "conclusion-4", "trend-fig4", "trend-fig5",
            "trend-speed", "check-7.1", "check-7.2-7.3", "check-7.4", "check-7.5", "check-7.6", "check-7.7",
            "erratum-eq13-A3", "erratum-eq15-17", "erratum-eq16b", "erratum-tension", "erratum-values", "regime",
            "frame-material", "material-frame"]


@pytest.fixture(scope="module")
def results():
    return R.measure(quick=True)


@pytest.fixture(scope="module")
def page(tmp_path_factory, results):
    out = tmp_path_factory.mktemp("report")
    path = P.write_validation_report(out / "VALIDATION.md", quick=True, results=results)
    return path, path.read_text(encoding="utf-8")


def _items(results):
    return {it.ident: it for group in ("conclusions", "trends", "checks", "errata", "frame") for it in results[group]}


def test_page_has_every_claim_section(page):
    _, text = page
    for ident in SECTIONS:
        assert f'<a id="{ident}"></a>' in text, f"section {ident} missing"
    assert "QUICK settings" in text, "a quick page must say that its numbers are not representative"
    for heading in ("## Summary", "## The paper's conclusions", "## Trends stated in section 6",
                    "## Analytic checks (docs/model.md 7)", "## Misprints in the paper"):
        assert heading in text, f"heading {heading!r} missing"


def test_figure_links_resolve(page):
    path, text = page
    links = set(re.findall(r"\]\(([^)#]+\.(?:png|csv))\)", text))
    assert links, "the page links no figures"
    for link in links:
        assert (path.parent / link).is_file(), f"broken link {link}"
    for name in F.FIGURES:
        assert (path.parent / P.DEFAULT_FIGURES_DIR / f"{name}.png").is_file(), f"{name}.png not written"


def test_no_check_fails_and_every_item_has_a_measured_headline(results):
    items = _items(results)
    assert set(SECTIONS) - {"regime", "material-frame"} <= set(items), f"items missing: {set(SECTIONS) - set(items)}"
    for ident, it in items.items():
        assert "FAIL" not in it.verdict and "NOT confirmed" not in it.verdict, f"{ident}: {it.verdict}"
        assert P.headline(it) not in ("", "-") or ident == "erratum-tension", f"{ident}: no headline"


def test_misprint_verifications_measure_the_corrected_forms(results):
    items = _items(results)
    coef = items["erratum-eq15-17"].numbers
    assert coef["deviation"] < 1e-9, f"two-mode coefficients off the corrected forms by {coef['deviation']:.2e}"
    assert coef["elastic_Q1"][0] == pytest.approx(3 / 8) and coef["elastic_Q2"][3] == pytest.approx(6.0)
    assert coef["hereditary_Q1"][1] == pytest.approx(2.0), "hereditary f2 g1 g2 coefficient in Q1"
    acc = items["erratum-eq16b"].numbers
    assert acc["exact_error"] < 1e-8 < 0.1 < acc["printed_error"], acc
    assert items["erratum-eq13-A3"].numbers["eq13_deviation"] < 1e-12
    assert items["erratum-values"].numbers["k3_from_values"] < 1e-3, "the paper's physical values give a tiny k3"


def test_claims_carry_the_measured_trends(results):
    items = _items(results)
    assert items["conclusion-2"].numbers["falls_with_k3"], "section 6.1: frequency falls with k3 on [0.1, 10]"
    assert items["conclusion-3"].numbers["rises"], "conclusion 3: frequency rises with k1"
    assert items["trend-speed"].numbers["falls"], "frequency falls with speed"
    par = items["conclusion-4"].numbers
    assert par["scan_N2"] and par["tongue_scaling"], "the report's parametric claims come from Floquet multipliers"
    assert par["both_frequencies_resonate"], f"tongue scaling {par['tongue_scaling']}"
    assert items["check-7.5"].numbers["growth"] == pytest.approx(items["check-7.5"].numbers["theory"], rel=0.05)


def test_material_frame_section_carries_the_measured_changes(results, page):
    """The frame section: every case x strain with its changes; at k3 = 1000 the averaged-strain
    frequency moves by < 1e-3 relative, for k3 <= 10 by more than its N-dependence; the frame
    figures and tables are written next to the page."""
    frame = _items(results)["frame-material"].numbers
    rows = frame["rows"]
    assert len(rows) == 12 and {r["strain"] for r in rows} == {"local", "averaged"}
    stiff = [r for r in rows if r["k3"] >= 1000.0 and r["strain"] == "averaged"]
    assert all(abs(r["domega_rel"]) < 1e-3 for r in stiff), [r["domega_rel"] for r in stiff]
    slow = [r for r in rows if r["k3"] < 1000.0]
    assert all(abs(r["domega_rel"]) > r["domega_rel_N"] for r in slow), [(r["domega_rel"], r["domega_rel_N"]) for r in slow]
    path, text = page
    for name in ("frame_changes.png", "frame_f1.png", "frame_study.csv", "frame_f1.csv"):
        assert (path.parent / P.DEFAULT_FIGURES_DIR / name).is_file(), f"{name} not written"
        assert name in text, f"{name} not linked"


def test_regime_table_lists_every_converged_case(results):
    rows, outside = results["regime"]
    n_cases = sum(len(R.cases(d)) for d in results["figures"].values() if d.converged_variant)
    assert len(rows) == n_cases
    assert any(case == "k1 = 20" for _, case, _, _ in outside), "Fig. 8 k1 = 20 (f1(0) = 0.05) must be outside"
