"""Bad input to the native ViscoelasticString: the exact status FMI prescribes and the exact
message, through fmpy's FMU2Slave with a logger (it raises FMICallException above Warning). The
checks made alike for both native models run in test_native_errors: every setter's range (and
the parameters out of range, with the pythonfmu words), the parameter combinations without a
nondimensional form, the step size and the step time.

Where the pythonfmu FMU reports the same problem, the native message is its message with the
FMI function named in front: the wording is shared, the status is what FMI prescribes (the
pythonfmu FMU can only Discard a step and cannot fail a setter)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from fmu_support import DISCARD, ERROR, Session
from native_support import OTHER_STRING_MODES
from test_native_errors import (in_error_state_until_reset, initializing, last_error,
                                pythonfmu_message, raises)
from viscostring.fmi.string_table import STRING_FMU
from viscostring.fmi.table import check_value

H = 1e-4
OUTPUTS = ("f[1]", "f[2]", "f[3]", "f[4]", "w_mid", "dynamic_tension", "truncation_error")
VARIABLES = {v.name: v for v in STRING_FMU.variables}


def recovers_after_reset(s: Session) -> None:
    """In FMI's error state until fmi2Reset; then the instance runs again."""
    in_error_state_until_reset(s, OUTPUTS, H)


def test_start_time_without_nondimensional_form_fails_exit_initialization(native_string_fmu):
    s = Session(native_string_fmu, initialize=False)
    try:
        s.fmu.setupExperiment(startTime=1e300)
        s.fmu.enterInitializationMode()
        s.set(L=1e-10)                                    # tau0 = 1e300 c2 / L overflows
        raises(ERROR, s.fmu.exitInitializationMode)
        assert last_error(s) == ("fmi2ExitInitializationMode: invalid parameters: tau0 must be a "
                                 "finite real number, got inf"), last_error(s)
    finally:
        s.close()


@pytest.mark.parametrize("strain", [0, 1])
def test_amplitudes_whose_strain_overflows_fail_exit_initialization(native_string_fmu, strain):
    """Finite f0 whose initial strain is not (the pythonfmu FMU fails only at the first step)."""
    s = initializing(native_string_fmu)
    try:
        s.set(strain=strain, **{"f0[2]": 1e300, "f0[3]": -1e200})
        raises(ERROR, s.fmu.exitInitializationMode)
        assert last_error(s) == ("fmi2ExitInitializationMode: invalid parameters: the initial "
                                 "strain of the amplitudes f0 overflows (f0[2] = 1e+300; allowed: "
                                 "amplitudes with a finite strain)"), last_error(s)
        recovers_after_reset(s)
    finally:
        s.close()


def test_corrected_parameters_before_exit_are_accepted(native_string_fmu):
    s = initializing(native_string_fmu)
    try:
        s.set(eta2=1e-320)                                # a bad combination, not yet checked
        s.set(eta2=1e6)
        s.fmu.exitInitializationMode()
        s.step(H)
        assert np.all(np.isfinite(s.get(*OUTPUTS))) and not s.texts(ERROR)
    finally:
        s.close()


def test_initial_unknowns_of_a_bad_combination_are_an_error(native_string_fmu):
    """Reading outputs in initialization mode builds the model from the parameters set so far."""
    s = initializing(native_string_fmu)
    try:
        s.set(eta2=1e-320)
        raises(ERROR, s.get, "f[1]")
        assert last_error(s) == ("fmi2GetReal: invalid parameters: k3 must be a finite real "
                                 "number, got inf"), last_error(s)
        recovers_after_reset(s)
    finally:
        s.close()


@pytest.mark.parametrize("name, value", [
    ("tension", 0.0), ("tension", -5.0), ("tension", math.nan), ("tension", math.inf),
    ("speed", math.nan), ("speed", -math.inf), ("acceleration", math.inf)])
def test_bad_input_fails_the_setter_with_the_pythonfmu_wording(kernel_string_fmu, native_string_fmu,
                                                               name, value):
    def bad_input(python):
        python.set(**{name: value})
        raises(DISCARD, python.step, H)

    python_message = pythonfmu_message(kernel_string_fmu, DISCARD, action=bad_input)
    prefix = "doStep at t = 0.0 s rejected: "
    assert python_message == prefix + check_value(VARIABLES[name], value)
    s = Session(native_string_fmu)
    try:
        raises(ERROR, s.set, **{name: value})
        assert last_error(s) == "fmi2SetReal: " + python_message[len(prefix):], last_error(s)
        recovers_after_reset(s)
    finally:
        s.close()


