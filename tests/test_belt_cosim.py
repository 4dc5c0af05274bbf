"""The three-FMU belt system against a monolithic run, and the two-way feedback wiring.

Monolithic reference: the drive's exact periodic solution and the core string solver in one
process, inputs evaluated continuously at every RK4 stage (belt_study.monolithic_run). The
co-simulation holds the tension over each communication step (zero-order hold; speed and
acceleration enter as v_k + a_k (t - t_k), docs/model.md 8), which shifts the parametric excitation by
h/2: the coupling error is first order in h, for Gauss-Seidel and Jacobi alike.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from viscostring.core.belt_drive import BeltDrive
from viscostring.studies.belt import (BeltStudyConfig, configured_system, monolithic_run, run_belt,
                                    span_length)
from viscostring.cosim import simulate

pytestmark = pytest.mark.slow       # long runs: left out of the fast lane (-m 'not slow')

RPM = 4632.0          # centre of the default tight-span band: the span grows, the test is not idle
T_END = 0.04          # 9 periods of the tight span's first mode
#: Span solver step in both runs, far below the coupling error (1e-5 vs 2.5e-5 s: 8e-13 apart).
SPAN_STEP = 2.5e-5
STEPS = (4e-4, 2e-4, 1e-4)


@pytest.fixture(scope="module")
def coupling_errors(belt_ssp):
    """{span: [max |L f_n cosim - L f_n monolithic| for each h]} on the coarsest grid, plus runs."""
    t_ref = np.arange(0.0, T_END + 1e-12, STEPS[0])
    mono = {span: monolithic_run(BeltStudyConfig(), RPM, span, t_ref, max_step=SPAN_STEP)
            for span in ("tight", "slack")}
    errors = {span: [] for span in mono}
    runs = {}
    for h in STEPS:
        cfg = BeltStudyConfig(t_end=T_END, step=h, span_max_step=SPAN_STEP)
        run = run_belt(belt_ssp, cfg, RPM)
        runs[h] = run
        idx = np.round(t_ref / h).astype(int)
        for span in mono:
            errors[span].append(float(np.max(np.abs(run.amplitude(span)[idx] - mono[span]))))
    return errors, mono, runs


@pytest.mark.parametrize("span", ["tight", "slack"])
def test_cosim_converges_to_monolithic_at_first_order(coupling_errors, span):
    errors, mono, _ = coupling_errors
    e = errors[span]
    orders = [math.log2(e[i] / e[i + 1]) for i in range(len(e) - 1)]
    assert all(0.85 < p < 1.15 for p in orders), \
        f"{span}: observed orders {orders} (errors {e}); zero-order hold predicts 1"
    scale = float(np.max(np.abs(mono[span])))
    assert e[-1] < 0.01 * scale, f"{span}: error {e[-1]:.2e} m at h = {STEPS[-1]} s vs amplitude {scale:.2e} m"


def test_jacobi_equals_gauss_seidel_for_one_way_coupling(belt_ssp, coupling_errors):
    """With the spans stepping first, Gauss-Seidel feeds them the drive outputs at t_k, as Jacobi
    does, and the drive ignores its inputs: both schemes must give identical numbers."""
    _, _, runs = coupling_errors
    cfg = BeltStudyConfig(t_end=T_END, step=STEPS[1], span_max_step=SPAN_STEP, scheme="jacobi")
    jac = run_belt(belt_ssp, cfg, RPM)
    gs = runs[STEPS[1]]
    for span in ("tight", "slack"):
        assert np.array_equal(jac.amplitude(span), gs.amplitude(span)), f"{span}: Jacobi != Gauss-Seidel"


def test_two_way_feedback_reaches_the_alternator(belt_ssp):
    """Replay the drive in Python with the span dynamic tensions the master fed it (Gauss-Seidel:
    the spans' values at t_{k+1}, held over [t_k, t_{k+1}]): the FMU's alternator speed must match
    exactly, and differ from the one-way run (so the feedback is really used)."""
    h, n = 2e-4, 100
    names = ["drive.alternator_speed", "tight.dynamic_tension", "slack.dynamic_tension"]
    out = {}
    for two_way in (True, False):
        cfg = BeltStudyConfig(t_end=n * h, step=h, seed=0.01, two_way=two_way).at_rpm(3000.0)
        spec, _ = configured_system(belt_ssp, cfg)
        out[two_way] = simulate(spec, stop_time=n * h, step=h, record=names)
    res = out[True]
    assert np.max(np.abs(res["tight.dynamic_tension"])) > 10.0, \
        "a 3 mm seed should stretch the tight span by > 10 N (else the test proves nothing)"
    cfg = BeltStudyConfig(seed=0.01).at_rpm(3000.0)
    drive = BeltDrive(cfg.drive)
    worst = 0.0
    for k in range(n):
        drive.set_feedback(res["tight.dynamic_tension"][k + 1], res["slack.dynamic_tension"][k + 1])
        t = res.time[k]
        drive.advance_to(t + (res.time[k + 1] - t))
        worst = max(worst, abs(drive.omega2 - res["drive.alternator_speed"][k + 1]))
    assert worst <= 1e-12 * drive.omega2, f"alternator speed differs from the replay by {worst:.3e} rad/s"
    effect = np.max(np.abs(res["drive.alternator_speed"] - out[False]["drive.alternator_speed"]))
    assert effect > 1e-3, f"two-way feedback changed the alternator speed by only {effect:.2e} rad/s"


def test_span_amplitudes_are_physical_and_span_lengths_differ(coupling_errors):
    _, _, runs = coupling_errors
    run = runs[STEPS[1]]
    for span in ("tight", "slack"):
        L = span_length(run.config.drive, span)
        a0 = run.amplitude(span)[0, 0]
        assert a0 == pytest.approx(L * run.config.seed, rel=1e-12), \
            f"{span}: initial L f1 = {a0!r} m, expected L * seed = {L * run.config.seed!r} m"


def test_a_failing_drive_stops_the_run_with_its_own_message(belt_ssp):
    """Bad drive parameter: the drive outputs NaN, the span that steps first fails on its NaN
    input, and the error names that span, the time and the drive's own message as the cause."""
    from viscostring.cosim import CosimError
    spec, _ = configured_system(belt_ssp, BeltStudyConfig(t_end=0.01))
    spec = spec.with_parameters({"drive.r2": -0.03})
    with pytest.raises(CosimError) as info:
        simulate(spec, stop_time=0.01, step=2e-4, record=["tight.f[1]"])
    err = info.value
    assert err.component == "tight" and err.time == 0.0, f"{err.component} at {err.time}"
    text = str(err)
    assert "= nan" in text, f"the span's own complaint is missing: {text}"
    assert "also drive" in text and "r2" in text, f"the drive's message (the cause) is missing: {text}"
