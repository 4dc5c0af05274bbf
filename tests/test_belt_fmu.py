"""The BeltDrive FMU through fmpy's FMU2Slave: the modelDescription, outputs equal to the Python
drive, the feedback inputs, FMU state, and failing statuses with messages."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
import zipfile

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

from fmu_support import DISCARD, Session
from viscostring.core.belt_drive import BeltDrive, DriveParameters

OUTPUTS = ("tight_speed", "tight_acceleration", "tight_tension", "slack_speed", "slack_acceleration",
           "slack_tension", "stretch", "crank_speed", "alternator_speed")
H = 2e-4


def _python_outputs(drive: BeltDrive) -> list[float]:
    o = drive.outputs()
    return [o.speed, o.acceleration, o.tension_tight, o.speed, o.acceleration, o.tension_slack,
            o.stretch, o.crank_speed, o.alternator_speed]


def test_model_description_is_valid_with_units_and_structure(drive_fmu):
    assert validate_fmu(str(drive_fmu)) == [], "fmpy's validation found problems"
    root = ET.fromstring(zipfile.ZipFile(drive_fmu).read("modelDescription.xml"))
    sv = {v.get("name"): v for v in root.iter("ScalarVariable")}
    units = {"tight_speed": "m/s", "tight_acceleration": "m/s2", "tight_tension": "N",
             "slack_speed": "m/s", "slack_acceleration": "m/s2", "slack_tension": "N",
             "tight_dynamic_tension": "N", "L_t": "m", "I2": "kg.m2", "M2": "N.m", "beta": "s",
             "rpm": "rev/min", "rpm_idle": "rev/min", "c_alt": "N.m.s/rad"}
    for name, unit in units.items():
        got = sv[name].find("Real").get("unit")
        assert got == unit, f"{name} has unit {got!r}, expected {unit!r}"
    rev = root.find("UnitDefinitions/Unit[@name='rev/min']/BaseUnit")
    assert rev is not None and float(rev.get("factor")) == pytest.approx(2 * math.pi / 60, rel=1e-15), \
        "rev/min must be defined as rad/s with factor 2 pi / 60"
    assert all(sv[n].get("description") for n in sv), "every variable needs a description"
    index = {v.get("name"): str(i + 1) for i, v in enumerate(root.iter("ScalarVariable"))}
    initial = {u.get("index") for u in root.find("ModelStructure/InitialUnknowns")}
    assert {index[n] for n in OUTPUTS} <= initial, "all outputs must be InitialUnknowns"
    deps = {u.get("index"): (u.get("dependencies") or "").split()
            for u in root.find("ModelStructure/Outputs")}
    feedback = sorted([index["tight_dynamic_tension"], index["slack_dynamic_tension"]])
    assert sorted(deps[index["tight_acceleration"]]) == feedback, \
        "tight_acceleration depends directly on the feedback inputs"
    assert deps[index["tight_tension"]] == [], "tensions have no direct feedthrough"


def test_outputs_equal_the_python_drive(drive_fmu):
    params = {"rpm": 4632.0, "M2": 3.0, "eps_idle": 0.05}
    s = Session(drive_fmu, parameters=params)
    try:
        drive = BeltDrive(DriveParameters(**params))
        worst = 0.0
        for k in range(200):
            got = s.get(*OUTPUTS)
            want = _python_outputs(drive)
            worst = max(worst, max(abs(a - b) / max(abs(b), 1.0) for a, b in zip(got, want)))
            t = s.time
            s.step(H)
            drive.advance_to(t + H)       # the same end time as the FMU's t + h
        # the FMU runs a vendored copy of the same code: identical floats are expected
        assert worst == 0.0, f"FMU and Python drive differ by {worst:.3e} (relative)"
        assert s.get("tight_speed")[0] == pytest.approx(0.075 * 2 * math.pi * 4632 / 60, rel=0.01), \
            "span speed should be the belt speed r1 Omega_e"
    finally:
        s.close()


def test_feedback_inputs_act_on_the_acceleration_only_when_two_way(drive_fmu):
    p = DriveParameters()
    expected = 0.5 * p.r2 * p.r2 / p.I2 * 50.0   # a = (r1 theta1'' + r2 theta2'')/2, dT = 50 N
    for two_way, factor in ((1, 1.0), (0, 0.0)):
        s = Session(drive_fmu, parameters={"two_way": two_way})
        try:
            a0, T0 = s.get("tight_acceleration", "tight_tension")
            s.set(tight_dynamic_tension=50.0)
            a1, T1 = s.get("tight_acceleration", "tight_tension")
            assert a1 - a0 == pytest.approx(factor * expected, abs=1e-9), \
                f"two_way={two_way}: acceleration changed by {a1 - a0!r}, expected {factor * expected!r}"
            assert T1 == T0, "the tension output has no direct feedthrough"
        finally:
            s.close()


def test_fmu_state_replays(drive_fmu):
    s = Session(drive_fmu, parameters={"rpm": 2500.0, "two_way": 1})
    try:
        for _ in range(10):
            s.step(H)
        state = s.fmu.getFMUstate()
        t_saved = s.time
        s.set(tight_dynamic_tension=20.0)
        for _ in range(10):
            s.step(H)
        first = s.get(*OUTPUTS)
        s.fmu.setFMUstate(state)
        s.time = t_saved
        s.set(tight_dynamic_tension=20.0)
        for _ in range(10):
            s.step(H)
        assert s.get(*OUTPUTS) == first, "restoring the FMU state must replay identically"
    finally:
        s.close()


@pytest.mark.parametrize("params, words", [
    ({"rpm": -100.0}, ("rpm", "-100")),
    ({"r2": 0.0}, ("r2",)),
    ({"rpm": 100.0}, ("eps",)),          # eps = 0.03 (800/100)^2 > 1: crank would reverse
    ({"two_way": 2}, ("two_way",)),
])
def test_bad_parameters_fail_every_step_with_a_message(drive_fmu, params, words):
    s = Session(drive_fmu, parameters=params)
    try:
        for _ in range(2):
            with pytest.raises(FMICallException) as info:
                s.step(H)
            assert info.value.status == DISCARD, f"status {info.value.status}, expected Discard"
        text = " ".join(s.texts())
        for w in words:
            assert w in text, f"log should name {w!r}: {text!r}"
        assert all(math.isnan(v) for v in s.get(*OUTPUTS)), "outputs of a failed instance are NaN"
    finally:
        s.close()


def test_belt_slack_is_a_persistent_failure_naming_span_and_time(drive_fmu):
    s = Session(drive_fmu, parameters={"rpm": 1700.0})
    try:
        with pytest.raises(FMICallException):
            for _ in range(200):          # the drive period at 1700 rpm is 17.6 ms = 88 steps
                s.step(H)
        text = " ".join(s.texts())
        assert "tight span tension" in text and "slack" in text, f"message: {text!r}"
        assert "t=" in text, f"the message should give the time: {text!r}"
        n_before = len(s.texts())
        with pytest.raises(FMICallException):
            s.step(H)                     # and it stays failed, saying why
        later = s.texts()[n_before:]
        assert any("tight span tension" in m for m in later), f"repeat failure message: {later}"
    finally:
        s.close()


def test_non_finite_input_is_rejected(drive_fmu):
    s = Session(drive_fmu, parameters={"two_way": 1})
    try:
        s.set(slack_dynamic_tension=math.inf)
        with pytest.raises(FMICallException) as info:
            s.step(H)
        assert info.value.status == DISCARD
        assert any("slack_dynamic_tension" in m for m in s.texts()), f"log: {s.texts()}"
        s.set(slack_dynamic_tension=0.0)
        s.step(H, t=0.0)                  # a corrected input is accepted again
        assert np.isfinite(s.get("alternator_speed")[0])
    finally:
        s.close()
