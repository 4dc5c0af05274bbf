"""The string FMUs in the material frame (frame = 1), native against pythonfmu: the native build
equals the pythonfmu build on the kernel for every law x strain; FMU-state rollback and
cross-process continuation to the bit on all three builds (native, pythonfmu with and without the
kernel), through the native tests' state helpers; the native state grows with the inflow record
and restores both ways; a step whose speed turns negative is refused with the pythonfmu words; the compliance checker simulates the material frame without a message.
The pythonfmu FMU against the core: tests/test_fmu_frame.py; bad values of frame and
inflow_strain: test_native_errors.py and tests/test_fmu_errors.py (parametrized)."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract
from fmpy.fmi1 import FMICallException

from backends import needs_kernel
from fmu_support import DISCARD, ERROR, FRAME_SEEDED, SLOW_RELAXATION, Session, run_frame
from native_support import continues_to_the_bit_in_another_process, replays_to_the_bit
from test_native_build import FMUCHECK
from test_native_string import MATERIALS_STRAINS, REL_TOL, worst_relative
from viscostring.core.parameters import fig4_physical

H = 1e-4
#: The record in use (k3 = 1) with each law that has a memory.
FRAME_CASES = {f"material{m}": {**FRAME_SEEDED, **SLOW_RELAXATION, "material": m} for m in (1, 2)}
#: |checker - fmpy| / max |f1| of the same FMU run: the checker interpolates its input file's
#: constant speed as a weighted mean, which rounds c in the last bit at some steps (measured
#: 4.9e-13 after 1000 steps).
CHECKER_RTOL = 1e-10
#: The three builds of the string FMU: native, and pythonfmu with and without the kernel.
BUILDS = ["native", pytest.param("pythonfmu-c", marks=needs_kernel), "pythonfmu-numpy"]


@pytest.fixture(params=BUILDS)
def any_string_fmu(request) -> Path:
    if request.param == "native":
        return request.getfixturevalue("native_string_fmu")
    return request.getfixturevalue("build_string_fmu")(4, request.param.split("-")[1])


@pytest.mark.parametrize("material, strain", MATERIALS_STRAINS)
def test_native_equals_pythonfmu_in_the_material_frame(kernel_string_fmu, native_string_fmu,
                                                       material, strain):
    params = {**FRAME_SEEDED, **SLOW_RELAXATION, "material": material, "strain": strain}
    python = run_frame(kernel_string_fmu, params, 300)
    native = run_frame(native_string_fmu, params, 300)
    worst = worst_relative(native, python)
    assert worst <= REL_TOL, f"material={material} strain={strain}: differ by {worst:.3e}"
    assert np.array_equal(native[:, :4], python[:, :4]), "f is the same kernel's, to the bit"
    assert np.abs(np.diff(python[:, :4], axis=0)).max() > 1e-5, "the run does not move"


@pytest.mark.parametrize("case", sorted(FRAME_CASES))
def test_rollback_replays_to_the_bit(any_string_fmu, case):
    replays_to_the_bit(any_string_fmu, FRAME_CASES[case], run_frame)


@pytest.mark.parametrize("case", [pytest.param("material1", marks=pytest.mark.slow), "material2"])
def test_serialized_state_continues_to_the_bit_in_another_process(any_string_fmu, tmp_path, case):
    continues_to_the_bit_in_another_process(any_string_fmu, FRAME_CASES[case], run_frame, tmp_path)


def test_native_state_grows_with_the_inflow_record_and_restores_anywhere(native_string_fmu):
    """The native state holds the frame memory with its record (16 entries at the start, grown
    before each step to what the step can add, at least twofold): its length grows; a late,
    large state restores into a fresh instance and an early, small one into an instance whose
    record has grown, each continuing as the run it was taken from."""
    params = FRAME_CASES["material1"]
    s = Session(native_string_fmu, parameters=params)
    try:
        sizes = [len(bytes(s.fmu.serializeFMUstate(s.fmu.getFMUstate())))]
        early = s.fmu.getFMUstate()
        for k0 in (0, 100, 200):
            run_frame(None, None, 100, k0=k0, session=s)
            sizes.append(len(bytes(s.fmu.serializeFMUstate(s.fmu.getFMUstate()))))
        late, t_late = bytes(s.fmu.serializeFMUstate(s.fmu.getFMUstate())), s.time
        ahead = run_frame(None, None, 30, k0=300, session=s)
        s.fmu.setFMUstate(early)                          # small state into a grown instance
        s.time = 0.0
        again = run_frame(None, None, 300, session=s)
    finally:
        s.close()
    assert sizes == sorted(sizes) and sizes[-1] > 4 * sizes[0], f"state sizes {sizes}"
    assert again.tobytes() == run_frame(native_string_fmu, params, 300)[1:].tobytes()
    fresh = Session(native_string_fmu)                    # default parameters, record of 16
    try:
        fresh.fmu.setFMUstate(fresh.fmu.deSerializeFMUstate(late))
        fresh.time = t_late
        assert run_frame(None, None, 30, k0=300, session=fresh).tobytes() == ahead.tobytes()
    finally:
        fresh.close()


def test_a_negative_speed_is_refused_with_the_pythonfmu_words(kernel_string_fmu, native_string_fmu):
    """The step is not taken in either build, with the same words after the FMI function's name:
    pythonfmu Discards it, the native FMU answers fmi2Error (as for its other failing steps,
    test_native_string_errors). A state restored from before it steps again to the same numbers
    in both."""
    def negative_speed(s, status):
        s.set(speed=20.0)
        s.step(H)
        before = s.fmu.getFMUstate()
        s.set(speed=5.0, acceleration=-2e5)             # 5 m/s down to -15 m/s within the step
        with pytest.raises(FMICallException) as info:
            s.step(H)
        assert info.value.status == status
        message = s.texts(status)[-1]
        s.fmu.setFMUstate(before)                        # accepted in FMI's error state too
        s.set(acceleration=0.0)
        s.step(H)
        return message, s.outputs()

    got = {}
    for name, path, status in (("python", kernel_string_fmu, DISCARD),
                               ("native", native_string_fmu, ERROR)):
        s = Session(path, parameters=FRAME_SEEDED)
        try:
            got[name] = negative_speed(s, status)
        finally:
            s.close()
    words = ("speed = 5.0 m/s (-15 m/s at the end of this step) is not allowed in the material "
             "frame (frame = 1), which carries the material from x = 0 to x = L (allowed range: "
             "[0, inf) over the step)")
    assert got["python"][0] == f"doStep at t = 0.0001 s rejected: {words}", got["python"][0]
    assert got["native"][0] == f"fmi2DoStep at t = 0.0001 s failed: {words}", got["native"][0]
    assert worst_relative(got["native"][1][None], got["python"][1][None]) <= REL_TOL


def _with_frame_one(fmu: Path, folder: Path) -> Path:
    """The native FMU recompiled from its own sources (the native build's compile step) with
    frame = 1 as the start value in its table and modelDescription: a host that sets no
    parameter (the compliance checker) then runs the material frame."""
    from viscostring.fmi.native.build import _zip, compile_binary
    unzipped = Path(extract(str(fmu), unzipdir=str(folder / "unzipped")))
    table = unzipped / "sources" / "model_variables.c"
    row = '{"frame", VS_INTEGER, VS_PARAMETER, VS_FIXED, 0.0,'
    text = table.read_text()
    assert text.count(row) == 1, "the frame row of the generated table"
    table.write_text(text.replace(row, row.replace("0.0,", "1.0,")))
    description = unzipped / "modelDescription.xml"
    xml = description.read_text()
    declared = '<Integer min="0" max="1" start="0"/>'
    at = xml.index('name="frame"')
    assert xml.index(declared, at) < xml.index("</ScalarVariable>", at)
    description.write_text(xml[:at] + xml[at:].replace(declared, declared.replace('"0"/', '"1"/'), 1))
    shutil.rmtree(unzipped / "binaries")
    compile_binary(unzipped)
    out = folder / "frame1.fmu"
    _zip(unzipped, out)
    return out


@pytest.mark.slow
@pytest.mark.skipif(FMUCHECK is None, reason="FMU Compliance Checker not installed (set "
                    "FMUCHECK to its fmuCheck executable; see README, Native FMUs)")
def test_compliance_checker_simulates_the_material_frame(native_string_fmu, tmp_path):
    """0.1 s at c = 0.2 (the Fig. 4 case, 1000 steps of 1e-4 s) with the speed from an input
    file: the checker reports nothing but the known warning that 4 modes are not converged to
    the default tolerance (once, at fmi2Terminate), and its results are those of the FMU with
    frame = 1 set through fmpy."""
    fmu = _with_frame_one(native_string_fmu, tmp_path)
    speed = 0.2 * fig4_physical().wave_speed
    (tmp_path / "in.csv").write_text(f"time,speed\n0.0,{speed!r}\n0.1,{speed!r}\n")
    out = tmp_path / "out.csv"
    env = {k: v for k, v in os.environ.items() if k != "LD_PRELOAD"}
    proc = subprocess.run([FMUCHECK, "-h", "1e-4", "-s", "0.1", "-n", "0", "-i",
                           str(tmp_path / "in.csv"), "-o", str(out), str(fmu)],
                          capture_output=True, text=True, env=env, timeout=120)
    log = proc.stdout + proc.stderr
    assert proc.returncode == 0 and "Simulation finished successfully at time 0.1" in log, log
    summary = log[log.index("FMU check summary"):]
    reported = [line for line in log.splitlines() if "[FMU]" in line]
    # one warning, at the end of the run (the excursion above the tolerance is still open)
    assert len(reported) == 1 and "[FMU status:Warning]" in reported[0] \
        and "fmi2Terminate: modal series not converged" in reported[0], reported
    assert f"{len(reported)} warning(s) and error(s)" in summary and "0 Warning(s)" in summary \
        and "0 Error(s)" in summary, summary
    rows = np.genfromtxt(out, delimiter=",", names=True)
    s = Session(native_string_fmu, parameters={"frame": 1, "speed": speed})
    try:
        f1 = [s.get("f[1]")[0]]
        for _ in range(1000):
            s.step(1e-4)
            f1.append(s.get("f[1]")[0])
    finally:
        s.close()
    f1 = np.array(f1)
    off = np.abs(rows["f1"] - f1).max() / np.abs(f1).max()
    assert rows.size == 1001 and off <= CHECKER_RTOL, f"the checker's run is off by {off:.3g}"
    spatial = Session(native_string_fmu, parameters={"speed": speed})
    try:
        for _ in range(1000):
            spatial.step(1e-4)
        change = abs(spatial.get("f[1]")[0] - f1[-1]) / np.abs(f1).max()
        assert change > 1e3 * CHECKER_RTOL, f"the frame changes this run by only {change:.3g}"
    finally:
        spatial.close()
