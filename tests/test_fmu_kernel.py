"""The compiled kernel inside the FMU: each instance says once what steps it, an FMU whose kernel
cannot load runs on numpy with exactly one notice and numpy's numbers, a non-finite state fails
alike on both, and the kernel still runs in a fresh isolated process (``python -I -S``)."""

from __future__ import annotations

import json
import subprocess
import sys
import sysconfig
import textwrap

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from backends import needs_kernel
from fmu_support import DISCARD, ERROR, CoreDriver, Session, rewrite_fmu
from viscostring.core import kernel
from viscostring.fmi.carried_kernel import ON_KERNEL, ON_NUMPY

H = 1e-4
OK, WARNING = 0, 1
STEPS = 30


def inputs(k: int) -> dict:
    return {"speed": 20.0 + 6.0 * np.sin(0.3 * k), "acceleration": 2e3 * np.cos(0.3 * k),
            "tension": 100.0 + 9.0 * np.sin(0.2 * k)}


def run(path, params=None) -> tuple[np.ndarray, Session]:
    """Outputs after each of STEPS doSteps with inputs(k), and the closed session (its messages)."""
    s = Session(path, parameters=params)
    try:
        rows = [s.outputs()]
        for k in range(STEPS):
            s.set(**inputs(k))
            s.step(H)
            rows.append(s.outputs())
    finally:
        s.close()
    return np.array(rows), s


def core_rows(backend: str, params=None) -> np.ndarray:
    core = CoreDriver(4, backend=backend, **(params or {}))
    rows = [core.outputs()]
    for k in range(STEPS):
        core.step(H, **inputs(k))
        rows.append(core.outputs())
    return np.array(rows)


def backend_messages(s: Session) -> list[tuple[int, str, str]]:
    return [m for m in s.messages if "compiled kernel" in m[2]]


@pytest.mark.parametrize("material", [1, 2])
def test_each_instance_says_once_what_steps_it(string_fmu, fmu_backend, material):
    rows, s = run(string_fmu, {"material": material})
    said = backend_messages(s)
    assert len(said) == 1, said
    status, category, text = said[0]
    if fmu_backend == "c":
        assert status == OK and ON_KERNEL in text and f"resources/kernel/{kernel.platform_folder()}" in text, said
    else:
        assert status == WARNING and ON_NUMPY in text and "--kernel no" in text, said
        assert category == "logStatusWarning", said
    assert rows.tobytes() == core_rows(fmu_backend, {"material": material}).tobytes(), \
        "the FMU differs from the core on the same backend"


def _broken_library(name, data):
    return b"\x7fELF not a library" if name.endswith("_vs_kernel.so") else data


def _other_platform(name, data):
    if name.endswith("_vs_kernel.so"):
        return None
    if name == "resources/kernel/kernel.json":
        manifest = json.loads(data)
        manifest["libraries"] = {"win64": "win64/_vs_kernel.dll"}
        return json.dumps(manifest).encode()
    return data


def _no_manifest(name, data):
    return None if name.startswith("resources/kernel/") else data


@needs_kernel
@pytest.mark.parametrize("change, reason", [
    (_broken_library, "cannot be used here"),
    (_other_platform, f"carries the kernel for win64, not for this platform ({kernel.platform_folder()})"),
    (_no_manifest, "carries no resources/kernel/kernel.json"),
])
def test_a_kernel_that_cannot_load_gives_one_notice_and_numpys_results(build_string_fmu, tmp_path, capfd,
                                                                      change, reason):
    broken = tmp_path / "Broken.fmu"
    rewrite_fmu(build_string_fmu(4, "c"), broken, change)
    capfd.readouterr()
    rows, s = run(broken)
    out, err = capfd.readouterr()
    said = backend_messages(s)
    assert len(said) == 1 and said[0][0] == WARNING and said[0][1] == "logStatusWarning", said
    assert ON_NUMPY in said[0][2] and reason in said[0][2], said
    assert not [m for m in s.messages if m[0] > WARNING], s.messages
    assert err == "" and out == "", f"the notice must go through the FMI logger only: {out!r} {err!r}"
    numpy_rows, _ = run(build_string_fmu(4, "numpy"))
    assert rows.tobytes() == numpy_rows.tobytes() == core_rows("numpy").tobytes()


