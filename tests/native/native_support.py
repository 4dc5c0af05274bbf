"""Helpers of the native FMU tests (fixtures are in conftest.py)."""

from __future__ import annotations

import os
import subprocess
import zipfile
from pathlib import Path
from xml.etree import ElementTree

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
