"""Time stepper: landing on requested times, adaptive error control, state copies, failure modes."""

import math
import subprocess
import sys

import numpy as np
import pytest
from backends import needs_kernel

from viscostring.core.excitation import Constant, Function, Harmonic, Held, harmonic_speed, harmonic_tension
from viscostring.core.integrate import NonFiniteStateError, Stepper, StepperState, default_max_step, simulate
from viscostring.core.materials import (MATERIALS, Elastic, HereditaryKernel, make_material,
                                   three_parameter_relaxation)
from viscostring.core.model import StringModel
from viscostring.core.parameters import NondimensionalParameters

FIG4 = NondimensionalParameters(k1=20.0, k2=0.5, k3=1000.0)


def fig4_model(kind="three-parameter", n=4, **kw):
    return StringModel(n, make_material(kind, FIG4, **kw), excitation=Constant(0.2))


def test_steps_land_exactly_on_arbitrary_times(backend):
    st = Stepper(fig4_model(), [0.01], max_step=0.003, backend=backend)
    for t in (0.0123, 0.05, 0.0500001, 0.31, 1.0):
        st.advance_to(t)
        assert st.tau == t, f"landed at {st.tau!r}, asked {t!r}"


def test_many_small_calls_equal_one_call_at_the_same_step_grid(backend):
    """Communication points that fall on the internal grid reproduce the one-call run to round-off
    (elastic law: no initial-layer grading, so both runs use the same uniform grid)."""
    a = Stepper(fig4_model("elastic"), [0.01], max_step=0.01, backend=backend)
    a.advance_to(1.0)
    b = Stepper(fig4_model("elastic"), [0.01], max_step=0.01, backend=backend)
    for k in range(1, 101):
        b.advance_to(k * 0.01)
    assert np.abs(a.f - b.f).max() < 1e-15, np.abs(a.f - b.f).max()


@pytest.mark.slow
@pytest.mark.parametrize("kind", MATERIALS)
def test_adaptive_error_follows_the_tolerance(kind):
    """Step doubling with RK4: the global error must fall with rtol and stay within a small multiple
    of it (measured below 3 rtol * max|f|)."""
    model = StringModel(4, make_material(kind, NondimensionalParameters(20.0, 0.5, 10.0)), excitation=Constant(0.2))
    tau = np.linspace(0, 2, 11)
    ref = simulate(model, [0.01], None, tau, max_step=2e-4, method="rk4", warn=False).f
    errors = []
    for rtol in (1e-5, 1e-7):
        res = simulate(model, [0.01], None, tau, method="adaptive", rtol=rtol, atol=1e-3 * rtol * 0.01,
                       max_step=0.05, warn=False)
        err = np.abs(res.f - ref).max() / 0.01
        errors.append(err)
        assert err < 5 * rtol, f"{kind}: adaptive error {err:.2e} at rtol={rtol:g}"
    assert errors[1] < errors[0] / 10, f"{kind}: error did not fall with rtol: {errors}"


def test_adaptive_takes_fewer_steps_than_a_fixed_step_of_equal_accuracy():
    model = fig4_model("elastic", n=4)
    res = simulate(model, [0.01], None, [1.0], method="adaptive", rtol=1e-6, atol=1e-12, max_step=0.1, warn=False)
    assert res.n_steps < 1.0 / default_max_step(model), res.n_steps


@pytest.mark.parametrize("kind, backend", [(k, "numpy") for k in MATERIALS + ("kernel",)]
                         + [pytest.param(k, "c", marks=needs_kernel) for k in MATERIALS])
def test_restored_state_replays_identically(kind, backend):
    if kind == "kernel":
        model = StringModel(3, HereditaryKernel(20.0, three_parameter_relaxation(0.5, 10.0)), excitation=Held())
    else:
        model = StringModel(3, make_material(kind, FIG4), excitation=Held())
    st = Stepper(model, [0.01, 0.002], backend=backend)
    model.excitation.set(0.2, 0.1, 1.05, 0.0)
    st.advance_to(0.1)
    saved = st.get_state()
    blob = saved.to_bytes()
    runs = []
    for restore in (saved, saved, StepperState.from_bytes(blob)):
        st.set_state(restore)
        model.excitation.set(0.25, -0.3, 0.95, st.tau)
        st.advance_to(0.23)
        runs.append(np.concatenate([st.y, [st.mean_stress()]]))
    assert np.array_equal(runs[0], runs[1]), "second replay of the same state differs"
    assert np.array_equal(runs[0], runs[2]), "state decoded from bytes differs"


