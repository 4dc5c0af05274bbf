"""core.span.Span: one span from SI inputs, the same object the FMU, the test driver, the case
runner and the monolithic belt model step."""

from __future__ import annotations

import math

import numpy as np
import pytest

from viscostring import Span
from viscostring.core.excitation import Held
from viscostring.core.integrate import ETD_STIFF_FACTOR, NonFiniteStateError, Stepper, default_max_step
from viscostring.core.materials import make_material
from viscostring.core.model import StringModel
from viscostring.core.parameters import fig4_physical
from viscostring.core.span import PARAMETERS
from viscostring.fmi.string_table import STRING_FMU

PHYS = fig4_physical()
H = 1e-4


def test_held_inputs_follow_model_section_8_bit_for_bit():
    """Span.step is the core Stepper with Held inputs: T held, v = v_k + a_k (t - t_k)."""
    span = Span(PHYS, 4, f0=[0.01, 0.0, 0.002], df0=[0.0, 0.05], max_step=2.5e-5)
    held = Held()
    model = StringModel(4, make_material("three-parameter", PHYS.to_nondimensional()), excitation=held)
    st = Stepper(model, [0.01, 0.0, 0.002], [0.0, 0.05], max_step=PHYS.tau(2.5e-5))
    rng = np.random.default_rng(11)
    t = 0.0
    for h in rng.choice([3.7e-5, 1e-4, 2.5e-4], size=30):
        v, a, T = rng.uniform(-30, 30), rng.uniform(-2e3, 2e3), rng.uniform(60, 140)
        span.step(t, float(h), v, a, T)
        held.set(PHYS.speed_to_c(v), PHYS.acceleration_to_dc(a), PHYS.tension_ratio(T), st.tau)
        st.advance_to(PHYS.tau(t + h))
        t += h
        assert span.f.tobytes() == st.f.tobytes(), f"Span differs from Stepper + Held at t = {t}"
    assert span.time == t
    assert span.dynamic_tension == PHYS.T0 * st.mean_stress()


def test_programme_equals_held_inputs_for_a_constant_programme():
    kw = dict(f0=[0.01], max_step=5e-5, backend="numpy")   # a programme (Python callable) runs on numpy only
    held, prog = Span(PHYS, 4, **kw), Span(PHYS, 4, programme=lambda t: (20.0, 0.0, 100.0), **kw)
    for k in range(20):
        held.step(k * H, H, 20.0, 0.0, 100.0)
        prog.advance_to(k * H + H)                   # the same grid of communication points
        assert prog.f.tobytes() == held.f.tobytes(), f"programme and held inputs differ at step {k}"


def test_state_round_trips_through_bytes():
    span = Span(PHYS, 8, material=2, strain="averaged", f0=0.01)
    span.step(0.0, 3 * H, 10.0, 50.0, 110.0)
    blob = span.get_state()
    span.step(span.time, H, 12.0, 0.0, 90.0)
    first = span.f.tobytes()
    other = Span(PHYS, 8, material="three-parameter-differential", strain=1, f0=0.01)
    other.set_state(blob)
    assert other.time == pytest.approx(3 * H, abs=0.0)
    other.step(other.time, H, 12.0, 0.0, 90.0)
    assert other.f.tobytes() == first, "restored state does not continue bit for bit"
    with pytest.raises(ValueError, match="not a span state"):
        other.set_state(b"junk")


def test_fmu_parameter_names_are_span_parameters():
    """The FMU's slave passes its parameter values as they are: the names must agree."""
    table = {v.name for v in STRING_FMU.variables if v.causality == "parameter"}
    assert table == set(PARAMETERS), f"FMU parameters {sorted(table)} vs Span {sorted(PARAMETERS)}"
    values = {v.name: (v.start(1) if callable(v.start) else v.start) for v in STRING_FMU.variables
              if v.causality == "parameter"}
    span = Span.from_parameters(values, 4)
    assert span.material.code == 1 and span.strain.name == "local" and span.f[0] == 0.01
    with pytest.raises(ValueError, match="unknown span parameter"):
        Span.from_parameters({**values, "Lx": 1.0}, 4)


