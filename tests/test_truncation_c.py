"""The compiled truncation estimate (vs_truncation.c) against the numpy one (core.truncation): the
estimate, its parts, the memory, the regime, the predicted mode count and the crossing rule agree
to 1e-13 relative over the registry's laws x strains x N in {4, 12, 16, 64}, states from real runs
and degenerate states; and the kernel's end stresses equal truncation.end_stress. Run with -s to
see the worst agreement measured."""

import math

import numpy as np
import pytest

from backends import lane, needs_kernel
from viscostring.core import kernel
from viscostring.core.excitation import Constant, Harmonic
from viscostring.core.integrate import Stepper
from viscostring.core.materials import REGISTRY
from viscostring.core.model import STRAINS, StringModel
from viscostring.core.parameters import NondimensionalParameters
from viscostring.core.truncation import (ESTIMATE_FIELDS, MEMORY_SIZE, TruncationMonitor, end_stress,
                                         estimate_to_array, truncation_estimate)

pytestmark = needs_kernel

#: The issue's bound on the relative difference of C and numpy.
AGREEMENT = 1e-13
MODES = (4, 12, 16, 64)
ND = NondimensionalParameters(k1=20.0, k2=0.5, k3=1000.0)
#: The decay-rate spread is half the difference of two slopes (of size ~p): near an exact power
#: law it is a cancellation, so it is compared relative to the slopes, 1e-13 (1 + |p|).
SPREAD = "decay_rate_spread"
WORST = {}


def agree(name, numpy_row, c_row, case):
    """Every field of two flat estimates within AGREEMENT (NaN and inf must match exactly)."""
    p = numpy_row[ESTIMATE_FIELDS.index("decay_rate")]
    for i, field in enumerate(ESTIMATE_FIELDS):
        a, b = numpy_row[i], c_row[i]
        if field == "stiffness" and math.isnan(a):        # not kept by the numpy estimate
            continue
        if math.isnan(a) or math.isinf(a):
            assert (math.isnan(a) and math.isnan(b)) or a == b, f"{case}: {field} numpy {a} C {b}"
            continue
        scale = abs(a) if field != SPREAD else 1.0 + abs(p)
        gap = abs(a - b) / scale if scale > 0.0 else abs(b)
        WORST[field] = max(WORST.get(field, 0.0), gap)
        assert gap <= AGREEMENT, f"{case}: {name} {field} numpy {a!r} C {b!r} (gap {gap:.1e})"


def run_states(law, strain, n, excitation):
    """(tau, f, df, c, dc, T, sigma) every 0.05 over tau in [0, 2] of a numpy run from f1(0) = 0.02."""
    model = StringModel(n, law, strain=strain, excitation=excitation)
    st = Stepper(model, [0.02, 0.004], [0.0, 0.01], backend="numpy", truncation=False)
    out = []
    for t in np.arange(0.0, 2.0001, 0.05):
        st.advance_to(float(t))
        c, dc, T = model.excitation.at(st.tau)
        out.append((st.tau, st.f, st.df, c, dc, T, end_stress(model, st.y, st.history)))
    return out


LAWS = {entry.name: entry for entry in REGISTRY}


@pytest.mark.parametrize("n", lane(MODES, fast=(4, 16)))
@pytest.mark.parametrize("strain", STRAINS)
@pytest.mark.parametrize("law", list(LAWS))
def test_monitor_and_single_estimates_agree_along_runs(law, strain, n):
    exc = Harmonic(b0=0.3, b1=0.05, Omega0=3.0, nu=0.1, Omega_f=5.0)
    ck = kernel.TruncationKernel(n)
    mon, memory = TruncationMonitor(n), np.zeros(MEMORY_SIZE)
    for k, (tau, f, df, c, dc, T, sigma) in enumerate(run_states(LAWS[law].build(ND, "linear"), strain, n, exc)):
        case = f"{law}/{strain}/N={n} at tau={tau:.2f}"
        agree("single", estimate_to_array(truncation_estimate(f, df, c, dc, T, sigma)),
              ck.estimate_state(f, df, c, dc, T, sigma), case)
        est = mon.update(tau, f, df, c, dc, T, sigma)
        row = ck.update(memory, tau, f, df, c, dc, T, sigma)
        agree("monitor", estimate_to_array(est), row, case)
        gap = np.abs(memory - mon.memory()) / np.maximum(np.abs(mon.memory()), np.finfo(float).tiny)
        assert np.all(gap <= AGREEMENT), f"{case}: memory numpy {mon.memory()} C {memory}"
        assert est.regime == ("converging", "not converging", "undetermined")[int(row[-3])]
        for tol in (1e-2, 1e-3, 1e-4):
            for amp in (est.amplitude, est.peak_amplitude):
                want = est.modes_needed(tol, amp) if amp > 0.0 else None
                got = ck.modes_needed(row, tol, amp) if amp > 0.0 else None
                assert want == got, f"{case}: modes_needed({tol:g}) numpy {want} C {got}"
        assert mon.crossing(est, 1e-3) == ck.crossing(memory, row, 1e-3), case


