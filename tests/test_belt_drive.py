"""Drive model (belt_drive.py): exact periodic solution against the equations and the RK4 stepper,
torque balance, belt slack, and the linear resonance prediction against its closed form."""

from __future__ import annotations

import math

import numpy as np
import pytest

from viscostring.core.belt_drive import (BeltDrive, BeltSlackError, DriveParameters, PeriodicSteadyState,
                                    parametric_band, parametric_resonance_rpm, tension_fluctuation_ratio)

RHO_A = 0.12


def _rates_residual(p: DriveParameters, t: np.ndarray, dt: float = 1e-7) -> tuple[float, float]:
    """Relative residuals of d' = s - u and I2 omega2' = r2 K (d + beta d') - M2 - c_alt omega2
    for the periodic solution, with centred differences."""
    pss = PeriodicSteadyState(p)
    K = p.k_tight + p.k_slack

    def state(tt):
        return np.array([pss.state(x) for x in tt])

    y, yp, ym = state(t), state(t + dt), state(t - dt)
    dd = (yp[:, 0] - ym[:, 0]) / (2 * dt)
    dw = (yp[:, 1] - ym[:, 1]) / (2 * dt)
    s = p.r1 * p.omega_e * (1 + p.eps * np.sin(p.excitation_frequency * t))
    res_d = dd - (s - p.r2 * y[:, 1])
    res_w = p.I2 * dw - (p.r2 * K * (y[:, 0] + p.beta * dd) - p.M2 - p.c_alt * y[:, 1])
    return (float(np.max(np.abs(res_d)) / np.max(np.abs(dd))),
            float(np.max(np.abs(res_w)) / (p.r2 * K * np.max(np.abs(y[:, 0] - pss.d_mean)))))


@pytest.mark.parametrize("rpm", [1000.0, 3000.0, 4632.0])
def test_periodic_solution_satisfies_the_drive_equations(rpm):
    # c_alt > 0 exercises the viscous-loss terms of the mean and harmonic parts too.
    p = DriveParameters(rpm=rpm, c_alt=1e-4)
    t = np.linspace(0.0, 0.05, 41)
    res_d, res_w = _rates_residual(p, t)
    # centred differences with dt = 1e-7 s: truncation ~ (omega dt)^2 / 6 < 1e-9, round-off ~1e-8
    assert res_d < 1e-6, f"d' = s - u violated by {res_d:.2e} (relative) at {rpm} rpm"
    assert res_w < 1e-6, f"alternator equation violated by {res_w:.2e} (relative) at {rpm} rpm"


def test_mean_tensions_balance_the_load_torque():
    p = DriveParameters()
    pss = PeriodicSteadyState(p)
    Tt, Ts = pss.mean_tension("tight"), pss.mean_tension("slack")
    assert abs(p.r2 * (Tt - Ts) - p.M2) < 1e-12 * p.M2, \
        f"r2 (T_t - T_s) = {p.r2 * (Tt - Ts)!r} N m, expected the load torque M2 = {p.M2} N m"
    expected = p.T_pre + p.k_tight * p.M2 / (p.r2 * (p.k_tight + p.k_slack))
    assert Tt == pytest.approx(expected, rel=1e-12), f"tight mean tension {Tt} N, expected {expected} N"
    # docs/belt_drive.md values give ~527 N on the tight side (not the 400 N installation tension)
    assert 520.0 < Tt < 535.0, f"tight mean tension {Tt:.1f} N outside the expected ~527 N"


def test_rk4_stepper_converges_to_the_exact_periodic_solution_at_fourth_order():
    p = DriveParameters(rpm=4000.0)
    pss = PeriodicSteadyState(p)
    t_end = 0.1
    d_exact, w_exact = pss.state(t_end)
    errors = []
    for h in (2e-4, 1e-4, 5e-5):
        drive = BeltDrive(p, max_step=h)
        drive.advance_to(t_end)
        errors.append(abs(drive.d - d_exact) / abs(pss.d_amp))
    rates = [math.log2(errors[i] / errors[i + 1]) for i in range(2)]
    assert all(3.5 < r < 4.5 for r in rates), f"observed orders {rates} (errors {errors}), RK4 is 4"
    assert errors[-1] < 1e-6, f"error {errors[-1]:.2e} of the default-size step is too large"


def test_stepper_outputs_match_the_periodic_signals():
    p = DriveParameters(rpm=2500.0)
    pss = PeriodicSteadyState(p)
    drive = BeltDrive(p)
    drive.advance_to(0.0371)
    out = drive.outputs()
    sig = {k: float(v[0]) for k, v in pss.signals(np.array([0.0371])).items()}
    for name, got in (("speed", out.speed), ("acceleration", out.acceleration),
                      ("tension_tight", out.tension_tight), ("tension_slack", out.tension_slack)):
        scale = max(abs(sig[name]), 1.0)
        assert abs(got - sig[name]) < 1e-7 * scale, f"{name}: stepper {got!r}, exact {sig[name]!r}"
    # the acceleration output is the derivative of the speed output
    dt = 1e-7
    v = pss.signals(np.array([0.0371 - dt, 0.0371 + dt]))["speed"]
    assert sig["acceleration"] == pytest.approx((v[1] - v[0]) / (2 * dt), rel=1e-5), \
        "acceleration is not dv/dt"


