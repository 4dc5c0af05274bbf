"""Bad input to the native ViscoelasticString: the exact status FMI prescribes and the exact
message, through fmpy's FMU2Slave with a logger (it raises FMICallException above Warning).

Where the pythonfmu FMU reports the same problem, the native message is its message with the
FMI function named in front: the wording is shared, the status is what FMI prescribes (the
pythonfmu FMU can only Discard a step and cannot fail a setter)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from fmu_support import DISCARD, ERROR, Session
from native_support import OTHER_STRING_MODES
from test_native_errors import (_probe_values, in_error_state, initializing, last_error,
                                pythonfmu_message, raises, restart)
from viscostring.fmi.string_table import STRING_FMU
from viscostring.fmi.table import check_value

H = 1e-4
OUTPUTS = ("f[1]", "f[2]", "f[3]", "f[4]", "w_mid", "dynamic_tension", "top_energy_fraction")
VARIABLES = {v.name: v for v in STRING_FMU.variables}


def base(name: str) -> str:
    return name.split("[")[0]


def recovers_after_reset(s: Session) -> None:
    """In FMI's error state until fmi2Reset; then the instance runs again."""
    in_error_state(s, OUTPUTS, H)
    restart(s)
    s.fmu.exitInitializationMode()
    s.step(H)
    assert np.all(np.isfinite(s.get(*OUTPUTS))), "a reset instance works again"


BAD_PARAMETERS = [
    ("L", 0.0), ("L", -1.0), ("rho", 0.0), ("A", math.nan), ("E1", 0.0), ("E2", -1.0),
    ("eta2", math.inf), ("eta2", 0.0), ("T0", -5.0), ("T0", math.inf), ("max_step", -1e-5),
    ("material", 3), ("material", -1), ("strain", 2), ("f0[2]", math.nan), ("df0[4]", -math.inf),
]


@pytest.mark.parametrize("name, value", BAD_PARAMETERS)
def test_parameter_out_of_range_fails_its_setter_with_the_pythonfmu_wording(
        string_fmu, native_string_fmu, name, value):
    python_message = pythonfmu_message(string_fmu, ERROR, {name: value})   # logged at exit
    assert python_message == f"invalid parameter: {check_value(VARIABLES[base(name)], value, name)}"
    s = initializing(native_string_fmu)
    try:
        raises(ERROR, s.set, **{name: value})
        kind = "Integer" if VARIABLES[base(name)].type == "Integer" else "Real"
        assert last_error(s) == f"fmi2Set{kind}: {python_message}", last_error(s)
        recovers_after_reset(s)
    finally:
        s.close()


#: Parameters each allowed, whose combination has no nondimensional form, and what
#: core/parameters.py says about it.
BAD_COMBINATIONS = [
    ({"E1": 1e300, "A": 1e300}, "k1 must be a finite real number, got inf"),             # E1 A
    ({"E1": 5e-324, "E2": 1e300}, "k2 must lie in (0, 1], got 0.0"),                     # E1/(E1+E2)
    ({"eta2": 1e-320}, "k3 must be a finite real number, got inf"),                       # 1/eta2
    ({"eta2": 1e300, "E1": 1e-300, "E2": 0.0}, "k3 must be > 0 (allowed range (0, inf)), got 0.0"),
    ({"L": 1e-10, "max_step": 1e300}, "max_step must be a finite real number, got inf"),  # in tau
]


