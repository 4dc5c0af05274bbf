"""The parametric resonance band of the tight span sits where linear theory puts it, and moves with
load, tension and span length as that theory says.

Two levels of linear theory:
- the formula (docs/model.md 7.5, tension fluctuation only): centre where the order frequency is
  2 f1 (1 - c^2), half-width nu |sin(pi c)| / (2 c), growth nu |sin(pi c)| / (4 c) (c2 / L per s);
- the exact linear theory of the co-simulated system: Floquet multipliers of the N = 4 linear
  Galerkin span under the drive's exact periodic speed, acceleration and tension
  (belt_study.floquet_growth), which the formula approximates.

The co-simulation (drive FMU + span FMUs through the master) is compared with both. Most runs use
5x the default crank fluctuation (eps_idle = 0.15): the centre does not depend on it to first
order, width and growth scale with it, so 0.3 s runs resolve the band. One check runs at the
default fluctuation (band ~30 rpm wide, growth ~3 1/s).

Tolerances and why (measured values in brackets):
- co-simulated growth within 10 % of the Floquet growth at the formula's centre and at +-hw/2
  [<= 4.7 %]: the growth is fitted to block peaks of a seed that is a pure sin(pi x), not a
  Floquet eigenvector, so the non-resonant components beat on top of the exponential;
- growth 2.5 half-widths outside the band below 10 % of the centre value [<= 2.6 %];
- exact linear band (Floquet, default fluctuation) centred on the formula within 0.5 half-widths
  [+0.33 hw = +5 rpm]: the N = 4 Galerkin f1 is 0.22 % high (+5.5 rpm), and the formula leaves
  out the speed fluctuation and O(nu^2) terms; its width within 30 % of the formula's.
Near the band edges (~1 half-width) a 0.3 s record cannot tell growth from the slow, large beats
of a barely stable solution, so no growth comparison is made there.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from viscostring.core.belt_drive import DriveParameters, PeriodicSteadyState, parametric_band, tension_fluctuation_ratio
from viscostring.studies.belt import BeltStudyConfig, floquet_growth, point_metrics, run_belt

pytestmark = pytest.mark.slow       # long runs: left out of the fast lane (-m 'not slow')

EPS_IDLE = 0.15
T_RUN, BLOCK = 0.3, 0.01
BASE = "default (M2 = 4 N m, tight span 527 N)"
CASES = {
    BASE: {},
    "unloaded (M2 = 0: 400 N, the unloaded drive's 'near 4000 rpm')": {"M2": 0.0},
    "tension +30 %": {"T_pre": 520.0},
    "tight span +20 % longer": {"L_t": 0.36},
}
POINTS = (-2.5, -0.5, 0.0, 0.5, 2.5)     # in half-widths from the formula's centre


def formula(drive: DriveParameters, rho_A: float):
    """(rpm_low, rpm_centre, rpm_high, growth at the centre [1/s]) of the tight span's mode 1."""
    lo, c, hi = parametric_band(drive, "tight", rho_A)
    q = drive.with_(rpm=c)
    c2 = math.sqrt(PeriodicSteadyState(q).mean_tension("tight") / rho_A)
    b0 = q.belt_speed / c2
    nu = tension_fluctuation_ratio(q, "tight")
    return lo, c, hi, nu * abs(math.sin(math.pi * b0)) / (4 * b0) * c2 / drive.L_t


@pytest.fixture(scope="module")
def bands(belt_ssp):
    out = {}
    base_centre = formula(DriveParameters(eps_idle=EPS_IDLE), 0.12)[1]
    for label, changes in CASES.items():
        cfg = BeltStudyConfig(drive=DriveParameters(eps_idle=EPS_IDLE, **changes), t_end=T_RUN, block=BLOCK)
        lo, c, hi, sigma = formula(cfg.drive, cfg.span.rho_A)
        hw = 0.5 * (hi - lo)
        rpms = {k: c + k * hw for k in POINTS}
        sim = {k: point_metrics(run_belt(belt_ssp, cfg, r))["tight_growth_1_per_s"] for k, r in rpms.items()}
        flo = {k: floquet_growth(cfg, r) for k, r in rpms.items()}
        at_base = None
        if label != BASE:
            at_base = point_metrics(run_belt(belt_ssp, cfg, base_centre))["tight_growth_1_per_s"]
        out[label] = {"centre": c, "hw": hw, "sigma": sigma, "sim": sim, "floquet": flo,
                      "at_base_centre": at_base}
    return out