def test_automatic_step_critical_speed_and_bad_inputs():
    span = Span(PHYS, 4)
    assert span.max_step == pytest.approx(span.automatic_step, rel=1e-12)
    assert not span.max_step_exceeds_automatic
    assert Span(PHYS, 4, max_step=10 * span.automatic_step).max_step_exceeds_automatic
    assert span.critical_speed() == pytest.approx(PHYS.wave_speed, rel=1e-15)
    assert span.critical_speed(400.0) == pytest.approx(2 * PHYS.wave_speed, rel=1e-15)
    for args, name in (((0.0, H, math.nan, 0.0, 100.0), "speed"), ((0.0, H, 0.0, 0.0, 0.0), "tension"),
                       ((0.0, 0.0, 0.0, 0.0, 100.0), "h"), ((0.0, H, 0.0, math.inf, 100.0), "acceleration")):
        with pytest.raises(ValueError, match=name):
            span.step(*args)
    with pytest.raises(RuntimeError, match="advance_to"):
        Span(PHYS, 4, programme=lambda t: (0.0, 0.0, 100.0)).step(0.0, H, 0.0, 0.0, 100.0)
    with pytest.raises(RuntimeError, match="step"):
        span.advance_to(H)


def test_a_diverging_state_is_reported_and_the_last_finite_state_kept():
    span = Span(PHYS, 4, f0=[0.01], max_step=1e-4)
    before = None
    with pytest.raises(NonFiniteStateError):
        for k in range(2000):                      # far supercritical: the linear string diverges
            before = span.f
            span.step(k * H, H, 20.0 * PHYS.wave_speed, 0.0, 100.0)
    assert np.all(np.isfinite(span.f)) and before is not None


def test_differential_law_steps_with_etdrk4_at_its_own_automatic_step(backend):
    """Material 2 (the FMU's differential law) uses the method its documentation states, ETDRK4,
    with the step chosen for it: lam_max d = ETD_STIFF_FACTOR (k3 = 1000: d = 1e-3, 10 steps per
    1e-4 s once the graded initial layer is over), and equals a Stepper told so explicitly."""
    span = Span(PHYS, 4, material=2, f0=[0.01], backend=backend)
    st = span.stepper
    assert st.method == "etdrk4" and st.backend == backend
    assert st.max_step == default_max_step(span.model, "etdrk4") == pytest.approx(ETD_STIFF_FACTOR / 1000.0,
                                                                                  rel=1e-12)
    assert span.automatic_step == pytest.approx(PHYS.t(st.max_step), rel=1e-15)
    held = Held()
    model = StringModel(4, make_material("three-parameter-differential", PHYS.to_nondimensional()),
                        excitation=held)
    ref = Stepper(model, [0.01], method="etdrk4", max_step=ETD_STIFF_FACTOR / 1000.0, backend=backend)
    for k in range(40):
        span.step(k * H, H, 15.0, 0.0, 100.0)
        held.set(PHYS.speed_to_c(15.0), 0.0, 1.0, ref.tau)
        ref.advance_to(PHYS.tau(k * H + H))          # the time Span.step lands on: t + h
        assert span.f.tobytes() == ref.f.tobytes(), f"step {k}"
    steps = st.n_steps
    span.step(40 * H, H, 15.0, 0.0, 100.0)
    assert st.n_steps - steps == math.ceil(PHYS.tau(H) / st.max_step) == 10


def test_outputs_together_equal_the_properties(backend):
    """Span.outputs() (the FMU's per-step read) against each property, after steps and after a
    restored state (the kernel's recorded diagnostics must not outlive the state they belong to)."""
    span = Span(PHYS, 8, f0=[0.01, 0.0, 0.003], backend=backend)

    def one_by_one():
        return span.f.tolist(), span.w_mid, span.dynamic_tension, span.truncation_error

    for k in range(5):
        span.step(k * H, H, 25.0, 1e3, 95.0)
        assert span.outputs() == one_by_one(), f"step {k}"
    early = span.get_state()
    expected = span.outputs()
    for k in range(5, 9):
        span.step(k * H, H, 25.0, 1e3, 95.0)
    span.set_state(early)
    assert span.outputs() == expected == one_by_one(), "outputs after set_state belong to the old state"
    assert expected[1] == pytest.approx(PHYS.L * math.fsum(
        f * math.sin(n * math.pi / 2) for n, f in enumerate(expected[0], start=1)), rel=1e-15, abs=1e-30)


def test_inputs_of_other_number_types_take_the_checked_path_to_the_same_bits():
    a, b = Span(PHYS, 4, f0=[0.01]), Span(PHYS, 4, f0=[0.01])
    for k in range(6):
        a.step(k * H, H, 20.0, 100.0, 100.0)
        b.step(np.float64(k * H), np.float64(H), 20, np.float32(100.0), 100)
    assert a.outputs() == b.outputs()
