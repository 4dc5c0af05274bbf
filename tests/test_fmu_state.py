"""FMU state: rollback replays to the bit, a serialized state continues in a fresh process,
and a state that does not belong to the FMU is refused with a message."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from fmu_support import DISCARD, ERROR, Session

H = 1e-4
PARAMS = {"material": 2, "strain": 0, "T0": 120.0, "f0[1]": 0.012, "df0[2]": 0.03}


def inputs(k: int) -> dict:
    """A deterministic input sequence (step k)."""
    return {"speed": 15.0 + 10.0 * np.sin(0.3 * k), "acceleration": 3e3 * np.cos(0.3 * k),
            "tension": 110.0 + 8.0 * np.sin(0.17 * k)}


def run(s: Session, k0: int, n: int) -> np.ndarray:
    rows = []
    for k in range(k0, k0 + n):
        s.set(**inputs(k))
        s.step(H)
        rows.append(s.outputs())
    return np.array(rows)


def test_rollback_replays_identically_to_the_bit(string_fmu):
    s = Session(string_fmu, parameters=PARAMS)
    try:
        run(s, 0, 25)
        t_saved = s.time
        state = s.fmu.getFMUstate()
        first = run(s, 25, 30)
        replays = []
        for _ in range(2):   # the same state restored twice
            s.fmu.setFMUstate(state)
            s.time = t_saved
            replays.append(run(s, 25, 30))
        s.fmu.freeFMUstate(state)
    finally:
        s.close()
    for i, again in enumerate(replays, start=1):
        assert again.tobytes() == first.tobytes(), f"replay {i} after setFMUstate differs"
    assert np.abs(np.diff(first[:, 0])).max() > 0.0, "the run does not move"


def test_restored_state_rejects_a_step_from_the_abandoned_future(string_fmu):
    s = Session(string_fmu)
    try:
        run(s, 0, 3)
        state = s.fmu.getFMUstate()
        t_saved = s.time
        run(s, 3, 5)
        s.fmu.setFMUstate(state)
        with pytest.raises(FMICallException) as exc:
            s.step(H)               # from the time reached before the rollback
        assert exc.value.status == DISCARD
        assert any("does not match the FMU's current time" in m for m in s.texts(DISCARD)), s.messages
        s.time = t_saved
        s.step(H)                   # from the restored time: fine
    finally:
        s.close()


_CONTINUE = textwrap.dedent("""
    import sys, numpy as np
    sys.path.insert(0, sys.argv[4])
    from fmu_support import Session
    from test_fmu_state import run
    s = Session(sys.argv[1])          # default parameters: the state carries its own
    state = s.fmu.deSerializeFMUstate(open(sys.argv[2], "rb").read())
    s.fmu.setFMUstate(state)
    s.time = float(sys.argv[3])
    np.save(sys.argv[5], run(s, 25, 30))
    bad = [m for st, _, m in s.messages if st > 1]
    assert not bad, bad
    s.close()
""")


@pytest.mark.slow
def test_serialized_state_continues_in_a_fresh_process(string_fmu, tmp_path):
    s = Session(string_fmu, parameters=PARAMS)
    try:
        run(s, 0, 25)
        t_saved = s.time
        state = s.fmu.getFMUstate()
        blob = s.fmu.serializeFMUstate(state)
        here = run(s, 25, 30)
    finally:
        s.close()
    assert isinstance(blob, (bytes, bytearray)) and len(blob) > 0
    (tmp_path / "state.bin").write_bytes(bytes(blob))
    out = tmp_path / "continued.npy"
    tests_dir = str(__import__("pathlib").Path(__file__).parent)
    proc = subprocess.run([sys.executable, "-c", _CONTINUE, str(string_fmu), str(tmp_path / "state.bin"),
                           repr(t_saved), tests_dir, str(out)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    there = np.load(out)
    assert there.tobytes() == here.tobytes(), (
        f"continuation in a fresh process differs by {np.abs(there - here).max():.3g}")


@pytest.mark.slow
def test_foreign_or_corrupt_state_is_refused(string_fmu, build_string_fmu):
    other = Session(build_string_fmu(8))
    foreign = other.fmu.serializeFMUstate(other.fmu.getFMUstate())
    other.close()
    for blob, expected in ((bytes(foreign), "different model or build"),
                           (b"not a state at all", "bad header"),
                           (bytes(foreign)[:-7], "corrupt")):
        s = Session(string_fmu)
        try:
            s.fmu.setFMUstate(s.fmu.deSerializeFMUstate(blob))
            errors = s.texts(ERROR)
            assert any("fmi2SetFMUstate: cannot restore the state" in m and expected in m
                       for m in errors), errors
            with pytest.raises(FMICallException) as exc:
                s.step(H)
            assert exc.value.status == DISCARD
            assert np.all(np.isnan(s.outputs())), "outputs after a failed restore must be NaN"
        finally:
            s.close()


def test_reset_returns_to_a_fresh_instance(string_fmu):
    fresh = Session(string_fmu, parameters=PARAMS)
    try:
        expected = run(fresh, 0, 10)
    finally:
        fresh.close()
    s = Session(string_fmu, parameters={"L": -1.0})   # a failed instance, then reset
    try:
        s.fmu.reset()
        s.fmu.setupExperiment(startTime=0.0)
        s.fmu.enterInitializationMode()
        s.set(**PARAMS)
        s.fmu.exitInitializationMode()
        s.time = 0.0
        again = run(s, 0, 10)
    finally:
        s.close()
    assert again.tobytes() == expected.tobytes(), "a reset instance differs from a fresh one"