@pytest.mark.parametrize("label", list(CASES))
def test_cosimulated_growth_follows_linear_theory_across_the_band(bands, label):
    b = bands[label]
    sim, flo, sigma = b["sim"], b["floquet"], b["sigma"]
    assert abs(flo[0.0] - sigma) < 0.05 * sigma, \
        f"{label}: Floquet growth {flo[0.0]:.2f} 1/s at the centre vs formula {sigma:.2f} 1/s"
    for k in (-0.5, 0.0, 0.5):
        assert sim[k] > 0.5 * sigma, f"{label}: no growth ({sim[k]:.2f} 1/s) at {k:+} hw inside the band"
        assert abs(sim[k] - flo[k]) < 0.1 * sigma, \
            f"{label}: co-simulated growth {sim[k]:.2f} 1/s vs Floquet {flo[k]:.2f} 1/s at {k:+} hw"
    for k in (-2.5, 2.5):
        assert abs(sim[k]) < 0.1 * sigma and flo[k] < 1e-3 * sigma, \
            f"{label}: at {k:+} half-widths growth {sim[k]:.2f} (Floquet {flo[k]:.2e}) 1/s, should be stable"


def test_band_moves_as_the_physics_says(bands):
    centre = {label: b["centre"] for label, b in bands.items()}
    base = centre[BASE]
    unloaded, tense, longer = (centre[k] for k in list(CASES)[1:])
    assert abs(unloaded - 4000.0) < 100.0, f"unloaded band at {unloaded:.0f} rpm, docs/belt_drive.md: ~4030"
    assert unloaded < base - 300.0, f"the load raises the tight tension and the band: {unloaded:.0f} vs {base:.0f}"
    assert tense > base + 300.0, f"more tension must move the band up: {base:.0f} -> {tense:.0f} rpm"
    assert longer < base - 300.0, f"a longer span must move the band down: {base:.0f} -> {longer:.0f} rpm"
    for label, b in bands.items():
        if label == BASE:
            continue
        assert abs(b["at_base_centre"]) < 0.1 * b["sigma"], \
            f"{label}: still growing ({b['at_base_centre']:.2f} 1/s) at the default band centre {base:.0f} rpm"


def test_exact_linear_band_is_centred_on_the_formula_at_default_fluctuation():
    cfg = BeltStudyConfig()
    lo, c, hi, sigma = formula(cfg.drive, cfg.span.rho_A)
    hw = 0.5 * (hi - lo)
    rpms = np.linspace(c - 2.5 * hw, c + 2.5 * hw, 51)
    g = np.array([floquet_growth(cfg, r) for r in rpms])
    unstable = rpms[g > 1e-3 * g.max()]
    mid, width = 0.5 * (unstable[0] + unstable[-1]), unstable[-1] - unstable[0]
    assert unstable[0] > rpms[0] and unstable[-1] < rpms[-1], "the unstable interval must be bracketed"
    assert abs(mid - c) < 0.5 * hw, f"Floquet band centre {mid:.1f} rpm vs formula {c:.1f} rpm (hw {hw:.1f})"
    assert abs(width - (hi - lo)) < 0.3 * (hi - lo), f"Floquet band width {width:.1f} rpm vs formula {hi - lo:.1f}"
    assert abs(g.max() - sigma) < 0.05 * sigma, f"peak Floquet growth {g.max():.2f} vs formula {sigma:.2f} 1/s"


def test_band_at_the_default_fluctuation(belt_ssp):
    """eps_idle = 0.03 (docs/belt_drive.md): ~30 rpm wide band at ~4632 rpm growing at ~3 1/s."""
    cfg = BeltStudyConfig(t_end=1.0, block=0.02)
    lo, c, hi, sigma = formula(cfg.drive, cfg.span.rho_A)
    assert 20.0 < hi - lo < 40.0 and 4550.0 < c < 4700.0, f"default band [{lo:.0f}, {hi:.0f}] rpm"
    g_c = point_metrics(run_belt(belt_ssp, cfg, c))["tight_growth_1_per_s"]
    g_out = point_metrics(run_belt(belt_ssp, cfg, c + 3.0 * (hi - lo)))["tight_growth_1_per_s"]
    f_c = floquet_growth(cfg, c)
    assert abs(g_c - f_c) < 0.1 * sigma, f"growth {g_c:.2f} 1/s at {c:.0f} rpm, Floquet {f_c:.2f}, formula {sigma:.2f}"
    assert abs(g_out) < 0.1 * sigma, f"growth {g_out:.2f} 1/s three band widths above the band"