def _degenerate_states(n):
    rng = np.random.default_rng(n)
    m = np.arange(1, n + 1)
    noise = 1e-17 * rng.standard_normal(n)
    one_mode = noise.copy()
    one_mode[min(2, n - 1)] = 0.01
    flat = np.zeros(n)
    rate = np.zeros(n)
    rate[0] = 0.1
    steep = 0.01 * m ** -1.0 * np.where(m % 2 == 1, 1.0, -0.5)
    return {
        "zero state": (np.zeros(n), np.zeros(n), 0.3, 0.0, 1.0, (0.0, 0.0)),
        "exact mode at rest": (one_mode, noise, 0.0, 0.0, 1.0, (0.0, 0.0)),
        "flat moving string": (flat, rate, 0.2, 0.0, 1.0, (0.0, 0.0)),
        "supercritical": (0.01 * m ** -3.0, 0.02 * m ** -2.0, 1.1, 0.0, 1.0, (0.0, 0.0)),
        "slack support": (0.01 * m ** -3.0, 0.02 * m ** -2.0, 0.2, 0.0, 0.03, (0.0, -0.5)),
        "steepened": (steep, 3.0 * steep, 0.2, 0.0, 1.0, (0.01, 0.02)),
        "tiny amplitude": (1e-100 * m ** -3.0, 1e-100 * m ** -2.0, 0.2, 0.1, 1.2, (0.0, 0.0)),
        "random": (rng.standard_normal(n) * m ** -3.0, rng.standard_normal(n) * m ** -2.0, 0.5, -0.2, 0.9,
                   (0.02, 0.01)),
    }


@pytest.mark.parametrize("n", MODES)
def test_degenerate_states_agree(n):
    ck = kernel.TruncationKernel(n)
    for name, (f, df, c, dc, T, sigma) in _degenerate_states(n).items():
        est = truncation_estimate(f, df, c, dc, T, sigma)
        row = ck.estimate_state(f, df, c, dc, T, sigma)
        agree("single", estimate_to_array(est), row, f"{name}, N = {n}")
        mon, memory = TruncationMonitor(n), np.zeros(MEMORY_SIZE)
        for tau in (0.0, 0.05, 0.2):
            agree("monitor", estimate_to_array(mon.update(tau, f, df, c, dc, T, sigma)),
                  ck.update(memory, tau, f, df, c, dc, T, sigma), f"{name}, N = {n}, tau = {tau}")
        assert np.array_equal(mon.memory() == 0.0, memory == 0.0), (name, mon.memory(), memory)
    # the known answers of the degenerate cases, from C
    zero = ck.estimate_state(np.zeros(n), np.zeros(n), 0.3)
    assert zero[ESTIMATE_FIELDS.index("error")] == 0.0
    sup = _degenerate_states(n)["supercritical"]
    row = ck.estimate_state(*sup[:5], sup[5])
    assert row[0] == math.inf and row[ESTIMATE_FIELDS.index("regime")] == 1.0
    assert ck.modes_needed(row, 1e-3, 1.0) is None


def test_bad_arguments_are_refused_by_the_c_estimate():
    ck = kernel.TruncationKernel(16)
    f = np.full(16, 0.01)
    for call in (lambda: ck.estimate_state(np.full(16, np.nan), f),
                 lambda: ck.estimate_state(f, f, tension=0.0),
                 lambda: ck.modes_needed(ck.estimate_state(f, f, 0.2), 0.0, 1.0),
                 lambda: ck.modes_needed(ck.estimate_state(f, f, 0.2), 1e-3, -1.0)):
        with pytest.raises(ValueError, match="VS_ERR_ARGUMENT"):
            call()
    memory = np.zeros(MEMORY_SIZE)
    ck.update(memory, 1.0, f, f, 0.2)
    with pytest.raises(ValueError, match="VS_ERR_TIME"):
        ck.update(memory, 0.5, f, f, 0.2)
    with pytest.raises(ValueError, match="n_modes"):
        kernel.TruncationKernel(257)


@pytest.mark.parametrize("strain", STRAINS)
@pytest.mark.parametrize("law", list(LAWS))
def test_kernel_end_stress_equals_the_numpy_one(law, strain):
    model = StringModel(12, LAWS[law].build(ND, "linear"), strain=strain, excitation=Constant(0.2))
    st = Stepper(model, [0.02, 0.005], backend="c")
    for t in (0.13, 0.71):
        st.advance_to(t)
        want = end_stress(model, st.y, st.history)
        got = st._kernel.end_stress(st)
        scale = ND.k1 ** 2 * float(np.max(model.strain(st.f)[0]))   # stress ~ a difference of k1^2 e terms
        assert np.allclose(got, want, rtol=0.0, atol=AGREEMENT * scale), (law, strain, got, want)


def test_report_the_worst_agreement():
    """Printed summary of the measured C/numpy gaps (the runs above fill WORST)."""
    if not WORST:
        pytest.skip("run with the agreement tests")
    print("worst relative C/numpy gap per field: "
          + ", ".join(f"{k} {v:.1e}" for k, v in sorted(WORST.items(), key=lambda kv: -kv[1])))
    assert max(WORST.values()) <= AGREEMENT