def _diverge(path) -> tuple[float, str, np.ndarray]:
    """Step a too-large elastic amplitude with a too-large max_step until the state is not finite:
    (time of the failing step, the Error message, outputs before it)."""
    s = Session(path, parameters={"material": 0, "f0[1]": 2.0, "max_step": 1e-3})
    try:
        last = s.outputs()
        with pytest.raises(FMICallException) as exc:
            for _ in range(50):
                s.step(1e-3)
                last = s.outputs()
        assert exc.value.status == DISCARD
        return s.time, s.texts(ERROR)[-1], last
    finally:
        s.close()


@needs_kernel
def test_a_non_finite_state_fails_alike_on_the_kernel_and_on_numpy(build_string_fmu):
    on_kernel = _diverge(build_string_fmu(4, "c"))
    on_numpy = _diverge(build_string_fmu(4, "numpy"))
    assert "the solver state became non-finite (state became non-finite at tau=" in on_kernel[1], on_kernel[1]
    assert on_kernel[0] == on_numpy[0], "the step that fails differs"
    assert on_kernel[1] == on_numpy[1], f"messages differ:\n{on_kernel[1]}\n{on_numpy[1]}"
    # the last finite state has grown by 1e100: the backends' round-off (1e-16 relative, see
    # test_kernel.py) is amplified alike, so compare each output relative to the largest of its kind
    f_k, f_n = on_kernel[2][:4], on_numpy[2][:4]
    np.testing.assert_allclose(f_k, f_n, rtol=0, atol=1e-10 * np.abs(f_n).max(),
                               err_msg="the last finite amplitudes differ between the backends")
    np.testing.assert_allclose(on_kernel[2][4:], on_numpy[2][4:], rtol=1e-10,
                               err_msg="the last finite w_mid, tension, indicator differ")


# A fresh interpreter with neither site-packages processing nor viscostring importable; fmpy,
# numpy and scipy from site-packages appended by hand. It prints the FMU's message on what steps it.
_ISOLATED = textwrap.dedent("""
    import importlib.util, sys
    site, fmu, out = sys.argv[1:4]
    sys.path.append(site)
    assert importlib.util.find_spec("viscostring") is None, "viscostring is importable"
    import numpy as np
    from fmpy import simulate_fmu
    said = []
    def logger(env, name, status, category, message):
        said.append((status, message.decode()))
    res = simulate_fmu(fmu, stop_time=0.005, output_interval=1e-4, start_values={"speed": 20.0},
                       debug_logging=True, logger=logger)
    np.save(out, np.column_stack([res[n] for n in res.dtype.names]))
    for status, text in said:
        if "compiled kernel" in text:
            print(status, text)
""")


@needs_kernel
def test_the_kernel_runs_in_a_fresh_isolated_process(build_string_fmu, tmp_path):
    path = build_string_fmu(4, "c")
    out = tmp_path / "isolated.npy"
    proc = subprocess.run([sys.executable, "-I", "-S", "-c", _ISOLATED, sysconfig.get_paths()["purelib"],
                           str(path), str(out)], capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    lines = proc.stdout.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"{OK} ") and ON_KERNEL in lines[0], proc.stdout
    core = CoreDriver(4, backend="c")
    rows = [core.outputs()]
    for k in range(50):
        core.step((k + 1) * H - k * H, 20.0, 0.0, 100.0, t=k * H)
        rows.append(core.outputs())
    there = np.load(out)
    assert there[:, 1:5].tobytes() == np.array(rows)[:, :4].tobytes(), "f differs from the core on the kernel"


