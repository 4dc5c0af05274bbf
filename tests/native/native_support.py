"""Helpers of the native FMU tests (fixtures are in conftest.py)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import threading
import zipfile
from pathlib import Path
from xml.etree import ElementTree

import numpy as np

from fmu_support import Session

#: The mode count of the default native string build, and of the other one the tests check
#: (the pythonfmu Fig. 4 test's N).
STRING_MODES = 4
OTHER_STRING_MODES = 16
#: Sanitizers of the memory/UB build: float-cast-overflow is not part of GCC's "undefined".
MEMORY_SANITIZERS = "address,undefined,float-cast-overflow"
SANITIZER_ENV = {
    "ASAN_OPTIONS": "detect_leaks=1:halt_on_error=1:abort_on_error=0",
    "UBSAN_OPTIONS": "halt_on_error=1:print_stacktrace=1",
    "TSAN_OPTIONS": "halt_on_error=1",
}


def guid_of(fmu: Path) -> str:
    root = ElementTree.fromstring(zipfile.ZipFile(fmu).read("modelDescription.xml"))
    return root.get("guid")


def run_sanitized(cmd: list[str], timeout: float = 600) -> subprocess.CompletedProcess:
    """Run a sanitized driver without LD_PRELOAD; fails the test on any sanitizer report."""
    env = {k: v for k, v in os.environ.items() if k != "LD_PRELOAD"}
    env.update(SANITIZER_ENV)
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env)
    for report in ("AddressSanitizer", "LeakSanitizer", "runtime error:", "ThreadSanitizer"):
        assert report not in proc.stderr, f"{report} report:\n{proc.stderr[-4000:]}"
    return proc


# -- FMU-state and thread checks shared by the models' physics tests ---------------------------
# A ``run(path, params, n_steps, k0=0, session=None)`` of a test module steps a session with that
# module's inputs and returns the outputs after each step (and at the start, for its own session).

def replays_to_the_bit(path, params, run) -> None:
    """30 steps, an FMU state, 40 steps; the state restored twice replays them to the bit."""
    s = Session(path, parameters=params)
    try:
        run(None, None, 30, session=s)
        t_saved = s.time
        state = s.fmu.getFMUstate()
        first = run(None, None, 40, k0=30, session=s)
        for replay in range(2):
            s.fmu.setFMUstate(state)
            s.time = t_saved
            again = run(None, None, 40, k0=30, session=s)
            assert again.tobytes() == first.tobytes(), f"replay {replay + 1} differs"
        s.fmu.freeFMUstate(state)
    finally:
        s.close()


_CONTINUE = textwrap.dedent("""
    import importlib, sys, numpy as np
    sys.path[:0] = [sys.argv[4], sys.argv[5]]
    from fmu_support import Session
    run = getattr(importlib.import_module(sys.argv[7]), sys.argv[8])
    s = Session(sys.argv[1])                      # default parameters: the state carries its own
    s.fmu.setFMUstate(s.fmu.deSerializeFMUstate(open(sys.argv[2], "rb").read()))
    s.time = float(sys.argv[3])
    np.save(sys.argv[6], run(None, None, 40, k0=30, session=s))
    bad = [m for st, _, m in s.messages if st > 1]
    assert not bad, bad
    s.close()
""")


def continues_to_the_bit_in_another_process(path, params, run, tmp_path) -> None:
    """30 steps, a serialized FMU state and 40 more steps here; the state deserialized into a
    fresh instance with default parameters in another process continues to the same bits."""
    s = Session(path, parameters=params)
    try:
        run(None, None, 30, session=s)
        t_saved = s.time
        blob = bytes(s.fmu.serializeFMUstate(s.fmu.getFMUstate()))
        here = run(None, None, 40, k0=30, session=s)
    finally:
        s.close()
    (tmp_path / "state.bin").write_bytes(blob)
    out = tmp_path / "there.npy"
    tests = Path(__file__).resolve().parent
    proc = subprocess.run([sys.executable, "-c", _CONTINUE, str(path), str(tmp_path / "state.bin"),
                           repr(t_saved), str(tests.parent), str(tests), str(out), run.__module__,
                           run.__name__],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    there = np.load(out)
    assert there.tobytes() == here.tobytes(), f"differs by {np.abs(there - here).max():.3g}"


def equal_solo_runs_in_two_threads(path, cases, run, n_steps=300) -> list[np.ndarray]:
    """Two instances (cases = two parameter sets) stepped in two threads at once, each equal to
    its solo run to the bit; returns the solo runs."""
    solo = [run(path, params, n_steps) for params in cases]
    together: list = [None, None]
    start = threading.Barrier(2)

    def worker(i):
        s = Session(path, instance_name=f"thread{i}", parameters=cases[i])
        start.wait()
        together[i] = run(None, None, n_steps, session=s)
        s.close()

    threads = [threading.Thread(target=worker, args=(i,)) for i in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for i in range(2):
        assert together[i].tobytes() == solo[i][1:].tobytes(), f"instance {i} in a thread differs"
    return solo
