"""Bad input to the native BeltDrive (and, for the checks of the FMI layer they share, the native
ViscoelasticString): the exact status FMI prescribes and the exact message, through fmpy's
FMU2Slave with a logger (it raises FMICallException on statuses above Warning).

Where the pythonfmu FMU reports the same problem, the native message is its message with the
FMI function named in front: the wording is shared, only the status differs (pythonfmu can only
Discard a step; the native FMU answers fmi2Error where FMI says Error)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from fmu_support import DISCARD, ERROR, Session
from viscostring.fmi.drive_table import DRIVE_FMU
from viscostring.fmi.string_table import STRING_FMU
from viscostring.fmi.table import check_value

H = 2e-4
OUTPUTS = ("tight_speed", "tight_acceleration", "tight_tension", "slack_speed",
           "slack_acceleration", "slack_tension", "stretch", "crank_speed", "alternator_speed")
VARIABLES = {v.name: v for v in DRIVE_FMU.variables}


def raises(status: int, call, *args, **kwargs) -> None:
    with pytest.raises(FMICallException) as info:
        call(*args, **kwargs)
    assert info.value.status == status, f"status {info.value.status}, expected {status}"


def last_error(s: Session) -> str:
    errors = s.texts(ERROR)
    assert errors, f"no error message was logged: {s.messages}"
    return errors[-1]


def pythonfmu_message(path, status: int, parameters=None, action=None) -> str:
    """The last message of ``status`` the pythonfmu BeltDrive logs for the same case."""
    s = Session(path, parameters=parameters)
    try:
        if action is not None:
            action(s)
        return s.texts(status)[-1]
    finally:
        s.close()


def initializing(path) -> Session:
    """A session in initialization mode (start time 0)."""
    s = Session(path, initialize=False)
    restart(s, reset=False)
    return s


def restart(s: Session, reset: bool = True) -> None:
    """fmi2Reset, then into initialization mode again (start time 0)."""
    if reset:
        s.fmu.reset()
    s.fmu.setupExperiment(startTime=0.0)
    s.fmu.enterInitializationMode()
    s.time = 0.0


def in_error_state_until_reset(s: Session, outputs=OUTPUTS, h=H) -> None:
    """After fmi2Error: other calls are refused naming the error state, outputs read NaN;
    fmi2Reset recovers (the instance steps again, with finite outputs)."""
    raises(ERROR, s.fmu.doStep, currentCommunicationPoint=s.time, communicationStepSize=h)
    assert last_error(s) == ("fmi2DoStep: not allowed in the error state (allowed in: step "
                             "complete)"), last_error(s)
    raises(ERROR, s.fmu.exitInitializationMode)
    assert all(math.isnan(v) for v in s.get(*outputs)), "outputs read NaN in the error state"
    restart(s)
    s.fmu.exitInitializationMode()
    s.step(h)
    assert np.all(np.isfinite(s.get(*outputs))), "a reset instance works again"


#: Both native models: (pythonfmu fixture, native fixture, table, outputs, communication step).
MODELS = {
    "BeltDrive": ("drive_fmu", "native_drive_fmu", DRIVE_FMU, OUTPUTS, H),
    "ViscoelasticString": ("kernel_string_fmu", "native_string_fmu", STRING_FMU,
                           ("f[1]", "f[2]", "f[3]", "f[4]", "w_mid", "dynamic_tension",
                            "truncation_error"), 1e-4),
}


def builds(request, model):
    """(pythonfmu FMU, native FMU, table, outputs, h) of a model of MODELS."""
    python, native, info, outputs, h = MODELS[model]
    return request.getfixturevalue(python), request.getfixturevalue(native), info, outputs, h


BAD_PARAMETERS = [("BeltDrive", name, value) for name, value in (
    ("rpm", -100.0), ("rpm", 0.0), ("r1", 0.0), ("r2", -0.03), ("I2", 0.0), ("EA", -1.0),
    ("L_t", 0.0), ("L_s", math.nan), ("T_pre", -5.0), ("T_pre", math.inf), ("k_tens", 0.0),
    ("order", 0.0), ("rpm_idle", -800.0), ("c_alt", -1.0), ("beta", -1e-4), ("eps_idle", 1.0),
    ("eps_idle", -0.1), ("max_step", -1e-5), ("M2", math.nan), ("M2", -math.inf),
    ("two_way", 2), ("two_way", -1))] + [("ViscoelasticString", name, value) for name, value in (
    ("L", 0.0), ("L", -1.0), ("rho", 0.0), ("A", math.nan), ("E1", 0.0), ("E2", -1.0),
    ("eta2", math.inf), ("eta2", 0.0), ("T0", -5.0), ("T0", math.inf), ("max_step", -1e-5),
    ("material", 3), ("material", -1), ("strain", 2), ("f0[2]", math.nan), ("df0[4]", -math.inf),
    ("frame", 2), ("frame", -1), ("inflow_strain", math.nan), ("inflow_strain", math.inf),
    ("convergence_tolerance", 0.0), ("convergence_tolerance", -1e-3), ("convergence_tolerance", 1e-13),
    ("convergence_tolerance", 1.5), ("convergence_tolerance", math.nan))]


@pytest.mark.parametrize("model, name, value", BAD_PARAMETERS)
def test_parameter_out_of_range_fails_its_setter_with_the_pythonfmu_wording(request, model, name,
                                                                            value):
    python_fmu, native_fmu, info, outputs, h = builds(request, model)
    var = next(v for v in info.variables if v.name == name.split("[")[0])   # an array's row
    python_message = pythonfmu_message(python_fmu, ERROR, {name: value})   # logged at exit
    assert python_message == f"invalid parameter: {check_value(var, value, name)}"
    s = initializing(native_fmu)
    try:
        raises(ERROR, s.set, **{name: value})
        kind = "Integer" if var.type == "Integer" else "Real"
        assert last_error(s) == f"fmi2Set{kind}: {python_message}", last_error(s)
        in_error_state_until_reset(s, outputs, h)
    finally:
        s.close()


#: Parameters each allowed whose combination is not, and words of the message, per model.
BAD_COMBINATIONS = [
    ("BeltDrive", {"rpm": 100.0}, "the crank speed fluctuation eps"),   # eps = 0.03 (800/100)^2 > 1
    ("BeltDrive", {"T_pre": 1.0, "M2": 4.0}, "slack span tension"),     # slack at the start
    # the string's: no nondimensional form (core/parameters.py's words)
    ("ViscoelasticString", {"E1": 1e300, "A": 1e300}, "k1 must be a finite real number, got inf"),
    ("ViscoelasticString", {"E1": 5e-324, "E2": 1e300}, "k2 must lie in (0, 1], got 0.0"),
    ("ViscoelasticString", {"eta2": 1e-320}, "k3 must be a finite real number, got inf"),
    ("ViscoelasticString", {"eta2": 1e300, "E1": 1e-300, "E2": 0.0},
     "k3 must be > 0 (allowed range (0, inf)), got 0.0"),
    ("ViscoelasticString", {"L": 1e-10, "max_step": 1e300},             # max_step in tau
     "max_step must be a finite real number, got inf"),
    # StringModel's: the inflow strain belongs to the material frame
    ("ViscoelasticString", {"frame": 0, "inflow_strain": -0.003},
     "inflow_strain=-0.003 is the strain of the material entering in the material frame; with "
     "frame='spatial' it must be 0"),
]


@pytest.mark.parametrize("model, params, words", BAD_COMBINATIONS)
def test_invalid_combination_fails_exit_initialization(request, model, params, words):
    python_fmu, native_fmu, _, outputs, h = builds(request, model)
    python_message = pythonfmu_message(python_fmu, ERROR, params)
    assert words in python_message and python_message.startswith("invalid parameters: ")
    s = initializing(native_fmu)
    try:
        s.set(**params)                                   # each value alone is allowed
        raises(ERROR, s.fmu.exitInitializationMode)
        assert last_error(s) == f"fmi2ExitInitializationMode: {python_message}", last_error(s)
        in_error_state_until_reset(s, outputs, h)
    finally:
        s.close()


def test_corrected_parameter_before_exit_is_accepted(native_drive_fmu):
    s = initializing(native_drive_fmu)
    try:
        s.set(rpm=100.0)                                  # a bad combination, not yet checked
        s.set(rpm=3000.0)
        s.fmu.exitInitializationMode()
        s.step(H)
        assert not s.texts(ERROR)
    finally:
        s.close()


@pytest.mark.parametrize("name, value", [
    ("tight_dynamic_tension", math.nan), ("slack_dynamic_tension", math.inf),
    ("tight_dynamic_tension", -math.inf)])
def test_non_finite_input_fails_the_setter(drive_fmu, native_drive_fmu, name, value):
    def bad_input(python):
        python.set(**{name: value})
        raises(DISCARD, python.step, H)

    python_message = pythonfmu_message(drive_fmu, DISCARD, {"two_way": 1}, bad_input)
    prefix = "doStep at t = 0.0 s rejected: "
    assert python_message.startswith(prefix)
    s = Session(native_drive_fmu, parameters={"two_way": 1})
    try:
        raises(ERROR, s.set, **{name: value})
        assert last_error(s) == "fmi2SetReal: " + python_message[len(prefix):], last_error(s)
        in_error_state_until_reset(s)
    finally:
        s.close()


@pytest.mark.parametrize("model", sorted(MODELS))
@pytest.mark.parametrize("h", [0.0, -1e-4, math.nan, math.inf])
def test_bad_step_size_is_an_error_with_the_pythonfmu_wording(request, model, h):
    python_fmu, native_fmu, _, outputs, h_ok = builds(request, model)
    python_message = pythonfmu_message(python_fmu, DISCARD,
                                       action=lambda python: raises(DISCARD, python.step, h))
    s = Session(native_fmu)
    try:
        raises(ERROR, s.step, h)
        assert last_error(s) == "fmi2D" + python_message[1:], last_error(s)
        assert f"communicationStepSize = {h!r} s" in last_error(s)
        in_error_state_until_reset(s, outputs, h_ok)
    finally:
        s.close()


@pytest.mark.parametrize("model", sorted(MODELS))
def test_step_not_starting_at_the_current_time_is_an_error(request, model):
    python_fmu, native_fmu, _, outputs, h = builds(request, model)

    def wrong_time(python):
        python.step(h)
        raises(DISCARD, python.step, h, t=5 * h)

    python_message = pythonfmu_message(python_fmu, DISCARD, action=wrong_time)
    s = Session(native_fmu)
    try:
        s.step(h)
        good = s.fmu.getFMUstate()
        raises(ERROR, s.step, h, t=5 * h)
        assert last_error(s) == "fmi2D" + python_message[1:], last_error(s)
        assert f"currentCommunicationPoint = {5 * h!r} s" in last_error(s)
        s.fmu.setFMUstate(good)                         # the error state accepts a restore
        s.time = h
        s.step(h)
        assert np.all(np.isfinite(s.get(*outputs)))
    finally:
        s.close()


def test_step_within_the_time_tolerance_is_accepted(native_drive_fmu):
    s = Session(native_drive_fmu)
    try:
        s.step(H)
        s.step(H, t=H * (1 + 1e-12))                    # rounding of t_k + h by a master
        assert not s.texts(ERROR)
    finally:
        s.close()


def test_belt_slack_during_a_step_is_an_error_naming_span_tension_and_time(drive_fmu,
                                                                             native_drive_fmu):
    """At 1700 rpm (rotational resonance) the tension swing exceeds the mean: the belt goes
    slack. Both builds fail at the same step with the same numbers (same arithmetic)."""
    python = Session(drive_fmu, parameters={"rpm": 1700.0})
    try:
        with pytest.raises(FMICallException):
            for _ in range(200):
                python.step(H)
        python_message = python.texts(ERROR)[-1]
        python_time = python.time
    finally:
        python.close()
    s = Session(native_drive_fmu, parameters={"rpm": 1700.0})
    try:
        good = s.fmu.getFMUstate()
        with pytest.raises(FMICallException) as info:
            for _ in range(200):
                s.step(H)
        assert info.value.status == ERROR
        assert s.time == python_time, "the same step fails"
        assert last_error(s) == "fmi2D" + python_message[1:], last_error(s)
        assert "tight span tension" in last_error(s) and "t=" in last_error(s) \
            and "(rpm=1700)" in last_error(s)
        raises(ERROR, s.step, H)                        # persistent until a restore or reset
        assert "error state" in last_error(s)
        s.fmu.setFMUstate(good)
        s.time = 0.0
        s.step(H)
        assert np.all(np.isfinite(s.get(*OUTPUTS)))
    finally:
        s.close()


def test_non_finite_state_is_an_error_until_a_state_is_restored(native_drive_fmu):
    s = Session(native_drive_fmu, parameters={"two_way": 1})
    try:
        good = s.fmu.getFMUstate()
        s.set(tight_dynamic_tension=1.7e308, slack_dynamic_tension=-1.7e308)  # finite, huge
        raises(ERROR, s.step, H)
        assert "the drive state became non-finite" in last_error(s), last_error(s)
        assert all(math.isnan(v) for v in s.get(*OUTPUTS))
        raises(ERROR, s.step, H)
        s.fmu.setFMUstate(good)
        s.set(tight_dynamic_tension=0.0, slack_dynamic_tension=0.0)
        s.time = 0.0
        s.step(H)
        assert np.all(np.isfinite(s.get(*OUTPUTS)))
    finally:
        s.close()


def test_calls_against_the_rules_name_the_function_and_the_state(native_drive_fmu):
    s = Session(native_drive_fmu, initialize=False)
    vr = s.vr
    try:
        raises(ERROR, s.fmu.getReal, [vr["tight_speed"]])
        assert last_error(s) == ("fmi2GetReal: not allowed in the instantiated state (allowed in: "
                                 "initialization mode, step complete, step failed, terminated, "
                                 "error)"), last_error(s)
        s.fmu.reset()
        s.fmu.enterInitializationMode()
        raises(ERROR, s.fmu.setupExperiment, startTime=0.0)
        assert "fmi2SetupExperiment: not allowed in the initialization mode state" in last_error(s)
        restart(s)
        s.fmu.exitInitializationMode()
        checks = [
            (lambda: s.fmu.setReal([vr["rpm"]], [5.0]),
             "fmi2SetReal: rpm is a fixed parameter and can only be set before "
             "fmi2ExitInitializationMode; value 5.0 ignored"),
            (lambda: s.fmu.setReal([vr["tight_speed"]], [3.0]),
             "fmi2SetReal: tight_speed has causality output and cannot be set; value 3.0 ignored"),
            (lambda: s.fmu.getInteger([vr["rpm"]]),
             f"fmi2GetInteger: valueReference {vr['rpm']} (rpm) is of type Real, not Integer"),
            (lambda: s.fmu.getReal([10_000]),
             "fmi2GetReal: vr[0] = 10000 is not a valueReference of BeltDrive (allowed range: "
             "0 .. 27)"),
            (lambda: s.fmu.getBoolean([0]),
             "fmi2GetBoolean: valueReference 0 (tight_dynamic_tension) is of type Real, not Boolean"),
            (lambda: s.fmu.fmi2GetReal(s.fmu.component, None, 1, None),
             "fmi2GetReal: vr is NULL while nvr = 1"),
            (lambda: s.fmu.fmi2SetDebugLogging(s.fmu.component, 1, 1, None),
             "fmi2SetDebugLogging: categories is NULL while nCategories = 1"),
            (lambda: s.fmu.setDebugLogging(True, ["logEverything"]),
             "fmi2SetDebugLogging: categories[0] = logEverything is not a log category of "
             "BeltDrive (declared: logStatusWarning, logStatusDiscard, logStatusError, "
             "logStatusFatal, logAll)"),
            (lambda: s.fmu.fmi2CancelStep(s.fmu.component),
             "fmi2CancelStep: not allowed in the step complete state (allowed in: the "
             "stepInProgress state of an asynchronous doStep, which this FMU never enters)"),
            (lambda: s.fmu.getDirectionalDerivative([vr["tight_speed"]], [vr["rpm"]], [1.0]),
             "fmi2GetDirectionalDerivative: not provided (providesDirectionalDerivative = false)"),
        ]
        state = s.fmu.getFMUstate()
        for call, message in checks:
            raises(ERROR, call)
            assert last_error(s) == message, last_error(s)
            s.fmu.setFMUstate(state)                    # back from the error state
        s.step(H)
    finally:
        s.close()


def test_setters_are_atomic(native_drive_fmu):
    """A setter call with one bad value changes nothing."""
    s = initializing(native_drive_fmu)
    try:
        raises(ERROR, s.fmu.setReal, [s.vr["rpm"], s.vr["T_pre"]], [2500.0, -1.0])
        restart(s)
        assert s.get("rpm") == [3000.0], "the valid first value must not have been applied"
    finally:
        s.close()


def test_status_inquiry_of_a_synchronous_fmu(native_drive_fmu):
    from ctypes import byref, c_double, c_int
    s = Session(native_drive_fmu)
    try:
        s.step(H)
        t = c_double()
        assert s.fmu.fmi2GetRealStatus(s.fmu.component, 2, byref(t)) == 0   # fmi2LastSuccessfulTime
        assert t.value == H
        flag = c_int(1)
        assert s.fmu.fmi2GetBooleanStatus(s.fmu.component, 3, byref(flag)) == 0   # fmi2Terminated
        assert flag.value == 0
        status = c_int()
        raises(DISCARD, s.fmu.fmi2GetStatus, s.fmu.component, 0, byref(status))  # fmi2DoStepStatus
        assert "fmi2Pending" in s.texts(DISCARD)[-1]
        s.step(H)                                        # Discard leaves the instance usable
    finally:
        s.close()


def test_foreign_truncated_and_corrupted_states_are_refused(native_drive_fmu, native_nothing_fmu,
                                                            drive_fmu):
    other = Session(native_nothing_fmu)
    foreign = bytes(other.fmu.serializeFMUstate(other.fmu.getFMUstate()))
    other.close()
    python = Session(drive_fmu)
    python_blob = bytes(python.fmu.serializeFMUstate(python.fmu.getFMUstate()))
    python.close()
    s = Session(native_drive_fmu)
    try:
        blob = bytes(s.fmu.serializeFMUstate(s.fmu.getFMUstate()))
        corrupted = bytearray(blob)
        corrupted[len(blob) // 2] ^= 0x01
        for bad, words in ((foreign, "belongs to another model, not BeltDrive"),
                           (blob[:-1], "truncated"), (blob + b"\0", "trailing bytes"),
                           (bytes(corrupted), "checksum mismatch"),
                           (python_blob, "bad magic"), (b"", "bad magic")):
            raises(ERROR, s.fmu.deSerializeFMUstate, bad)
            assert words in last_error(s) and last_error(s).startswith("fmi2DeSerializeFMUstate: "), \
                last_error(s)
            s.fmu.reset()
        restored = s.fmu.deSerializeFMUstate(blob)      # the intact blob is accepted
        s.fmu.setFMUstate(restored)
        s.step(H)
    finally:
        s.close()


def test_errors_are_logged_even_with_logging_off_and_discards_only_with_it(native_drive_fmu):
    from ctypes import byref, c_int
    s = Session(native_drive_fmu)
    try:
        s.fmu.setDebugLogging(False, [])                # all categories off
        status = c_int()
        raises(DISCARD, s.fmu.fmi2GetStatus, s.fmu.component, 0, byref(status))
        assert not s.messages, "a Discard message was logged with its category off"
        s.fmu.setDebugLogging(True, ["logStatusDiscard"])
        raises(DISCARD, s.fmu.fmi2GetStatus, s.fmu.component, 0, byref(status))
        assert len(s.texts(DISCARD)) == 1, s.messages
        s.fmu.setDebugLogging(False, [])
        raises(ERROR, s.step, -1.0)
        assert len(s.texts(ERROR)) == 1 and "communicationStepSize = -1.0 s" in last_error(s)
    finally:
        s.close()


def _probe_values(var) -> list:
    start = var.start(2) if callable(var.start) else var.start   # an array: its element [2]
    values = [0.0, -1.0, 1.0, 1e300, -1e300, math.nan, math.inf, -math.inf]
    if start is not None:
        values.append(float(start))
    for bound in (var.minimum, var.maximum):
        if bound is not None:
            values += [float(bound), math.nextafter(bound, math.inf), math.nextafter(bound, -math.inf)]
    if var.type == "Integer":
        values = sorted({int(v) for v in values if math.isfinite(v) and abs(v) < 2**31}) + [2, -2]
    return values


@pytest.mark.parametrize("model", sorted(MODELS))
def test_native_range_checks_agree_with_the_table_everywhere(request, model):
    """For every parameter and input (of an array: its element [2]), at its bounds, next to them
    and at extreme values: the native setter accepts exactly what table.check_value accepts."""
    _, native_fmu, info, _, _ = MODELS[model]
    s = Session(request.getfixturevalue(native_fmu), initialize=False)
    disagreements = []
    try:
        for var in info.variables:
            if var.causality not in ("parameter", "input"):
                continue
            name = f"{var.name}[2]" if var.is_array else var.name
            for value in _probe_values(var):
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