# Two instances (the integral and the differential law), steps, FMU state round trip, reset, free.
_DRIVER = textwrap.dedent("""
    import sys
    import numpy as np
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    path = sys.argv[1]
    md = read_model_description(path)
    unzip = extract(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    outs = [v.valueReference for v in md.modelVariables if v.causality == "output"]
    fmus = []
    for name, material in (("a", 1), ("b", 2)):
        f = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName=name)
        f.instantiate(loggingOn=True)          # fmpy's logger prints the FMU's messages
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
        f.setInteger([vr["material"]], [material])
        f.exitInitializationMode()
        fmus.append(f)
    for k in range(200):
        for f in fmus:
            f.setReal([vr["speed"], vr["tension"]], [20.0 + np.sin(0.1 * k), 100.0])
            f.doStep(k * 1e-4, 1e-4)
            assert np.all(np.isfinite(f.getReal(outs)))
    blob = fmus[0].serializeFMUstate(fmus[0].getFMUstate())
    for k in range(200, 220):
        fmus[0].doStep(k * 1e-4, 1e-4)
    fmus[0].setFMUstate(fmus[0].deSerializeFMUstate(blob))
    fmus[0].doStep(200 * 1e-4, 1e-4)
    fmus[1].reset()
    for f in fmus:
        f.terminate()
        f.freeInstance()
    print("driver done", flush=True)
""")


def _sanitizer_runtime() -> str | None:
    """LD_PRELOAD value for GCC's AddressSanitizer and UBSan runtimes, None if there are none."""
    import shutil
    cc = shutil.which("gcc")
    if cc is None:
        return None
    libs = [subprocess.run([cc, f"-print-file-name={n}"], capture_output=True, text=True).stdout.strip()
            for n in ("libasan.so", "libubsan.so")]
    return ":".join(libs) if all(lib.startswith("/") for lib in libs) else None


@pytest.mark.slow
@needs_kernel
def test_the_kernel_inside_the_fmu_is_clean_under_address_and_ub_sanitizers(build_string_fmu, tmp_path):
    """The FMU's kernel built with -fsanitize=address,undefined by the same setuptools machinery
    (CFLAGS/LDFLAGS), put into the FMU, driven through fmpy in a process with the sanitizer
    runtimes preloaded: no report, a normal end (the driver frees every instance)."""
    import os
    preload = _sanitizer_runtime()
    if preload is None:
        pytest.skip("gcc's libasan/libubsan not found")
    flags = "-fsanitize=address,undefined -fno-omit-frame-pointer"
    env = {**os.environ, "CFLAGS": flags, "LDFLAGS": "-fsanitize=address,undefined"}
    proc = subprocess.run([sys.executable, str(kernel.SOURCE_DIR / "extension.py"), str(tmp_path / "asan")],
                          capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr
    lib = (tmp_path / "asan" / "_vs_kernel.so").read_bytes()
    instrumented = tmp_path / "Sanitized.fmu"
    rewrite_fmu(build_string_fmu(4, "c"), instrumented, lambda n, d: lib if n.endswith("_vs_kernel.so") else d)
    run_env = {**os.environ, "LD_PRELOAD": preload, "ASAN_OPTIONS": "detect_leaks=0:abort_on_error=1",
               "UBSAN_OPTIONS": "halt_on_error=1:print_stacktrace=1"}
    proc = subprocess.run([sys.executable, "-c", _DRIVER, str(instrumented)], capture_output=True, text=True,
                          env=run_env, timeout=300)
    assert proc.returncode == 0 and "driver done" in proc.stdout, proc.stdout + proc.stderr[-3000:]
    assert proc.stdout.count(ON_KERNEL) == 2, proc.stdout      # both instances on the instrumented kernel
    assert "runtime error" not in proc.stderr and "AddressSanitizer" not in proc.stderr, proc.stderr[-3000:]