def test_belt_goes_slack_at_the_rotational_resonance():
    p = DriveParameters()
    rpm_res = p.rotational_frequency / p.order * 60 / (2 * math.pi)
    assert 1650 < rpm_res < 1750, f"rotational resonance at {rpm_res:.0f} rpm, expected ~1693"
    assert PeriodicSteadyState(p.with_(rpm=1700.0)).min_tension("tight") < 0.0, \
        "at 1700 rpm the tight-span tension swing should exceed its mean"
    for rpm in (1400.0, 2000.0):
        assert PeriodicSteadyState(p.with_(rpm=rpm)).min_tension("tight") > 0.0, \
            f"at {rpm} rpm the belt should stay taut"
    with pytest.raises(BeltSlackError, match="tight span tension") as info:
        drive = BeltDrive(p.with_(rpm=1700.0))
        drive.advance_to(0.05)
    assert "rpm=1700" in str(info.value), f"message should name the speed: {info.value}"


@pytest.mark.parametrize("changes", [{"M2": 0.0}, {"M2": 0.0, "T_pre": 520.0},
                                     {"M2": 0.0, "L_t": 0.36}])
def test_resonance_prediction_matches_closed_form(changes):
    """With M2 = 0 the span tension is T_pre and the band centre solves the quadratic
    k x = 2 f1 (1 - (2 pi r1 x / c2)^2), x = rpm/60, f1 = c2 / (2 L)."""
    p = DriveParameters(**changes)
    c2 = math.sqrt(p.T_pre / RHO_A)
    f1 = c2 / (2 * p.L_t)
    a = 2 * f1 * (2 * math.pi * p.r1 / c2) ** 2
    x = (-p.order + math.sqrt(p.order ** 2 + 8 * a * f1)) / (2 * a)
    rpm = parametric_resonance_rpm(p, "tight", RHO_A)
    assert rpm == pytest.approx(60 * x, rel=1e-9), f"{changes}: {rpm} rpm, closed form {60 * x} rpm"


def test_band_moves_with_tension_and_span_length_and_width_scales_with_fluctuation():
    base = DriveParameters()
    c0 = parametric_resonance_rpm(base, "tight", RHO_A)
    assert 4550 < c0 < 4700, f"default tight-span band centre {c0:.0f} rpm (expected ~4630)"
    c_unloaded = parametric_resonance_rpm(base.with_(M2=0.0), "tight", RHO_A)
    assert abs(c_unloaded - 4000) < 100, f"at T = 400 N the band is 'near 4000 rpm': {c_unloaded:.0f}"
    assert parametric_resonance_rpm(base.with_(T_pre=480.0), "tight", RHO_A) > c0 + 200, \
        "higher tension (stiffer, faster waves) must move the band up"
    assert parametric_resonance_rpm(base.with_(L_t=0.36), "tight", RHO_A) < c0 - 200, \
        "a longer span (lower f1) must move the band down"
    lo, c, hi = parametric_band(base, "tight", RHO_A)
    lo5, c5, hi5 = parametric_band(base.with_(eps_idle=5 * base.eps_idle), "tight", RHO_A)
    assert c5 == pytest.approx(c, rel=1e-12), "the centre does not depend on the fluctuation"
    ratio = (hi5 - lo5) / (hi - lo)
    assert 4.5 < ratio < 5.5, f"band width x{ratio:.2f} for 5x the fluctuation (nu ~ eps, width ~ nu)"
    nu = tension_fluctuation_ratio(base.with_(rpm=c), "tight")
    assert 0.02 < nu < 0.04, f"tension fluctuation nu = {nu:.3f} at the band, expected ~0.03"


@pytest.mark.parametrize("kwargs, word", [({"rpm": -100.0}, "rpm"), ({"r2": 0.0}, "r2"),
                                          ({"beta": -1e-4}, "beta"), ({"eps_idle": 1.5}, "eps_idle"),
                                          ({"rpm": 100.0}, "eps"), ({"M2": math.nan}, "M2")])
def test_invalid_parameters_are_named(kwargs, word):
    with pytest.raises(ValueError, match=word):
        DriveParameters(**kwargs)


def test_belt_floquet_growth_equals_an_independent_monodromy():
    """studies.belt.floquet_growth (the stability package's Magnus monodromy under the drive's
    periodic programme) against the monodromy of the same linear span integrated column by
    column with scipy's DOP853 (stability.linear_transient). Measured: 2.8e-8 relative in the band
    at 4632 rpm, 5e-8 on the third-order tongue at 2050 rpm; allowed 1e-6 (DOP853 at rtol 1e-10)."""
    import math

    from viscostring.core.excitation import Programme
    from viscostring.stability import linear_transient
    from viscostring.studies.belt import BeltStudyConfig, floquet_growth, span_programme

    n = 4
    for rpm in (4632.0, 2050.0):
        cfg = BeltStudyConfig().at_rpm(rpm)
        phys = cfg.span_parameters("tight")
        period = phys.tau(2.0 * math.pi / cfg.drive.excitation_frequency)
        exc = Programme(phys, span_programme(cfg, "tight"))
        columns = []
        for j in range(2 * n):
            y0 = np.eye(2 * n)[j]
            f, df = linear_transient(exc, n, y0[:n], y0[n:], [0.0, period])
            columns.append(np.concatenate([f[-1], df[-1]]))
        mu = np.linalg.eigvals(np.array(columns).T)
        reference = math.log(np.abs(mu).max()) / period / phys.time_scale
        growth = floquet_growth(cfg, rpm)
        assert growth > 1.0, f"{rpm} rpm should be inside a band (growth {growth:.3g} 1/s)"
        assert abs(growth / reference - 1) < 1e-6, f"{rpm} rpm: Magnus {growth!r} vs DOP853 {reference!r} 1/s"