def test_inputs_overflowing_in_nondimensional_form_fail_the_step(kernel_string_fmu, native_string_fmu):
    """a L / c2^2 overflows for a = 1e308 m/s2 on a 2 m span: Python rejects the step, the
    native FMU fails it with the same words (every later step would see the same inputs)."""
    def overflow(python):
        python.set(acceleration=1e308)
        raises(DISCARD, python.step, H)

    python_message = pythonfmu_message(kernel_string_fmu, DISCARD, {"L": 2.0}, overflow)
    assert "overflow in nondimensional form" in python_message and "dc/dtau = inf" in python_message
    s = Session(native_string_fmu, parameters={"L": 2.0})
    try:
        good = s.fmu.getFMUstate()
        s.set(acceleration=1e308)
        raises(ERROR, s.step, H)
        assert last_error(s) == python_message.replace("doStep at t = 0.0 s rejected: ",
                                                       "fmi2DoStep at t = 0.0 s failed: ")
        s.fmu.setFMUstate(good)                          # the error state accepts a restore
        s.set(acceleration=0.0)
        s.time = 0.0
        s.step(H)
        assert np.all(np.isfinite(s.get(*OUTPUTS)))
    finally:
        s.close()


def test_non_finite_state_is_an_error_until_a_state_is_restored(kernel_string_fmu, native_string_fmu):
    """An elastic span 200x the Fig. 4 amplitude with a 1 ms internal step diverges; both builds
    fail at the same step with the same numbers."""
    params = {"material": 0, "f0[1]": 2.0, "max_step": 1e-3}
    python = Session(kernel_string_fmu, parameters=params)
    try:
        with pytest.raises(FMICallException):
            for _ in range(50):
                python.step(1e-3)
        python_message, python_time = python.texts(ERROR)[-1], python.time
    finally:
        python.close()
    assert "non-finite" in python_message
    s = Session(native_string_fmu, parameters=params)
    try:
        good = s.fmu.getFMUstate()
        with pytest.raises(FMICallException) as info:
            for _ in range(50):
                s.step(1e-3)
        assert info.value.status == ERROR and s.time == python_time, "the same step fails"
        assert last_error(s) == "fmi2D" + python_message[1:], last_error(s)
        assert all(math.isnan(v) for v in s.get(*OUTPUTS)), "a diverged state shows no numbers"
        raises(ERROR, s.step, 1e-3)                     # persistent until a restore or reset
        assert "error state" in last_error(s)
        s.fmu.setFMUstate(good)
        s.time = 0.0
        s.step(1e-5)
        assert np.all(np.isfinite(s.get(*OUTPUTS)))
    finally:
        s.close()


def test_a_step_needing_too_many_internal_steps_is_an_error(native_string_fmu):
    s = Session(native_string_fmu)
    try:
        raises(ERROR, s.step, 1e300)
        assert last_error(s).startswith("fmi2DoStep at t = 0.0 s failed: the step of 1e+300 s "
                                        "needs "), last_error(s)
        assert "internal steps of at most max_step = 5.43099" in last_error(s) \
            and "(allowed: at most 1e+09 per doStep)" in last_error(s)
    finally:
        s.close()


def test_states_of_another_model_or_build_are_refused(native_string_fmu, native_drive_fmu,
                                                      build_native_string):
    blobs = {}
    for name, path in (("drive", native_drive_fmu),
                       ("other N", build_native_string(OTHER_STRING_MODES))):
        other = Session(path)
        blobs[name] = bytes(other.fmu.serializeFMUstate(other.fmu.getFMUstate()))
        other.close()
    s = Session(native_string_fmu)
    try:
        s.step(H)
        blob = bytes(s.fmu.serializeFMUstate(s.fmu.getFMUstate()))
        for bad, words in ((blobs["drive"], "belongs to another model, not ViscoelasticString"),
                           (blobs["other N"], "comes from another build of ViscoelasticString"),
                           (blob[:-8], "truncated")):
            raises(ERROR, s.fmu.deSerializeFMUstate, bad)
            assert words in last_error(s), last_error(s)
            s.fmu.reset()
        s.fmu.setFMUstate(s.fmu.deSerializeFMUstate(blob))   # the intact blob is accepted
        s.time = H
        s.step(H)
    finally:
        s.close()