def test_state_bytes_restore_in_another_process(tmp_path):
    model = fig4_model()
    st = Stepper(model, [0.01], max_step=0.005)
    st.advance_to(0.2)
    (tmp_path / "state.bin").write_bytes(st.get_state().to_bytes())
    st.advance_to(0.4)
    code = """
import numpy as np, sys
from viscostring.core.excitation import Constant
from viscostring.core.integrate import Stepper, StepperState
from viscostring.core.materials import make_material
from viscostring.core.model import StringModel
from viscostring.core.parameters import NondimensionalParameters
m = StringModel(4, make_material("three-parameter", NondimensionalParameters(20.0, 0.5, 1000.0)), excitation=Constant(0.2))
st = Stepper(m, [0.0], max_step=0.005)
st.set_state(StepperState.from_bytes(open(sys.argv[1], "rb").read()))
st.advance_to(0.4)
np.save(sys.argv[2], st.f)
"""
    subprocess.run([sys.executable, "-c", code, str(tmp_path / "state.bin"), str(tmp_path / "f.npy")],
                   capture_output=True, text=True, check=True)
    there = np.load(tmp_path / "f.npy")
    assert there.tobytes() == st.f.tobytes(), f"restored in another process: {there} vs {st.f}"


def test_state_of_another_model_is_rejected():
    a = Stepper(fig4_model(n=4), [0.01])
    b = Stepper(fig4_model(n=5), [0.01])
    with pytest.raises(ValueError, match="state does not belong to this model"):
        b.set_state(a.get_state())


def test_get_state_is_a_deep_copy(backend):
    st = Stepper(fig4_model(), [0.01], max_step=0.005, backend=backend)
    st.advance_to(0.05)
    state = st.get_state()
    y, hist = state.y.copy(), state.history.copy()
    st.advance_to(0.5)
    assert np.array_equal(state.y, y) and np.array_equal(state.history, hist)


def test_non_finite_state_is_reported_not_returned(backend):
    """The differential law at k3 d = 100 is far outside RK4's stability region: it blows up."""
    model = StringModel(2, make_material("three-parameter-differential", NondimensionalParameters(20.0, 0.5, 1e5)))
    st = Stepper(model, [0.01], max_step=1e-3, method="rk4", backend=backend)
    with pytest.raises(NonFiniteStateError, match="non-finite at tau="):
        st.advance_to(5.0)
    assert np.all(np.isfinite(st.y)) and st.tau < 5.0, "the last finite state must be kept"


def test_supercritical_linear_string_diverges_to_a_reported_error(backend):
    model = StringModel(2, Elastic(0.0), excitation=Constant(1.5))
    with pytest.raises(NonFiniteStateError):
        simulate(model, [1e-3], None, [400.0], max_step=0.01, backend=backend)


def test_bad_stepper_arguments_are_named():
    model = fig4_model()
    with pytest.raises(ValueError, match="method must be one of"):
        Stepper(model, [0.01], method="euler")
    with pytest.raises(ValueError, match="max_step must be > 0"):
        Stepper(model, [0.01], max_step=0.0)
    with pytest.raises(ValueError, match="f0 must be a 1-d array of at most n_modes=4"):
        Stepper(model, np.zeros(5))
    with pytest.raises(ValueError, match="df0 must be finite"):
        Stepper(model, [0.01], [np.nan])
    st = Stepper(model, [0.01])
    st.advance_to(0.1)
    with pytest.raises(ValueError, match="tau_target must be >= the current time"):
        st.advance_to(0.05)
    with pytest.raises(ValueError, match="tau_eval must increase"):
        simulate(model, [0.01], None, [0.2, 0.1])


def test_prony_history_does_not_grow_with_the_run(backend):
    st = Stepper(fig4_model(), [0.01], max_step=0.01, backend=backend)
    shape = st.history.shape
    st.advance_to(5.0)
    assert st.history.shape == shape and st.n_steps >= 500


def test_kernel_history_memory_is_bounded():
    model = StringModel(2, HereditaryKernel(20.0, three_parameter_relaxation(0.5, 10.0), max_bytes=200_000))
    st = Stepper(model, [0.01], max_step=0.001)
    with pytest.raises(MemoryError, match="max_bytes=200000"):
        st.advance_to(10.0)


