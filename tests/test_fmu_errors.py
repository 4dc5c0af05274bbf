"""Bad input never crashes the host and never yields numbers that look valid.

Each case checks the status fmpy's FMU2Slave sees (it raises FMICallException above Warning) and
the log message: it must name the variable, its value and the allowed range. pythonfmu 0.7 can
only return Discard from doStep without tearing the instance down, so failing steps are Discard;
the message's own status tells a rejected step (Discard) from a persistent failure (Error).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from fmu_support import DISCARD, ERROR, FATAL, Session
from viscostring.core.parameters import fig4_physical

H = 1e-4
CRITICAL = fig4_physical().wave_speed   # sqrt(T/(rho A)) at the default tension 100 N


def expect_discard(s: Session, h=H, t=None) -> None:
    with pytest.raises(FMICallException) as exc:
        s.step(h, t=t)
    assert exc.value.status == DISCARD, f"expected Discard, got status {exc.value.status}"


def no_fatal(s: Session) -> None:
    assert not s.texts(FATAL), s.texts(FATAL)


@pytest.mark.parametrize("name, value, unit, allowed", [
    ("speed", math.nan, "m/s", "finite, (-inf, inf)"),
    ("speed", math.inf, "m/s", "finite, (-inf, inf)"),
    ("acceleration", -math.inf, "m/s2", "finite, (-inf, inf)"),
    ("tension", 0.0, "N", "(0, inf)"),
    ("tension", -50.0, "N", "(0, inf)"),
    ("tension", math.nan, "N", "(0, inf)"),
])
def test_bad_input_discards_the_step_and_names_it(string_fmu, name, value, unit, allowed):
    s = Session(string_fmu)
    try:
        s.step(H)
        before = s.outputs()
        s.set(**{name: value})
        expect_discard(s)
        msgs = s.texts(DISCARD)
        assert msgs and f"{name} = {value!r} {unit}" in msgs[-1] and allowed in msgs[-1], msgs
        np.testing.assert_array_equal(s.outputs(), before, err_msg="a rejected step changed the state")
        s.set(speed=0.0, acceleration=0.0, tension=100.0)   # the master corrects the input
        s.step(H)
        no_fatal(s)
    finally:
        s.close()


@pytest.mark.parametrize("h", [0.0, -1e-4, math.nan, math.inf])
def test_bad_step_size_is_discarded(string_fmu, h):
    s = Session(string_fmu)
    try:
        expect_discard(s, h=h)
        msg = s.texts(DISCARD)[-1]
        assert f"communicationStepSize = {h!r} s" in msg and "(0, inf)" in msg, msg
        s.step(H)
        no_fatal(s)
    finally:
        s.close()


def test_step_not_starting_at_the_current_time_is_discarded(string_fmu):
    s = Session(string_fmu)
    try:
        s.step(H)
        expect_discard(s, t=5 * H)
        msg = s.texts(DISCARD)[-1]
        assert f"currentCommunicationPoint = {5 * H!r} s" in msg and f"current time {H!r} s" in msg, msg
        expect_discard(s, t=0.0)   # a step into the past as well
        s.step(H)                  # from the right time
        no_fatal(s)
    finally:
        s.close()


@pytest.mark.parametrize("name, value, allowed", [
    ("L", -1.0, "(0, inf)"), ("rho", 0.0, "(0, inf)"), ("A", math.nan, "(0, inf)"),
    ("E1", 0.0, "(0, inf)"), ("E2", -1.0, "[0, inf)"), ("eta2", math.inf, "(0, inf)"),
    ("T0", -100.0, "(0, inf)"), ("max_step", -1e-5, "[0, inf)"),
    ("material", 3, "2 (three-parameter differential law)"), ("strain", -1, "1 (span-averaged)"),
    ("frame", 2, "0 (spatial frame), 1 (material frame)"), ("frame", -1, "1 (material frame)"),
    ("inflow_strain", math.nan, "finite"), ("inflow_strain", -math.inf, "finite"),
    ("f0[2]", math.nan, "finite"), ("df0[4]", math.inf, "finite"),
])
def test_bad_parameter_fails_every_step_and_outputs_are_nan(string_fmu, name, value, allowed):
    s = Session(string_fmu, parameters={name: value})
    try:
        errors = s.texts(ERROR)
        assert errors and f"{name} = {value!r}" in errors[0] and allowed in errors[0], errors
        assert np.all(np.isnan(s.outputs())), "outputs of an invalid instance must be NaN"
        for _ in range(2):   # every following step fails
            expect_discard(s)
            assert f"{name} = {value!r}" in s.texts(ERROR)[-1]
        no_fatal(s)
    finally:
        s.close()


def test_parameter_corrected_before_initialization_ends_is_accepted(string_fmu):
    s = Session(string_fmu, initialize=False)
    try:
        s.fmu.setupExperiment(startTime=0.0)
        s.fmu.enterInitializationMode()
        s.set(L=-1.0)
        assert np.all(np.isnan(s.outputs()))            # initial unknowns: invalid
        s.set(L=1.0)
        assert s.outputs()[0] == 0.01                   # initial unknowns: f[1] = f0[1]
        s.fmu.exitInitializationMode()
        s.step(H)
    finally:
        s.close()


def test_non_finite_state_is_an_error_until_an_earlier_state_is_restored(string_fmu):
    s = Session(string_fmu, parameters={"material": 0, "f0[1]": 2.0, "max_step": 1e-3})
    try:
        assert any("larger than the automatic step" in m for m in s.texts(1)), s.messages
        good = s.fmu.getFMUstate()
        with pytest.raises(FMICallException) as exc:
            for _ in range(50):
                s.step(1e-3)
        assert exc.value.status == DISCARD
        msg = s.texts(ERROR)[-1]
        assert "non-finite" in msg, msg
        assert np.all(np.isnan(s.outputs())), "a diverged state must not show numbers"
        t_failed = s.time
        expect_discard(s, h=1e-3, t=t_failed)
        s.fmu.setFMUstate(good)
        s.time = 0.0
        s.step(1e-5)                                    # the restored state is usable
        assert np.all(np.isfinite(s.outputs()))
        no_fatal(s)
    finally:
        s.close()


def test_supercritical_speed_is_simulated_with_one_warning(string_fmu):
    s = Session(string_fmu)
    try:
        s.set(speed=1.05 * CRITICAL)
        for _ in range(3):
            s.step(H)                                   # status OK: simulated
        warnings = [m for m in s.texts(1) if "supercritical" in m]
        assert len(warnings) == 1, warnings
        assert f"speed = {1.05 * CRITICAL!r} m/s" in warnings[0]
        assert f"{CRITICAL:.6g} m/s" in warnings[0] and "tension = 100.0 N" in warnings[0]
        assert np.all(np.isfinite(s.outputs()))
        s.set(speed=0.0)
        s.step(H)
        s.set(speed=2.0, tension=1e-3)                  # 2 m/s against sqrt(1e-3 / rho A) = 0.31 m/s
        s.step(H)
        warnings = [m for m in s.texts(1) if "supercritical" in m]
        assert len(warnings) == 2, "leaving and re-entering the supercritical range warns again"
    finally:
        s.close()


def test_calls_against_the_rules_are_refused_without_fatal(string_fmu):
    s = Session(string_fmu, initialize=False)
    try:
        s.fmu.setupExperiment(startTime=0.0)
        expect_discard(s)                                 # before initialization
        assert "instantiated phase" in s.texts(ERROR)[-1], s.messages
        s.fmu.enterInitializationMode()
        s.fmu.exitInitializationMode()
        s.set(L=2.0)                                      # fixed parameter after initialization
        assert "L is a fixed parameter" in s.texts(ERROR)[-1] and s.get("L") == [1.0]
        s.fmu.setReal([s.vr["w_mid"]], [3.0])             # an output
        assert "w_mid has causality output" in s.texts(ERROR)[-1]
        assert s.fmu.getInteger([s.vr["L"]]) == [0]       # wrong type
        assert f"valueReference {s.vr['L']} is not of type Integer in ViscoelasticString" in s.texts(ERROR)[-1]
        assert " in of " not in s.texts(ERROR)[-1], s.texts(ERROR)[-1]
        assert math.isnan(s.fmu.getReal([10_000])[0])    # unknown reference: NaN, no crash
        assert "valueReference 10000" in s.texts(ERROR)[-1]
        s.step(H)                                         # still healthy
        no_fatal(s)
    finally:
        s.close()


def test_non_converged_modal_series_warns_even_if_the_estimate_is_not_read(string_fmu):
    """f1(0) = 0.05 with the local strain at c = 0.2 (docs/truncation.md): 4 modes are far from the
    tolerance; the warning comes without truncation_error ever being read, by fmi2Terminate."""
    s = Session(string_fmu, parameters={"f0[1]": 0.05})
    try:
        s.set(speed=0.2 * CRITICAL)
        for _ in range(120):
            s.step(H)
    finally:
        s.close()
    warnings = [m for m in s.texts(1) if "modal series not converged to the tolerance 0.001" in m]
    assert len(warnings) >= 1 and all("is predicted to meet it" in m for m in warnings), s.messages
