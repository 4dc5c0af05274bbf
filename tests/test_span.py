"""core.span.Span: one span from SI inputs, the same object the FMU, the test driver, the case
runner and the monolithic belt model step."""

from __future__ import annotations

import math

import numpy as np
import pytest

from viscostring import Span
from viscostring.core.excitation import Held
from viscostring.core.integrate import NonFiniteStateError, Stepper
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