def test_kernel_horizon_is_exact_for_a_fully_relaxed_kernel():
    """phi constant beyond tau = 1: dropping history older than the horizon changes nothing
    beyond the re-association of a floating-point sum."""
    tab = (np.array([0.0, 0.5, 1.0, 50.0]), np.array([1.0, 0.6, 0.5, 0.5]))
    tau = np.linspace(0, 3, 7)
    full = simulate(StringModel(2, HereditaryKernel(20.0, tab)), [0.02], None, tau, max_step=0.01).f
    cut = simulate(StringModel(2, HereditaryKernel(20.0, tab, horizon=1.5)), [0.02], None, tau, max_step=0.01).f
    assert np.abs(full - cut).max() < 1e-13, np.abs(full - cut).max()


def test_harmonic_excitation_derivative_is_exact_and_tension_uses_cosine():
    exc = Harmonic(b0=0.5, b1=0.3, Omega0=2.7, nu=0.1, Omega_f=1.3)
    for tau in (0.0, 0.37, 2.2):
        h = 1e-6
        c_plus, _, _ = exc.at(tau + h)
        c_minus, _, _ = exc.at(tau - h)
        _, dc, T = exc.at(tau)
        assert dc == pytest.approx((c_plus - c_minus) / (2 * h), rel=1e-8)
        assert T == pytest.approx(1 + 0.1 * math.cos(1.3 * tau), rel=1e-15)
    assert harmonic_speed(0.5, 0.1, 2.0).period() == pytest.approx(math.pi)
    assert harmonic_tension(0.01, 4.0, c=0.3).at(0.0) == (0.3, 0.0, 1.01)


def test_held_inputs_follow_model_section_8():
    held = Held()
    held.set(0.2, 0.5, 1.1, tau_k=3.0)
    assert held.at(3.5) == pytest.approx((0.45, 0.5, 1.1))


def test_held_input_run_matches_the_continuous_excitation_for_linear_speed_ramp(backend):
    """A speed ramp c = 0.1 + 0.05 tau is represented exactly by the hold of section 8 (the
    Function excitation is numpy-only; the held run uses the backend under test)."""
    mat = make_material("three-parameter", FIG4)
    tau = np.linspace(0, 1, 11)
    cont = simulate(StringModel(4, mat, excitation=Function(lambda t: 0.1 + 0.05 * t, lambda t: 0.05)),
                    [0.01], None, tau, max_step=0.005, warn=False).f
    held = Held()
    st = Stepper(StringModel(4, make_material("three-parameter", FIG4), excitation=held), [0.01], max_step=0.005,
                 backend=backend)
    out = [st.f]
    for t in tau[1:]:
        held.set(0.1 + 0.05 * st.tau, 0.05, 1.0, st.tau)
        st.advance_to(t)
        out.append(st.f)
    assert np.abs(np.array(out) - cont).max() < 1e-15


def test_etdrk4_weights_are_accurate_to_round_off():
    """Q, f1, f2, f3 against their Taylor series in exact rational arithmetic (200 terms, exact
    for these z), on both sides of the series/closed-form switch and near z = -1, where the
    former contour mean lost 5e-14: absolute error <= 1 eps (measured 0.375 eps on a grid of
    z in [-6, 0]; the weights are O(1) near 0)."""
    from fractions import Fraction
    from viscostring.core.integrate import etd_weights

    def exact(z):
        z = Fraction(z)
        terms = range(200)
        return [float(sum(Fraction(1, math.factorial(j + 1)) * (z / 2) ** j for j in terms) / 2),
                float(sum(Fraction((j + 1) ** 2, math.factorial(j + 3)) * z ** j for j in terms)),
                float(sum(Fraction(j + 1, math.factorial(j + 3)) * z ** j for j in terms)),
                float(sum(Fraction(1 - j, math.factorial(j + 3)) * z ** j for j in terms))]
    zs = np.array([0.0, -1e-9, -0.3, -0.97, -1.0, -1.02, -1.05, -1.9, -2.0, -2.0000001, -2.5, -5.0, -20.0])
    got = np.array(etd_weights(zs)).T
    errors = np.abs(got - np.array([exact(z) for z in zs]))
    assert errors.max() <= np.finfo(float).eps, f"worst {errors.max():.1e} at z = {zs[errors.max(axis=1).argmax()]}"
    assert tuple(got[0]) == (0.5, 1 / 6, 1 / 6, 1 / 6), "z = 0 must give classical RK4"