@pytest.mark.parametrize("params, words", BAD_COMBINATIONS)
def test_parameter_combination_without_nondimensional_form_fails_exit_initialization(
        string_fmu, native_string_fmu, params, words):
    python_message = pythonfmu_message(string_fmu, ERROR, params)
    assert python_message == f"invalid parameters: {words}"
    s = initializing(native_string_fmu)
    try:
        s.set(**params)                                   # each value alone is allowed
        raises(ERROR, s.fmu.exitInitializationMode)
        assert last_error(s) == f"fmi2ExitInitializationMode: {python_message}", last_error(s)
        recovers_after_reset(s)
    finally:
        s.close()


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
def test_bad_input_fails_the_setter_with_the_pythonfmu_wording(string_fmu, native_string_fmu,
                                                               name, value):
    def bad_input(python):
        python.set(**{name: value})
        raises(DISCARD, python.step, H)

    python_message = pythonfmu_message(string_fmu, DISCARD, action=bad_input)
    prefix = "doStep at t = 0.0 s rejected: "
    assert python_message == prefix + check_value(VARIABLES[name], value)
    s = Session(native_string_fmu)
    try:
        raises(ERROR, s.set, **{name: value})
        assert last_error(s) == "fmi2SetReal: " + python_message[len(prefix):], last_error(s)
        recovers_after_reset(s)
    finally:
        s.close()


def test_inputs_overflowing_in_nondimensional_form_fail_the_step(string_fmu, native_string_fmu):
    """a L / c2^2 overflows for a = 1e308 m/s2 on a 2 m span: Python rejects the step, the
    native FMU fails it with the same words (every later step would see the same inputs)."""
    def overflow(python):
        python.set(acceleration=1e308)
        raises(DISCARD, python.step, H)

    python_message = pythonfmu_message(string_fmu, DISCARD, {"L": 2.0}, overflow)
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


def test_non_finite_state_is_an_error_until_a_state_is_restored(string_fmu, native_string_fmu):
    """An elastic span 200x the Fig. 4 amplitude with a 1 ms internal step diverges; both builds
    fail at the same step with the same numbers."""
    params = {"material": 0, "f0[1]": 2.0, "max_step": 1e-3}
    python = Session(string_fmu, parameters=params)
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


@pytest.mark.parametrize("h", [0.0, -1e-4, math.nan, math.inf])
def test_bad_step_size_is_an_error_with_the_pythonfmu_wording(string_fmu, native_string_fmu, h):
    python_message = pythonfmu_message(string_fmu, DISCARD,
                                       action=lambda python: raises(DISCARD, python.step, h))
    s = Session(native_string_fmu)
    try:
        raises(ERROR, s.step, h)
        assert last_error(s) == "fmi2D" + python_message[1:], last_error(s)
        recovers_after_reset(s)
    finally:
        s.close()


def test_step_not_starting_at_the_current_time_is_an_error(string_fmu, native_string_fmu):
    def wrong_time(python):
        python.step(H)
        raises(DISCARD, python.step, H, t=5 * H)

    python_message = pythonfmu_message(string_fmu, DISCARD, action=wrong_time)
    s = Session(native_string_fmu)
    try:
        s.step(H)
        good = s.fmu.getFMUstate()
        raises(ERROR, s.step, H, t=5 * H)
        assert last_error(s) == "fmi2D" + python_message[1:], last_error(s)
        assert f"currentCommunicationPoint = {5 * H!r} s does not match" in last_error(s)
        s.fmu.setFMUstate(good)
        s.time = H
        s.step(H)
        s.step(H, t=s.time * (1 + 1e-12))               # a master's rounding of t_k + h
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


def test_native_range_checks_agree_with_the_table_everywhere(native_string_fmu):
    """For every parameter and input, at its bounds, next to them and at extreme values: the
    native setter accepts exactly what table.check_value accepts."""
    s = Session(native_string_fmu, initialize=False)
    disagreements = []
    try:
        for var in STRING_FMU.variables:
            if var.causality not in ("parameter", "input"):
                continue
            name = f"{var.name}[2]" if var.is_array else var.name
            probe = replace(var, start=var.start(2)) if callable(var.start) else var
            for value in _probe_values(probe):
                restart(s)
                try:
                    s.set(**{name: value})
                    accepted = True
                except FMICallException:
                    accepted = False
                if accepted != (check_value(var, value) is None):
                    disagreements.append((name, value, accepted))
    finally:
        s.close()
    assert not disagreements, f"native and table disagree: {disagreements}"
